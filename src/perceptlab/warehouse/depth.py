"""Auxiliary depth of keypoints and the LiDAR ground truth distance (paper 001, section 3.2).

Depth validation (section 3.2, Figure 3B): the depth of a keypoint is kept only when the
pixels of its 5 x 5 window "are in agreement". Our agreement test: at least
``min_valid`` of the 25 pixels have a return, and the spread of those returns (the
10th to 90th percentile range) is below ``max_spread`` m; the keypoint then gets the
window's median depth, otherwise 0. A keypoint near a silhouette mixes person and
background depths and fails; so does one on a reflective patch with no return.
"""

from __future__ import annotations

import numpy as np

CONFIDENCE_THRESHOLD = 0.2  # section 4.1: only keypoints above 20 % confidence count


def validate_keypoint_depth(
    depth: np.ndarray,
    keypoints: np.ndarray,
    window: int = 5,
    min_valid: int = 13,
    max_spread: float = 0.15,
    conf_threshold: float = CONFIDENCE_THRESHOLD,
) -> np.ndarray:
    """Validated depth (K,) in metres (0 = none) of keypoints (K, >=3: x, y, confidence).

    ``depth`` (H, W) metres, 0 = no return. Keypoints at or below ``conf_threshold`` or
    whose window leaves the image get 0.
    """
    depth = np.asarray(depth, np.float32)
    kp = np.asarray(keypoints, float)
    if depth.ndim != 2:
        raise ValueError(f"depth must be (H, W), got {depth.shape}")
    if kp.ndim != 2 or kp.shape[1] < 3:
        raise ValueError(f"keypoints must be (K, 3) x, y, confidence; got {kp.shape}")
    if window % 2 != 1 or window < 1:
        raise ValueError(f"window must be an odd positive size, got {window}")
    H, W = depth.shape
    r = window // 2
    out = np.zeros(len(kp), np.float32)
    for k, (x, y, c) in enumerate(kp[:, :3]):
        if not (c > conf_threshold) or not np.isfinite(x + y):
            continue
        u, v = int(round(x)), int(round(y))
        if u - r < 0 or v - r < 0 or u + r >= W or v + r >= H:
            continue
        vals = depth[v - r : v + r + 1, u - r : u + r + 1].ravel()
        vals = vals[vals > 0]
        if len(vals) < min_valid:
            continue
        lo, hi = np.percentile(vals, [10, 90])
        if hi - lo < max_spread:
            out[k] = float(np.median(vals))
    return out


def depth_to_range(camera, keypoints: np.ndarray, depth: np.ndarray) -> np.ndarray:
    """z-depth (K,) along keypoint pixels (K, 2+) -> Euclidean range from the camera (K,)."""
    kp = np.asarray(keypoints, float)
    rx = (kp[:, 0] - camera.cx) / camera.fx
    ry = (kp[:, 1] - camera.cy) / camera.fy
    return np.asarray(depth, float) * np.sqrt(1 + rx**2 + ry**2)


def lidar_pixels(
    camera, beam_step_deg: float = 2.0, n_beams: int = 16, col_step: int = 2
) -> tuple[np.ndarray, np.ndarray]:
    """Image rows and columns sampled by a Velodyne-Puck-like LiDAR mounted with the camera.

    16 beams 2 degrees apart (+-15 degrees) and one point every ``col_step`` pixels
    (about 0.2 degrees at fx = 600). Returns (rows, cols) integer index arrays.
    """
    angles = np.deg2rad((np.arange(n_beams) - (n_beams - 1) / 2) * beam_step_deg)
    rows = np.round(camera.cy + camera.fy * np.tan(angles)).astype(int)
    rows = rows[(rows >= 0) & (rows < camera.height)]
    cols = np.arange(0, camera.width, max(1, int(round(col_step * camera.fx / 600))))
    return rows, cols


def ground_truth_distance(
    camera,
    ideal_depth: np.ndarray,
    instance: np.ndarray,
    instance_id: int,
    box,
    rng: np.random.Generator,
    noise_m: float = 0.03,
) -> tuple[float, float, int]:
    """Ground-truth distance of a person as the paper measured it (section 3.2, Figure 3D).

    LiDAR points inside the box (x0, y0, x1, y1) are split into foreground and background;
    the distance is the median range of the foreground points. Returns ``(distance,
    distance_clustered, n_points)``: ``distance`` takes as foreground the points that hit
    the person (the renderer knows), ``distance_clustered`` splits the ranges in two by
    2-means and takes the nearer cluster, as an annotation pipeline without labels would
    (a rack in front of the person then becomes the "foreground"). NaN when fewer than 3
    LiDAR points hit the person.
    """
    rows, cols = lidar_pixels(camera)
    x0, y0, x1, y1 = (int(round(b)) for b in box)
    rows = rows[(rows >= y0) & (rows < y1)]
    cols = cols[(cols >= x0) & (cols < x1)]
    if len(rows) == 0 or len(cols) == 0:
        return float("nan"), float("nan"), 0
    rr, cc = np.meshgrid(rows, cols, indexing="ij")
    z = ideal_depth[rr, cc].ravel().astype(float)
    hit = z > 0
    inst = instance[rr, cc].ravel()[hit]
    uv = np.stack([cc.ravel()[hit], rr.ravel()[hit]], 1)
    ranges = depth_to_range(camera, uv, z[hit]) + rng.normal(0, noise_m, hit.sum())
    on_person = inst == instance_id
    if on_person.sum() < 3:
        return float("nan"), float("nan"), int(on_person.sum())
    return float(np.median(ranges[on_person])), _nearer_cluster_median(ranges), int(on_person.sum())


def _nearer_cluster_median(values: np.ndarray, iters: int = 20) -> float:
    """Median of the nearer of two 1-D k-means clusters."""
    v = np.sort(values)
    lo, hi = v[0], v[-1]
    if hi - lo < 1e-6:
        return float(np.median(v))
    for _ in range(iters):
        near = np.abs(v - lo) <= np.abs(v - hi)
        lo, hi = v[near].mean(), v[~near].mean() if (~near).any() else hi
    return float(np.median(v[np.abs(v - lo) <= np.abs(v - hi)]))
