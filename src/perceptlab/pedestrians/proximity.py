"""Distances between people (paper 002, section 4.5) and the thesis's accuracy (Fig. 5.7).

Image-plane method (the thesis's): each person's centroid is the mean of the neck and
the two hips; distances are taken between centroids in the image. To give metres it is
scaled by the pair's metres-per-pixel, read off a torso-length prior (neck to mid-hip ~
0.29 of the standing height, 0.50 m for an average adult): the depth *difference*
between the two people is ignored, which is the 2D limitation the thesis names.
Metric method (added here): each person's depth from the same prior, ``Z = f L / l_px``,
the centroid back-projected to 3D at that depth, distances in 3D (camera frame).
Ground-plane method (added here, needs the camera's pose over the floor, as a robot's
mounting calibration gives it): the mid-ankle pixel's ray meets the floor z = 0, and
distances are taken on the floor.
"""

from __future__ import annotations

import numpy as np

from perceptlab.pedestrians.actions import torso_length_px
from perceptlab.pedestrians.formats import centroid

TORSO_PRIOR_M = 0.50

# Figure 5.7: (video, pair) -> (GT m, P m, printed accuracy %)
THESIS_FIGURE_5_7 = {
    ("Video 1", "AB"): (1.74, 1.58, 90.8),
    ("Video 1", "AC"): (1.98, 1.67, 84.3),
    ("Video 1", "BC"): (2.56, 3.24, 73.4),
    ("Video 2", "AB"): (2.00, 1.60, 80.0),
    ("Video 2", "AC"): (1.98, 2.32, 82.8),
    ("Video 2", "BC"): (2.47, 0.79, 31.6),
    ("Video 3", "AB"): (1.74, 0.78, 44.5),
    ("Video 3", "AC"): (2.47, 1.50, 35.3),
    ("Video 3", "BC"): (1.42, 0.80, 56.3),
}
THESIS_PRINTED_PAIR_MEANS = {"AB": 71.8, "AC": 67.5, "BC": 53.8}
THESIS_PRINTED_OVERALL = 64.4


def thesis_accuracy(gt, pred) -> np.ndarray:
    """Per-pair accuracy ``1 - |GT - P| / GT`` (Figure 5.7); unclipped, so it goes
    negative when the error exceeds the true distance."""
    gt, pred = np.asarray(gt, float), np.asarray(pred, float)
    if (gt <= 0).any():
        raise ValueError("true distances must be positive")
    return 1.0 - np.abs(gt - pred) / gt


def recompute_figure_5_7() -> dict:
    """Every per-pair value of Figure 5.7 from its GT and P, beside the printed one.

    Returns ``rows`` (video, pair, gt, p, printed %, recomputed %, agrees: within the 0.05
    point rounding of the print), per-pair-type means and overall means of the printed
    and of the recomputed values, and the MAE in metres.
    """
    rows = []
    for (video, pair), (gt, p, printed) in THESIS_FIGURE_5_7.items():
        rec = 100 * float(thesis_accuracy(gt, p))
        rows.append(
            {
                "video": video,
                "pair": pair,
                "gt_m": gt,
                "p_m": p,
                "printed_pct": printed,
                "recomputed_pct": rec,
                "agrees": abs(rec - printed) <= 0.05 + 1e-9,
            }
        )
    pairs = sorted({r["pair"] for r in rows})
    per_pair = {
        k: {
            "printed": float(np.mean([r["printed_pct"] for r in rows if r["pair"] == k])),
            "recomputed": float(np.mean([r["recomputed_pct"] for r in rows if r["pair"] == k])),
        }
        for k in pairs
    }
    return {
        "rows": rows,
        "per_pair": per_pair,
        "printed_mean": float(np.mean([r["printed_pct"] for r in rows])),
        "recomputed_mean": float(np.mean([r["recomputed_pct"] for r in rows])),
        "mae_m": float(np.mean([abs(r["gt_m"] - r["p_m"]) for r in rows])),
    }


def person_geometry(
    tracks: np.ndarray, K: np.ndarray, torso_prior_m: float = TORSO_PRIOR_M
) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """From pedestrian tracks (P, T, 18, 3), the last frame being "now":

    centroids (P, 2) px in the last frame, metres-per-pixel (P,) from the median torso
    length over the track, and camera-frame centroids (P, 3) in metres. NaN where a
    person has no centroid or no torso.
    """
    tracks = np.asarray(tracks, float)
    c = centroid(tracks[:, -1])
    torso = torso_length_px(tracks)  # (P, T), all people at once
    seen = np.isfinite(torso).any(1)
    l_px = np.full(len(tracks), np.nan)
    if seen.any():  # a track without any torso stays NaN (nanmedian would warn)
        l_px[seen] = np.nanmedian(torso[seen], axis=1)
    mpp = torso_prior_m / l_px
    f = 0.5 * (K[0, 0] + K[1, 1])
    z = f * mpp
    xyz = (
        np.stack([(c[:, 0] - K[0, 2]) / K[0, 0] * z, (c[:, 1] - K[1, 2]) / K[1, 1] * z, z], -1)
        if len(tracks)
        else np.zeros((0, 3))
    )
    return c, mpp, xyz


def pair_distances(
    tracks: np.ndarray, K: np.ndarray, torso_prior_m: float = TORSO_PRIOR_M
) -> list[dict]:
    """All pairs (i < j) of pedestrian tracks -> [{"i", "j", "image_px", "image_plane_m",
    "metric_m"}]; NaN where a person lacks a centroid or torso. No pairs for P < 2."""
    c, mpp, xyz = person_geometry(tracks, K, torso_prior_m)
    i, j = np.triu_indices(len(c), k=1)  # (0, 1), (0, 2), ..., (1, 2), ...
    px = np.linalg.norm(c[i] - c[j], axis=-1)
    plane = px * ((mpp[i] + mpp[j]) / 2)
    metric = np.linalg.norm(xyz[i] - xyz[j], axis=-1)
    return [
        {"i": a, "j": b, "image_px": p, "image_plane_m": q, "metric_m": m}
        for a, b, p, q, m in zip(
            i.tolist(), j.tolist(), px.tolist(), plane.tolist(), metric.tolist(), strict=True
        )
    ]


def ground_positions(
    people: np.ndarray, K: np.ndarray, T_cw: np.ndarray, ankle_height_m: float = 0.07
) -> np.ndarray:
    """Floor positions (P, 2) in world metres of people (P, 18, 3): the mean of the detected
    ankles (keypoints 10, 13) cast onto the plane ``z = ankle_height_m`` (the ankle joint
    stands about 7 cm above the sole); NaN without ankles or when the ray does not reach
    that plane."""
    ank = np.asarray(people, float)[:, [10, 13], :]
    w = (ank[..., 2] > 0).astype(float)
    with np.errstate(invalid="ignore", divide="ignore"):
        uv = (ank[..., :2] * w[..., None]).sum(1) / w.sum(1)[:, None]
    rays = np.concatenate([uv, np.ones((len(uv), 1))], 1) @ np.linalg.inv(K).T
    R_wc = T_cw[:3, :3].T
    origin = -R_wc @ T_cw[:3, 3]
    d = rays @ R_wc.T
    with np.errstate(invalid="ignore", divide="ignore"):
        s = (ankle_height_m - origin[2]) / d[:, 2]
    pts = origin[None, :2] + s[:, None] * d[:, :2]
    pts[~(s > 0)] = np.nan
    return pts


def evaluate_proximity(
    clips, K=None, window: int = 10, stride: int = 5, torso_prior_m: float = TORSO_PRIOR_M
) -> dict:
    """Both methods against the twin's true floor distances (between true centroids,
    horizontally, as a tape on the floor measures), every ``stride`` frames, each using the
    last ``window`` frames of the tracks. ``K`` None: the clip's own intrinsics (a robot
    knows its calibration). Pairs where a method has no answer are left out of all
    methods. -> arrays gt, image_plane, metric, ground_plane (metres)."""
    gt, img, met, gnd = [], [], [], []
    for c in clips:
        if c.truth is None or c.keypoints.shape[1] < 2:
            continue
        Kc = np.asarray(c.truth["K"]) if K is None else K
        tracks = np.moveaxis(c.keypoints, 1, 0)
        for t in range(window - 1, c.keypoints.shape[0], stride):
            cen = c.truth["centroid_world"][t]
            floor = ground_positions(c.keypoints[t], Kc, np.asarray(c.truth["T_cw"]))
            for d in pair_distances(tracks[:, t - window + 1 : t + 1], Kc, torso_prior_m):
                g = float(np.linalg.norm(floor[d["i"]] - floor[d["j"]]))
                if not all(np.isfinite([d["image_plane_m"], d["metric_m"], g])):
                    continue
                gt.append(float(np.linalg.norm((cen[d["i"]] - cen[d["j"]])[:2])))
                img.append(d["image_plane_m"])
                met.append(d["metric_m"])
                gnd.append(g)
    return {
        "gt": np.asarray(gt),
        "image_plane": np.asarray(img),
        "metric": np.asarray(met),
        "ground_plane": np.asarray(gnd),
    }
