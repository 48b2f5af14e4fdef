"""On-disk formats: Cambridge Landmarks pose lists and CMU Panoptic calibrations.

Cambridge Landmarks (Kendall et al., PoseNet) ``dataset_train.txt`` / ``dataset_test.txt``::

    Visual Landmark Dataset V1
    ImageFile, Camera Position [X Y Z W P Q R]
    <blank line>
    seq1/frame00001.png X Y Z W P Q R

XYZ is the camera centre in the scene frame (metres) and WPQR a w-first unit quaternion of
the world-to-camera rotation ``R_cw`` (the VisualSFM NVM convention the dataset comes
from), so ``x_cam = R_cw (X - C)``.

CMU Panoptic ``calibration_<seq>.json``: ``{"cameras": [{"name", "type", "resolution",
"panel", "node", "K", "distCoef", "R", "t"}, ...]}`` with ``x_cam = R X + t`` and ``t`` in
centimetres (the Panoptic world unit). :func:`panoptic_poses` converts to the Cambridge
convention (metres, camera centre, quaternion of R).
"""

from __future__ import annotations

import json
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from perceptlab.geometry import quat_canonical, rotmat_to_quat
from perceptlab.io import write_text

CAMBRIDGE_HEADER = ("Visual Landmark Dataset V1", "ImageFile, Camera Position [X Y Z W P Q R]", "")
PANOPTIC_FIELDS = ("name", "panel", "node", "K", "distCoef", "R", "t")
# six printed decimals put a unit quaternion's norm within about 2e-6 of 1; beyond this
# the row's quaternion was not unit length in the release
QUAT_NORM_TOLERANCE = 1e-4


class FormatError(ValueError):
    """A malformed dataset file; the message starts with ``file:line:``."""


@dataclass
class CambridgeSplit:
    """One ``dataset_<split>.txt``: N image paths (relative to ``root``) and their poses.

    ``xyz`` (N, 3) camera centres in metres; ``wpqr`` (N, 4) unit quaternions, w first,
    sign canonical (w >= 0), of the world-to-camera rotation. ``n_renormalised``: how many
    rows of the file held a quaternion whose norm is off 1 by more than
    ``QUAT_NORM_TOLERANCE`` (some releases have them; they are normalised, not rejected).
    """

    root: Path
    split: str
    images: list[str]
    xyz: np.ndarray
    wpqr: np.ndarray
    n_renormalised: int = 0

    def __len__(self) -> int:
        return len(self.images)

    def paths(self) -> list[Path]:
        return [self.root / p for p in self.images]

    def locations(self) -> list[str]:
        """The top folder of each image (``seq1``, ``nadir_square``, ...): a location label."""
        return [Path(p).parts[0] if len(Path(p).parts) > 1 else "" for p in self.images]


def read_cambridge(path, check_images: bool = True) -> CambridgeSplit:
    """Read a Cambridge Landmarks ``dataset_<split>.txt``; FormatError names file and line.

    Rejected: a header other than the three lines above (line 3 may hold anything blank),
    a row with other than 8 columns, a non-numeric or non-finite value, a zero quaternion,
    and (with ``check_images``) an image file that does not exist. A quaternion that is not
    unit length is normalised and counted in ``n_renormalised``.
    """
    path = Path(path)
    if not path.is_file():
        raise FileNotFoundError(f"{path}: Cambridge pose list not found")
    lines = path.read_text().splitlines()
    for i, want in enumerate(CAMBRIDGE_HEADER[:2]):
        got = lines[i].strip() if i < len(lines) else "<end of file>"
        if not got.startswith(want.split(",")[0]) or (i == 1 and "X Y Z W P Q R" not in got):
            raise FormatError(f"{path}:{i + 1}: bad header, expected {want!r}, got {got!r}")
    if len(lines) < 3 or lines[2].strip():
        got = lines[2] if len(lines) >= 3 else "<end of file>"
        raise FormatError(f"{path}:3: bad header, expected a blank third line, got {got!r}")
    images, rows = [], []
    for no, line in enumerate(lines[3:], start=4):
        cols = line.split()
        if not cols:
            continue
        if len(cols) != 8:
            raise FormatError(
                f"{path}:{no}: expected 8 columns (ImageFile X Y Z W P Q R), got {len(cols)}"
            )
        try:
            vals = np.array([float(c) for c in cols[1:]])
        except ValueError:
            raise FormatError(f"{path}:{no}: non-numeric pose value in {cols[1:]}") from None
        if not np.all(np.isfinite(vals)):
            raise FormatError(f"{path}:{no}: non-finite pose value in {cols[1:]}")
        if np.linalg.norm(vals[3:]) < 1e-12:
            raise FormatError(f"{path}:{no}: zero quaternion (W P Q R all 0)")
        if check_images and not (path.parent / cols[0]).is_file():
            raise FormatError(f"{path}:{no}: image {cols[0]!r} not found under {path.parent}")
        images.append(cols[0])
        rows.append(vals)
    if not rows:
        raise FormatError(f"{path}:{len(lines)}: no pose rows")
    arr = np.stack(rows)
    split = path.stem.removeprefix("dataset_")
    off = np.abs(np.linalg.norm(arr[:, 3:], axis=1) - 1.0) > QUAT_NORM_TOLERANCE
    return CambridgeSplit(
        path.parent, split, images, arr[:, :3], quat_canonical(arr[:, 3:]), int(off.sum())
    )


def write_cambridge(path, images, xyz, wpqr) -> Path:
    """Write a Cambridge Landmarks pose list atomically (the inverse of :func:`read_cambridge`)."""
    xyz, wpqr = np.asarray(xyz, float), np.asarray(wpqr, float)
    if len(images) != len(xyz) or len(xyz) != len(wpqr):
        raise ValueError(f"{len(images)} images but {len(xyz)} positions, {len(wpqr)} quaternions")
    rows = [
        f"{im} " + " ".join(f"{v:.6f}" for v in (*p, *q)) for im, p, q in zip(images, xyz, wpqr)
    ]
    return write_text(path, "\n".join([*CAMBRIDGE_HEADER, *rows]) + "\n")


@dataclass
class PanopticCamera:
    """One camera of a Panoptic calibration: ``x_cam = R X + t`` (t in centimetres)."""

    name: str
    panel: int
    node: int
    K: np.ndarray
    dist_coef: np.ndarray
    R: np.ndarray
    t: np.ndarray  # (3,) cm


def _line_of(text: str, needle: str) -> int:
    i = text.find(needle)
    return text.count("\n", 0, i) + 1 if i >= 0 else 1


def read_panoptic_calibration(path) -> list[PanopticCamera]:
    """Read ``calibration_<seq>.json``; a missing field or bad shape names file and line."""
    path = Path(path)
    text = path.read_text()
    try:
        data = json.loads(text)
    except json.JSONDecodeError as exc:
        raise FormatError(f"{path}:{exc.lineno}: invalid JSON: {exc.msg}") from None
    if not isinstance(data, dict) or not isinstance(data.get("cameras"), list):
        raise FormatError(f"{path}:1: expected an object with a 'cameras' list")
    cams, search_from = [], 0
    for i, c in enumerate(data["cameras"]):
        # line of this camera: its "name" entry (or the previous camera's when unnamed)
        key = f'"name": "{c.get("name")}"' if isinstance(c, dict) and "name" in c else "{"
        pos = text.find(key, search_from)
        pos = pos if pos >= 0 else search_from
        line = text.count("\n", 0, pos) + 1
        search_from = pos + 1
        where = f"{path}:{line}: camera {i}"
        if not isinstance(c, dict):
            raise FormatError(f"{where}: expected an object")
        missing = [f for f in PANOPTIC_FIELDS if f not in c]
        if missing:
            raise FormatError(f"{where} ({c.get('name', '?')}): missing field(s) {missing}")
        try:
            K, R = np.array(c["K"], float), np.array(c["R"], float)
            t, d = np.array(c["t"], float).reshape(-1), np.array(c["distCoef"], float).reshape(-1)
        except (TypeError, ValueError):
            raise FormatError(f"{where} ({c['name']}): non-numeric K, R, t or distCoef") from None
        if K.shape != (3, 3) or R.shape != (3, 3) or t.shape != (3,):
            raise FormatError(
                f"{where} ({c['name']}): K and R must be 3x3 and t 3x1, got "
                f"{K.shape}, {R.shape}, {t.shape}"
            )
        if abs(np.linalg.det(R) - 1) > 1e-3:
            raise FormatError(
                f"{where} ({c['name']}): R is not a rotation (det {np.linalg.det(R):.4f})"
            )
        cams.append(PanopticCamera(str(c["name"]), int(c["panel"]), int(c["node"]), K, d, R, t))
    if not cams:
        raise FormatError(f"{path}:{_line_of(text, 'cameras')}: empty 'cameras' list")
    return cams


def write_panoptic_calibration(
    path, cameras: list[PanopticCamera], width: int, height: int, cam_type: str = "vga"
) -> Path:
    """Write cameras in the Panoptic layout (one field per line, so errors can name lines)."""
    out = []
    for c in cameras:
        out.append(
            {
                "name": c.name,
                "type": cam_type,
                "resolution": [width, height],
                "panel": c.panel,
                "node": c.node,
                "K": c.K.tolist(),
                "distCoef": c.dist_coef.tolist(),
                "R": c.R.tolist(),
                "t": [[float(v)] for v in c.t],
            }
        )
    text = json.dumps({"calibDataSource": "perceptlab Dome twin", "cameras": out}, indent=1)
    return write_text(path, text + "\n")


def panoptic_poses(cameras: list[PanopticCamera]) -> dict[str, tuple[np.ndarray, np.ndarray]]:
    """Camera name -> (centre (3,) in metres, w-first quaternion (4,) of R), Cambridge style."""
    out = {}
    for c in cameras:
        centre = -c.R.T @ c.t / 100.0  # Panoptic t is in centimetres
        out[c.name] = (centre, quat_canonical(rotmat_to_quat(c.R)))
    return out


def panoptic_to_cambridge(calibration, image_list, out_path) -> Path:
    """Convert a real Panoptic sequence to a Cambridge pose list.

    ``image_list``: image paths relative to the folder of ``out_path``, named the Panoptic
    way ``<...>/<panel>_<node>/<panel>_<node>_<frame>.jpg``; the camera is the folder name.
    """
    poses = panoptic_poses(read_panoptic_calibration(calibration))
    xyz, wpqr = [], []
    for p in image_list:
        cam = Path(p).parent.name
        if cam not in poses:
            raise KeyError(f"image {p}: camera {cam!r} is not in {calibration}")
        xyz.append(poses[cam][0])
        wpqr.append(poses[cam][1])
    return write_cambridge(out_path, list(image_list), np.array(xyz), np.array(wpqr))
