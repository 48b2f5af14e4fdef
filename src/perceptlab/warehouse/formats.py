"""Loaders of the warehouse data folder (layout: :mod:`.twin`); bad input names file and line."""

from __future__ import annotations

import json
import math
from dataclasses import dataclass
from pathlib import Path

import cv2
import numpy as np

from perceptlab.sim import PinholeCamera

N_KEYPOINTS = 17


def load_camera(data_dir) -> tuple[PinholeCamera, dict]:
    """``camera.json`` -> (PinholeCamera, the whole record)."""
    path = Path(data_dir) / "camera.json"
    try:
        rec = json.loads(path.read_text())
        cam = PinholeCamera.from_intrinsics(
            rec["fx"], rec["fy"], rec["cx"], rec["cy"], rec["width"], rec["height"]
        )
    except FileNotFoundError:
        raise FileNotFoundError(f"{path}: camera file missing") from None
    except (KeyError, TypeError, ValueError, json.JSONDecodeError) as exc:
        raise ValueError(f"{path}: bad camera record ({exc})") from None
    rec.setdefault("depth_scale", 1000.0)
    return cam, rec


@dataclass
class Annotations:
    """Person detections of one split: ``keypoints`` (N, 17, 4) x, y px, confidence,
    validated depth m; ``boxes`` (N, 4) x0, y0, x1, y1 px; ``distance`` (N,) m;
    ``distance_clustered`` (N,); ``position`` (N, 2) robot-frame x, y m (ground truth); ``frames``,
    ``images``, ``depth_maps`` (N,) relative paths."""

    keypoints: np.ndarray
    boxes: np.ndarray
    distance: np.ndarray
    distance_clustered: np.ndarray
    position: np.ndarray
    frames: list
    images: list
    depth_maps: list

    def __len__(self) -> int:
        return len(self.distance)

    def subset(self, idx) -> Annotations:
        idx = np.asarray(idx)
        pick = [self.frames[i] for i in idx], [self.images[i] for i in idx]
        return Annotations(
            self.keypoints[idx],
            self.boxes[idx],
            self.distance[idx],
            self.distance_clustered[idx],
            self.position[idx],
            *pick,
            [self.depth_maps[i] for i in idx],
        )


def _fail(path, lineno, msg):
    raise ValueError(f"{path}:{lineno}: {msg}")


def load_annotations(path, camera: PinholeCamera) -> Annotations:
    """Read one ``annotations_<split>.jsonl``; every bad line fails with file and line.

    Rejected: invalid JSON, a keypoint list that is not 17 x [x, y, confidence, depth],
    non-finite numbers, a negative/zero/NaN distance, a box that is empty or outside the
    ``camera`` image.
    """
    path = Path(path)
    if not path.exists():
        raise FileNotFoundError(f"{path}: annotation file missing")
    kps, boxes, dist, dcl, pos, frames, images, dmaps = [], [], [], [], [], [], [], []
    W, H = camera.width, camera.height
    for lineno, line in enumerate(path.read_text().splitlines(), 1):
        if not line.strip():
            continue
        try:
            rec = json.loads(line)
        except json.JSONDecodeError as exc:
            _fail(path, lineno, f"invalid JSON ({exc.msg})")
        if not isinstance(rec, dict):
            _fail(path, lineno, "expected a JSON object")
        for key in ("keypoints", "box", "distance", "image", "depth_map"):
            if key not in rec:
                _fail(path, lineno, f"missing field {key!r}")
        kp = rec["keypoints"]
        if (
            not isinstance(kp, list)
            or len(kp) != N_KEYPOINTS
            or any(not isinstance(k, list) or len(k) != 4 for k in kp)
        ):
            n = len(kp) if isinstance(kp, list) else type(kp).__name__
            _fail(
                path,
                lineno,
                f"'keypoints' must be {N_KEYPOINTS} x [x, y, confidence, depth], got {n} entries",
            )
        try:
            kp = np.asarray(kp, float)
            box = np.asarray(rec["box"], float)
            d = float(rec["distance"])
        except (TypeError, ValueError):
            _fail(path, lineno, "non-numeric keypoints, box or distance")
        if not np.isfinite(kp).all():
            _fail(path, lineno, "non-finite keypoint values")
        if not (math.isfinite(d) and d > 0):
            _fail(path, lineno, f"distance must be a positive finite number, got {rec['distance']}")
        if box.shape != (4,) or not np.isfinite(box).all():
            _fail(path, lineno, f"'box' must be [x0, y0, x1, y1], got {rec['box']}")
        x0, y0, x1, y1 = box
        if not (0 <= x0 < x1 <= W and 0 <= y0 < y1 <= H):
            _fail(path, lineno, f"box {rec['box']} is empty or outside the {W}x{H} image")
        kps.append(kp)
        boxes.append(box)
        dist.append(d)
        dcl.append(float(rec.get("distance_clustered", d) or d))
        pos.append(rec.get("position", [np.nan, np.nan]))
        frames.append(str(rec.get("frame", rec["image"])))
        images.append(rec["image"])
        dmaps.append(rec["depth_map"])
    if not dist:
        raise ValueError(f"{path}: no annotations")
    return Annotations(
        np.stack(kps),
        np.stack(boxes),
        np.array(dist),
        np.array(dcl),
        np.asarray(pos, float),
        frames,
        images,
        dmaps,
    )


def read_rgb(path) -> np.ndarray:
    img = cv2.imread(str(path), cv2.IMREAD_COLOR)
    if img is None:
        raise FileNotFoundError(f"{path}: cannot read image")
    return img[..., ::-1].copy()


def read_depth(path, depth_scale: float = 1000.0) -> np.ndarray:
    """uint16 depth PNG -> float32 metres (0 = no return)."""
    img = cv2.imread(str(path), cv2.IMREAD_UNCHANGED)
    if img is None:
        raise FileNotFoundError(f"{path}: cannot read depth map")
    if img.ndim != 2:
        raise ValueError(f"{path}: depth map must be single-channel, got shape {img.shape}")
    return img.astype(np.float32) / float(depth_scale)


def load_freespace(data_dir, split: str) -> tuple[np.ndarray, np.ndarray, list]:
    """Images (N, H, W, 3) uint8 and masks (N, H, W) uint8 (1 = free space) of a split.

    Reads ``freespace_<split>.txt``; a missing file or a mask whose size differs from
    its image fails naming the list file, the line and both files.
    """
    data_dir = Path(data_dir)
    lst = data_dir / f"freespace_{split}.txt"
    if not lst.exists():
        raise FileNotFoundError(f"{lst}: free-space list missing")
    imgs, masks, names = [], [], []
    for lineno, line in enumerate(lst.read_text().splitlines(), 1):
        if not line.strip():
            continue
        parts = line.split()
        if len(parts) != 2:
            _fail(lst, lineno, f"expected 'image mask', got {line!r}")
        img_p, mask_p = data_dir / parts[0], data_dir / parts[1]
        img = read_rgb(img_p)
        m = cv2.imread(str(mask_p), cv2.IMREAD_GRAYSCALE)
        if m is None:
            _fail(lst, lineno, f"cannot read mask {mask_p}")
        if m.shape != img.shape[:2]:
            _fail(
                lst,
                lineno,
                f"mask {mask_p} is {m.shape[1]}x{m.shape[0]} but image "
                f"{img_p} is {img.shape[1]}x{img.shape[0]}",
            )
        imgs.append(img)
        masks.append((m > 127).astype(np.uint8))
        names.append(parts[0])
    if not imgs:
        raise ValueError(f"{lst}: no image/mask pairs")
    if len({i.shape for i in imgs}) != 1:
        raise ValueError(f"{lst}: images of different sizes")
    return np.stack(imgs), np.stack(masks), names
