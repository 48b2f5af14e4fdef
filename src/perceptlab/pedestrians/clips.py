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
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from perceptlab.io import write_json
from perceptlab.pedestrians.formats import frame_name, read_clip, write_frame
from perceptlab.pedestrians.motion import ACTIONS
from perceptlab.pedestrians.twin import Capture, DetectorNoise, simulate

SPLITS = ("train", "val", "scene")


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


def write_dataset(root, items: list[tuple[str, str, Capture]], config: dict | None = None) -> Path:
    """Write captures ``(clip_id, split, capture)`` as OpenPose JSON clips plus the index.

    The index is written last, so a folder whose ``dataset.json`` exists is complete.
    """
    root = Path(root)
    index = []
    for cid, split, cap in items:
        for t in range(cap.keypoints.shape[0]):
            write_frame(root / cid / frame_name(cid, t), cap.keypoints[t], cap.person_ids)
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
        index.append(
            {
                "id": cid,
                "split": split,
                "people": {str(i): a for i, a in zip(cap.person_ids, cap.actions)},
            }
        )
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


def load_dataset(root) -> tuple[dict, list[Clip]]:
    """Read ``dataset.json`` and every clip it lists -> (index, clips)."""
    root = Path(root)
    path = root / "dataset.json"
    if not path.exists():
        raise FileNotFoundError(f"{path}: no dataset index (see perceptlab.pedestrians.clips)")
    try:
        meta = json.loads(path.read_text())
    except json.JSONDecodeError as exc:
        raise ValueError(f"{path}: line {exc.lineno}: not valid JSON ({exc.msg})") from None
    for key in ("actions", "image_size", "clips"):
        if key not in meta:
            raise ValueError(f"{path}: missing key {key!r}")
    clips = []
    for n, entry in enumerate(meta["clips"]):
        where = f"{path}: clips[{n}]"
        if entry.get("split") not in SPLITS:
            raise ValueError(f"{where}: split must be one of {SPLITS}, got {entry.get('split')!r}")
        ids, kp = read_clip(root / entry["id"])
        people = entry.get("people", {})
        acts = [people.get(str(i), entry.get("action")) for i in ids]
        for a in acts:
            if a is not None and a not in meta["actions"]:
                raise ValueError(f"{where}: action {a!r} is not in actions {meta['actions']}")
        tpath = root / "truth" / f"{entry['id']}.json"
        truth = None
        if tpath.exists():
            truth = {
                k: np.asarray(v) if k != "heights" else v
                for k, v in json.loads(tpath.read_text()).items()
            }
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
        idx = self.root / "dataset.json"
        return idx.exists() and json.loads(idx.read_text()).get("config") == self.config

    def load(self) -> tuple[dict, list[Clip]]:
        if not self.is_current():
            import shutil
            import tempfile

            self.root.parent.mkdir(parents=True, exist_ok=True)
            tmp = Path(tempfile.mkdtemp(prefix=".pedestrians.", dir=self.root.parent))
            try:
                write_dataset(tmp, generate_twin(self.config, self.progress), self.config)
                if self.root.exists():
                    shutil.rmtree(self.root)
                tmp.rename(self.root)
            finally:
                shutil.rmtree(tmp, ignore_errors=True)
        return load_dataset(self.root)
