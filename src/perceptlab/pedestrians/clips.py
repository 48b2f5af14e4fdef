"""Skeleton clips on disk and the pluggable keypoint source (paper 002, sections 4.1, 4.2).

A dataset folder holds one sub-folder of per-frame OpenPose JSON per clip and an index::

    dataset.json   {"actions": [...], "fps": 10, "image_size": [640, 480],
                    "clips": [{"id": "c0000", "split": "train", "people": {"0": "walking"}}]}
    c0000/c0000_000000000000_keypoints.json ...
    truth/c0000.json   (twin only: camera, true head directions and centroids)

For real OpenPose output a clip may give one ``"action"`` for all its people instead of
``"people"``; ``split`` is "train", "val" or "scene" (several people, for the
holistic-vs-per-pedestrian comparison, head pose and proximity).
"""

from __future__ import annotations

import json
import math
import re
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from perceptlab.io import MissingFileError, cached_dir, write_json
from perceptlab.pedestrians.formats import (
    data_error,
    frame_name,
    key_lines,
    read_clip,
    read_json,
    write_frame,
)
from perceptlab.pedestrians.motion import ACTIONS
from perceptlab.pedestrians.twin import Capture, DetectorNoise, simulate

SPLITS = ("train", "val", "scene")
_CLIP_ID = re.compile(r"[A-Za-z0-9_.-]+")


@dataclass
class Clip:
    """One clip as the notebook uses it.

    keypoints (T, P, 18, 3) pixels and confidence; actions: one name per person (None if
    unlabelled); truth: None, or the twin's ``K``, ``T_cw``, ``head_forward_cam`` (T, P, 3),
    ``centroid_world`` (T, P, 3) and ``heights``.
    """

    id: str
    split: str
    keypoints: np.ndarray
    person_ids: list[int]
    actions: list[str | None]
    image_size: tuple[int, int]
    truth: dict | None = None


def write_dataset(
    root,
    items: list[tuple[str, str, Capture]],
    config: dict | None = None,
    layout: str = "COCO-18",
    anonymous_splits: tuple[str, ...] = (),
) -> Path:
    """Write captures ``(clip_id, split, capture)`` as OpenPose JSON clips plus the index.

    ``layout``: "COCO-18" or "BODY_25" (OpenPose's default model, see
    :func:`~perceptlab.pedestrians.formats.to_body25`). Clips of ``anonymous_splits`` get
    ``person_id`` -1 for everybody, as OpenPose writes without a tracker (their label is
    then clip-wide, given when all people share one). The index is written last, so a
    folder whose ``dataset.json`` exists is complete.
    """
    root = Path(root)
    index = []
    for cid, split, cap in items:
        person_ids = split not in anonymous_splits
        for t in range(cap.keypoints.shape[0]):
            ids = cap.person_ids if person_ids else None
            write_frame(root / cid / frame_name(cid, t), cap.keypoints[t], ids, layout)
        write_json(
            root / "truth" / f"{cid}.json",
            {
                "K": np.round(cap.K, 4),
                "T_cw": np.round(cap.T_cw, 6),
                "heights": cap.heights,
                "head_forward_cam": np.round(cap.head_forward_cam, 4),
                "centroid_world": np.round(cap.centroid_world, 4),
            },
        )
        entry = {"id": cid, "split": split}
        if person_ids:
            entry["people"] = {str(i): a for i, a in zip(cap.person_ids, cap.actions)}
        elif len(set(cap.actions)) == 1:
            entry["action"] = cap.actions[0]  # without ids only a clip-wide label holds
        index.append(entry)
    cap0 = items[0][2]
    write_json(
        root / "dataset.json",
        {
            "actions": list(ACTIONS),
            "fps": cap0.fps,
            "image_size": list(cap0.image_size),
            "clips": index,
            "config": config or {},
        },
    )
    return root


def _is_number(v) -> bool:
    return isinstance(v, int | float) and not isinstance(v, bool) and math.isfinite(v)


def _key_line(text: str, key: str, nth: int = 0) -> int:
    lines = key_lines(text, key)
    return lines[nth] if nth < len(lines) else 1


def _check_index(path: Path, meta, text: str) -> None:
    """Every field of dataset.json, checked; the error names the file, line and field."""
    if not isinstance(meta, dict):
        raise data_error(path, 1, "dataset.json must be a JSON object")
    for key in ("actions", "image_size", "clips"):
        if key not in meta:
            raise data_error(path, 1, f"missing key {key!r}")
    acts = meta["actions"]
    line = _key_line(text, "actions")
    if not isinstance(acts, list) or not acts or not all(isinstance(a, str) for a in acts):
        raise data_error(path, line, f"'actions' must be a non-empty list of names, got {acts!r}")
    if len(set(acts)) != len(acts):
        raise data_error(path, line, f"'actions' lists a name twice: {acts!r}")
    size = meta["image_size"]
    if not (
        isinstance(size, list)
        and len(size) == 2
        and all(isinstance(v, int) and not isinstance(v, bool) and v > 0 for v in size)
    ):
        raise data_error(
            path,
            _key_line(text, "image_size"),
            f"'image_size' must be [width, height] in whole pixels > 0, got {size!r}",
        )
    if "fps" in meta and not (_is_number(meta["fps"]) and meta["fps"] > 0):
        raise data_error(
            path, _key_line(text, "fps"), f"'fps' must be a number > 0, got {meta['fps']!r}"
        )
    if "config" in meta and not isinstance(meta["config"], dict):
        raise data_error(path, _key_line(text, "config"), "'config' must be an object")
    if not isinstance(meta["clips"], list):
        raise data_error(path, _key_line(text, "clips"), "'clips' must be a list")


def _check_entry(path: Path, root: Path, n: int, entry, actions, text: str) -> Path:
    """One clips[n] entry checked -> the clip folder (inside ``root``)."""
    line = _key_line(text, "id", n)
    where = f"clips[{n}]"
    if not isinstance(entry, dict):
        raise data_error(path, line, f"{where} must be an object")
    cid = entry.get("id")
    if not isinstance(cid, str) or not _CLIP_ID.fullmatch(cid) or cid in (".", ".."):
        raise data_error(
            path,
            line,
            f"{where}: id must be a folder name inside the dataset (letters, digits, "
            f"'_', '-', '.'; no path), got {cid!r}",
        )
    folder = (root / cid).resolve()
    if folder.parent != root.resolve():
        raise data_error(path, line, f"{where}: id {cid!r} leaves the dataset folder")
    if entry.get("split") not in SPLITS:
        raise data_error(
            path, line, f"{where}: split must be one of {SPLITS}, got {entry.get('split')!r}"
        )
    people = entry.get("people", {})
    if not isinstance(people, dict):
        raise data_error(path, line, f"{where}: 'people' must be an object {{id: action}}")
    for k in people:
        if not k.lstrip("-").isdigit():
            raise data_error(path, line, f"{where}: people key {k!r} is not a person id")
    for a in [*people.values(), entry.get("action")]:
        if a is not None and a not in actions:
            raise data_error(path, line, f"{where}: action {a!r} is not in actions {actions}")
    return folder


def _check_keypoints(folder: Path, kp: np.ndarray, image_size) -> None:
    """Seen joints must lie in the image (10 % margin): far outside means the wrong
    image_size or a broken detector."""
    w, h = image_size
    seen = kp[..., 2] > 0
    x, y = kp[..., 0], kp[..., 1]
    out = seen & ((x < -0.1 * w) | (x > 1.1 * w) | (y < -0.1 * h) | (y > 1.1 * h))
    if out.any():
        t, p, j = (int(v) for v in np.argwhere(out)[0])
        raise data_error(
            folder,
            None,
            f"frame {t}, person {p}, keypoint {j} at ({x[t, p, j]:.1f}, {y[t, p, j]:.1f}) px "
            f"lies far outside the {w} x {h} image of dataset.json",
        )


_TRUTH_SHAPES = {"K": (3, 3), "T_cw": (4, 4), "head_forward_cam": None, "centroid_world": None}


def read_truth(path, n_frames: int, n_people: int) -> dict:
    """A twin truth file, every field checked against the clip's T frames and P people:
    K (3, 3) with positive focal lengths, T_cw (4, 4), head_forward_cam and centroid_world
    (T, P, 3), heights (P,) > 0; all finite."""
    path = Path(path)
    doc, text = read_json(path)
    if not isinstance(doc, dict):
        raise data_error(path, 1, "truth file must be a JSON object")
    out = {}
    for key, shape in {**_TRUTH_SHAPES, "heights": (n_people,)}.items():
        line = _key_line(text, key)
        if key not in doc:
            raise data_error(path, 1, f"missing key {key!r}")
        want = shape or (n_frames, n_people, 3)
        try:
            arr = np.asarray(doc[key], float)
        except (TypeError, ValueError):
            raise data_error(path, line, f"{key!r} must be an array of numbers") from None
        if arr.shape != want:
            raise data_error(path, line, f"{key!r} has shape {arr.shape}, expected {want}")
        if not np.all(np.isfinite(arr)):
            raise data_error(path, line, f"{key!r} holds NaN or infinite values")
        out[key] = arr
    K = out["K"]
    if K[0, 0] <= 0 or K[1, 1] <= 0:
        raise data_error(path, _key_line(text, "K"), f"'K' needs focal lengths > 0, got {K}")
    if (out["heights"] <= 0).any():
        raise data_error(path, _key_line(text, "heights"), "'heights' must be > 0 m")
    out["heights"] = [float(v) for v in out["heights"]]
    return out


def load_dataset(root) -> tuple[dict, list[Clip]]:
    """Read ``dataset.json`` and every clip it lists -> (index, clips).

    Every field of the index and of ``truth/<id>.json`` is validated (the error names the
    file, the line and the field); clip ids must name folders inside ``root``.
    """
    root = Path(root)
    path = root / "dataset.json"
    if not path.exists():
        raise MissingFileError(path, None, "no dataset index (see perceptlab.pedestrians.clips)")
    meta, text = read_json(path)
    _check_index(path, meta, text)
    clips = []
    for n, entry in enumerate(meta["clips"]):
        folder = _check_entry(path, root, n, entry, meta["actions"], text)
        ids, kp = read_clip(folder)
        _check_keypoints(folder, kp, meta["image_size"])
        people = entry.get("people", {})
        acts = [people.get(str(i), entry.get("action")) for i in ids]
        tpath = root / "truth" / f"{entry['id']}.json"
        truth = read_truth(tpath, *kp.shape[:2]) if tpath.exists() else None
        clips.append(
            Clip(entry["id"], entry["split"], kp, ids, acts, tuple(meta["image_size"]), truth)
        )
    return meta, clips


def generate_twin(config: dict, progress: bool = False) -> list[tuple[str, str, Capture]]:
    """Simulate the twin described by ``config``: ``per_action`` = {split: clips per action}
    single-person clips, ``n_scenes`` scenes of ``people`` = [min, max] pedestrians,
    ``n_frames`` frames each, ``seed``."""
    from tqdm.auto import tqdm

    rng = np.random.default_rng(config["seed"])
    noise = DetectorNoise(**config.get("noise", {}))
    jobs = [
        (split, [a]) for split, n in config["per_action"].items() for a in ACTIONS for _ in range(n)
    ]
    lo, hi = config["people"]
    for _ in range(config["n_scenes"]):
        k = int(rng.integers(lo, hi + 1))
        jobs.append(("scene", list(rng.choice(ACTIONS, size=k))))
    items = []
    for i, (split, acts) in enumerate(tqdm(jobs, desc="twin clips", disable=not progress)):
        spread = 0.0 if len(acts) == 1 else 2.5
        cap = simulate(
            [str(a) for a in acts],
            rng,
            config["n_frames"],
            spread=spread,
            distance=(4.0, 12.0) if len(acts) == 1 else (3.0, 8.0),
            noise=noise,
        )
        items.append((f"c{i:04d}", split, cap))
    return items


class OpenPoseJsonSource:
    """Keypoints read from OpenPose JSON folders (the stubs, or a real pose estimator)."""

    name = "OpenPose JSON (per-frame people[].pose_keypoints_2d)"

    def __init__(self, root):
        self.root = Path(root)

    def load(self) -> tuple[dict, list[Clip]]:
        """(the ``dataset.json`` index, the clips) read from ``root``; see :func:`load_dataset`."""
        return load_dataset(self.root)


class TwinSource(OpenPoseJsonSource):
    """The twin's projected joints with detector-like noise, generated into ``root`` when
    missing or made with another config (cached by ``dataset.json``'s ``config``), then read
    back through the same OpenPose JSON loader."""

    name = "skeleton twin (projected OpenPose-18 joints with detector-like noise)"

    def __init__(self, root, config: dict, progress: bool = True):
        super().__init__(root)
        self.config, self.progress = dict(config), progress

    def is_current(self) -> bool:
        """True when ``root/dataset.json`` exists, parses and records this source's config."""
        idx = self.root / "dataset.json"
        try:
            return idx.exists() and json.loads(idx.read_text()).get("config") == self.config
        except (OSError, ValueError):
            return False

    def load(self) -> tuple[dict, list[Clip]]:
        """Generate the twin into ``root`` unless it is current, then read it back.

        Returns (the ``dataset.json`` index, the clips), as :meth:`OpenPoseJsonSource.load`.
        """
        # built in a temporary sibling and swapped in whole; a changed config or an
        # unreadable index rebuilds
        cached_dir(
            self.root,
            self.config,
            lambda tmp: write_dataset(tmp, generate_twin(self.config, self.progress), self.config),
            check=lambda root: self.is_current(),
        )
        return load_dataset(self.root)
