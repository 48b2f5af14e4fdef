"""OpenPose's per-frame JSON (paper 002, sections 3.4 and 4.2): writer, strict loader, clips.

OpenPose (``--write_json``) writes one file per frame, ``<video>_<frame:012d>_keypoints.json``,
holding ``{"version": 1.3, "people": [{"person_id": [-1], "pose_keypoints_2d": [x0, y0, c0,
x1, ...], ...}]}``; with the COCO model that is 18 keypoints x (x, y, confidence) in the
order of Figure 3.8, a missed keypoint written as 0, 0, 0. The twin writes exactly that
(one person per line, with its tracker ids in ``person_id``), so the loader that reads
the stubs is the loader that reads a real pose estimator's output.
"""

from __future__ import annotations

import json
import math
import re
from pathlib import Path

import numpy as np

from perceptlab.io import write_text

N_KEYPOINTS = 18
_EMPTY = (
    '"face_keypoints_2d":[],"hand_left_keypoints_2d":[],"hand_right_keypoints_2d":[],'
    '"pose_keypoints_3d":[],"face_keypoints_3d":[],"hand_left_keypoints_3d":[],'
    '"hand_right_keypoints_3d":[]'
)


def frame_name(video: str, index: int) -> str:
    """OpenPose's file name for frame ``index`` of ``video``."""
    return f"{video}_{index:012d}_keypoints.json"


def format_frame(people: np.ndarray, person_ids=None) -> str:
    """OpenPose JSON text for one frame; ``people`` (P, 18, 3) pixel x, y, confidence."""
    people = np.asarray(people, float).reshape(-1, N_KEYPOINTS, 3)
    ids = [-1] * len(people) if person_ids is None else [int(i) for i in person_ids]
    if len(ids) != len(people):
        raise ValueError(f"person_ids has {len(ids)} entries for {len(people)} people")
    rows = []
    for pid, kp in zip(ids, people):
        vals = ",".join(f"{v:.3f}".rstrip("0").rstrip(".") if v else "0" for v in kp.ravel())
        rows.append(f'{{"person_id":[{pid}],"pose_keypoints_2d":[{vals}],{_EMPTY}}}')
    return '{"version":1.3,"people":[\n' + ",\n".join(rows) + "\n]}\n"


def write_frame(path, people: np.ndarray, person_ids=None) -> Path:
    """Write one frame in OpenPose's JSON form, atomically."""
    return write_text(path, format_frame(people, person_ids))


def _lines_of(text: str, key: str) -> list[int]:
    return [text.count("\n", 0, m.start()) + 1 for m in re.finditer(f'"{key}"', text)]


def read_frame(path) -> tuple[list[int], np.ndarray]:
    """Read one OpenPose JSON frame -> (person ids, keypoints (P, 18, 3)).

    Raises ValueError naming the file (and the line of the offending person) for invalid
    JSON, a missing ``people`` list, a ``pose_keypoints_2d`` that is not 18 x 3 numbers
    (e.g. BODY_25 output, 75 values), NaN or infinite values, or negative confidences.
    """
    path = Path(path)
    text = path.read_text()
    try:
        doc = json.loads(text)
    except json.JSONDecodeError as exc:
        raise ValueError(f"{path}: line {exc.lineno}: not valid JSON ({exc.msg})") from None
    if not isinstance(doc, dict) or not isinstance(doc.get("people"), list):
        raise ValueError(f"{path}: line 1: no 'people' list (not OpenPose --write_json output)")
    lines = _lines_of(text, "pose_keypoints_2d")
    ids, out = [], np.zeros((len(doc["people"]), N_KEYPOINTS, 3))
    for i, person in enumerate(doc["people"]):
        line = lines[i] if i < len(lines) else 1
        where = f"{path}: line {line}: people[{i}].pose_keypoints_2d"
        vals = person.get("pose_keypoints_2d") if isinstance(person, dict) else None
        if not isinstance(vals, list):
            raise ValueError(f"{where} is missing")
        if len(vals) != 3 * N_KEYPOINTS:
            raise ValueError(
                f"{where} has {len(vals)} values, expected {3 * N_KEYPOINTS} "
                "(18 keypoints x (x, y, confidence), the COCO-18 layout)"
            )
        if not all(isinstance(v, int | float) and not isinstance(v, bool) for v in vals):
            raise ValueError(f"{where} holds a value that is not a number")
        if not all(math.isfinite(v) for v in vals):
            raise ValueError(f"{where} holds NaN or infinite values")
        kp = np.asarray(vals, float).reshape(N_KEYPOINTS, 3)
        if (kp[:, 2] < 0).any():
            j = int(np.argmax(kp[:, 2] < 0))
            raise ValueError(f"{where}: keypoint {j} has negative confidence {kp[j, 2]}")
        out[i] = kp
        pid = person.get("person_id", [-1])
        ids.append(
            int(pid[0] if isinstance(pid, list) and pid else pid if isinstance(pid, int) else -1)
        )
    return ids, out


def centroid(kp: np.ndarray) -> np.ndarray:
    """Thesis centroid (section 4.5) of keypoints (..., 18, 3): mean of the detected ones
    among neck (1), right hip (8) and left hip (11); NaN where none is detected."""
    pts = kp[..., [1, 8, 11], :]
    w = (pts[..., 2] > 0).astype(float)
    with np.errstate(invalid="ignore", divide="ignore"):
        return (pts[..., :2] * w[..., None]).sum(-2) / w.sum(-1)[..., None]


def _track(
    frames: list[tuple[list[int], np.ndarray]], max_jump_px: float = 120.0
) -> tuple[list[int], np.ndarray]:
    """Stack frames into (T, P, 18, 3). People with ids >= 0 are matched by id; untracked
    people (id -1, OpenPose's default) are linked greedily to the nearest centroid of the
    previous frame, a new track starting when none is within ``max_jump_px`` pixels."""
    tracks: dict[int, dict[int, np.ndarray]] = {}
    last: dict[int, np.ndarray] = {}
    next_id = max([i for ids, _ in frames for i in ids] + [-1]) + 1
    for t, (ids, kps) in enumerate(frames):
        used: set[int] = set()
        for pid, kp in zip(ids, kps):
            c = centroid(kp)
            if pid < 0:
                cands = [
                    (float(np.linalg.norm(c - last[k])), k)
                    for k in last
                    if k not in used and t - 1 in tracks[k]
                ]
                cands = [ck for ck in cands if np.isfinite(ck[0]) and ck[0] < max_jump_px]
                if cands:
                    pid = min(cands)[1]
                else:
                    pid, next_id = next_id, next_id + 1
            used.add(pid)
            tracks.setdefault(pid, {})[t] = kp
            if np.all(np.isfinite(c)):
                last[pid] = c
    order = sorted(tracks)
    out = np.zeros((len(frames), len(order), N_KEYPOINTS, 3))
    for p, pid in enumerate(order):
        for t, kp in tracks[pid].items():
            out[t, p] = kp
    return order, out


def read_clip(folder) -> tuple[list[int], np.ndarray]:
    """All ``*_keypoints.json`` frames of a folder, in frame order -> (ids, (T, P, 18, 3))."""
    folder = Path(folder)
    files = sorted(folder.glob("*_keypoints.json"))
    if not files:
        raise ValueError(f"{folder}: no *_keypoints.json frames (OpenPose --write_json output)")
    return _track([read_frame(f) for f in files])
