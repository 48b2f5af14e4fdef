"""Identities for skeletons that come without them, and how well they are kept.

OpenPose writes every frame's people in no particular order with ``person_id`` -1, yet
ST-GCN's per-pedestrian windows (paper 002, sections 4.2-4.3) need one track per person.
:class:`PoseTracker` links the detections of each new frame to the live tracks by one
global assignment (:func:`scipy.optimize.linear_sum_assignment`) on an object keypoint
similarity (COCO's OKS) between a detection and the track's constant-velocity prediction;
a track that finds no detection survives ``max_missed`` frames before it is closed, so a
person hidden for a moment keeps their id.

:func:`identity_metrics` scores a tracker against known identities: identity switches
(CLEAR-MOT's IDSW: a true person's assigned track changes) and IDF1 (Ristani et al. 2016:
the share of detections given the identity of the one-to-one best match between true and
predicted trajectories).
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np
from scipy.optimize import linear_sum_assignment

# COCO keypoint-similarity constants (per-keypoint spread of human annotations, Lin et al.
# 2014) in OpenPose-18 order, the neck taking the shoulders' value.
COCO_SIGMAS = np.array(
    [
        0.026,
        0.079,
        0.079,
        0.072,
        0.062,
        0.079,
        0.072,
        0.062,
        0.107,
        0.087,
        0.089,
        0.107,
        0.087,
        0.089,
        0.025,
        0.025,
        0.035,
        0.035,
    ]
)


def keypoint_similarity(a: np.ndarray, b: np.ndarray, area: float) -> float:
    """COCO's OKS between two skeletons (18, 3) in pixels: the mean over joints seen in
    both of ``exp(-d^2 / (2 area kappa_j^2))`` with ``kappa_j = 2 sigma_j`` and ``area`` the
    object's scale in square pixels. 0 when no joint is seen in both."""
    both = (a[:, 2] > 0) & (b[:, 2] > 0)
    if not both.any():
        return 0.0
    d2 = ((a[both, :2] - b[both, :2]) ** 2).sum(1)
    kappa = 2.0 * COCO_SIGMAS[both]
    return float(np.mean(np.exp(-d2 / (2.0 * max(area, 1.0) * kappa**2))))


def box_area(kp: np.ndarray) -> float:
    """Area (px^2) of the bounding box of the seen joints of (18, 3); 0 if fewer than 2."""
    seen = kp[kp[:, 2] > 0, :2]
    if len(seen) < 2:
        return 0.0
    w, h = np.ptp(seen, axis=0)
    return float(w * h)


def _centre(kp: np.ndarray) -> np.ndarray:
    seen = kp[kp[:, 2] > 0, :2]
    return seen.mean(0) if len(seen) else np.full(2, np.nan)


@dataclass
class _Track:
    id: int
    keypoints: np.ndarray  # last detection (18, 3)
    area: float
    velocity: np.ndarray = field(default_factory=lambda: np.zeros(2))  # px per frame
    missed: int = 0

    def predicted(self) -> np.ndarray:
        """The last detection moved by the velocity over the frames since it was seen."""
        kp = self.keypoints.copy()
        kp[:, :2] += self.velocity * (self.missed + 1)
        return kp


class PoseTracker:
    """Frame-by-frame identities for anonymous skeletons (see the module docstring).

    ``max_missed``: frames a track lives on without a detection. ``min_similarity``: the
    least OKS for a link (below it the detection starts a new track). ``area_scale``:
    the OKS scale is this times the larger box area (COCO's 1 scores one pose estimate
    against a label; frame-to-frame motion needs a wider tolerance). ``first_id``: the
    first identity handed out. The defaults (4, 0.05) were chosen on twin scenes drawn
    with seed 100 (IDF1 at 3.3 fps: area_scale 1: 0.82, 4: 0.95, 16: 0.96; min_similarity
    0.05 to 0.2 cost up to 0.11); notebook 07 reports on other draws.
    """

    def __init__(
        self,
        max_missed: int = 5,
        min_similarity: float = 0.05,
        first_id: int = 0,
        area_scale: float = 4.0,
    ):
        if max_missed < 0:
            raise ValueError(f"max_missed must be >= 0, got {max_missed}")
        if not 0.0 <= min_similarity < 1.0:
            raise ValueError(f"min_similarity must be in [0, 1), got {min_similarity}")
        if not area_scale > 0:
            raise ValueError(f"area_scale must be > 0, got {area_scale}")
        self.max_missed, self.min_similarity = int(max_missed), float(min_similarity)
        self.area_scale = float(area_scale)
        self.next_id = int(first_id)
        self.tracks: list[_Track] = []

    def update(self, people: np.ndarray) -> list[int]:
        """Link one frame's detections (P, 18, 3) to the tracks -> P identities."""
        people = np.asarray(people, float).reshape(-1, 18, 3)
        sim = np.zeros((len(self.tracks), len(people)))
        for i, tr in enumerate(self.tracks):
            pred = tr.predicted()
            for j, det in enumerate(people):
                area = self.area_scale * max(tr.area, box_area(det))
                sim[i, j] = keypoint_similarity(pred, det, area)
        ids = [-1] * len(people)
        matched_tracks: set[int] = set()
        if sim.size:
            rows, cols = linear_sum_assignment(-sim)
            for i, j in zip(rows, cols):
                if sim[i, j] >= self.min_similarity:
                    self._extend(self.tracks[i], people[j])
                    ids[j] = self.tracks[i].id
                    matched_tracks.add(i)
        for i, tr in enumerate(self.tracks):
            if i not in matched_tracks:
                tr.missed += 1
        self.tracks = [t for t in self.tracks if t.missed <= self.max_missed]
        for j, det in enumerate(people):
            if ids[j] < 0:
                self.tracks.append(_Track(self.next_id, det.copy(), box_area(det)))
                ids[j] = self.next_id
                self.next_id += 1
        return ids

    @staticmethod
    def _extend(tr: _Track, det: np.ndarray) -> None:
        step = (_centre(det) - _centre(tr.keypoints)) / (tr.missed + 1)
        if np.all(np.isfinite(step)):
            # a light smoothing: detector noise on the centre would otherwise whip the
            # prediction about
            tr.velocity = 0.5 * tr.velocity + 0.5 * step
        a = box_area(det)
        tr.area = a if a > 0 else tr.area
        tr.keypoints, tr.missed = det.copy(), 0


def track_frames(frames: list[np.ndarray], **tracker_kw) -> list[list[int]]:
    """Identities for a sequence of frames, each (P_t, 18, 3) -> one id list per frame."""
    tracker = PoseTracker(**tracker_kw)
    return [tracker.update(f) for f in frames]


def identity_metrics(true_ids: list[list[int]], pred_ids: list[list[int]]) -> dict:
    """Identity switches and IDF1 of predicted identities against true ones.

    ``true_ids[t][j]`` and ``pred_ids[t][j]`` label the same detection j of frame t.
    Returns ``id_switches`` (a true person's track differs from the one it last had),
    ``idf1`` (2 IDTP / (true + predicted detections), the one-to-one matching of true to
    predicted identities maximising the shared detections), ``n_detections``,
    ``n_true_ids`` and ``n_pred_ids``.
    """
    if len(true_ids) != len(pred_ids):
        raise ValueError(f"{len(true_ids)} frames of true ids, {len(pred_ids)} of predicted")
    last: dict[int, int] = {}
    switches, pairs = 0, {}
    n = 0
    for t, (gt, pr) in enumerate(zip(true_ids, pred_ids)):
        if len(gt) != len(pr):
            raise ValueError(f"frame {t}: {len(gt)} true ids for {len(pr)} predicted")
        for g, p in zip(gt, pr):
            if g in last and last[g] != p:
                switches += 1
            last[g] = p
            pairs[(g, p)] = pairs.get((g, p), 0) + 1
            n += 1
    gts = sorted({g for g, _ in pairs})
    prs = sorted({p for _, p in pairs})
    if n == 0:
        return {"id_switches": 0, "idf1": float("nan"), "n_detections": 0}
    C = np.zeros((len(gts), len(prs)))
    for (g, p), k in pairs.items():
        C[gts.index(g), prs.index(p)] = k
    rows, cols = linear_sum_assignment(-C)
    idtp = float(C[rows, cols].sum())
    return {
        "id_switches": switches,
        "idf1": 2.0 * idtp / (2.0 * n),
        "n_detections": n,
        "n_true_ids": len(gts),
        "n_pred_ids": len(prs),
    }


def greedy_centroid_ids(frames: list[np.ndarray], max_jump_px: float = 120.0) -> list[list[int]]:
    """The simple linker this tracker replaces, kept as a yardstick: each detection, in
    the order listed, takes the nearest free track of the previous frame by the mean of
    its seen joints (within ``max_jump_px``), else starts a new one; no memory of missed
    frames."""
    last: dict[int, np.ndarray] = {}
    out, next_id = [], 0
    for people in frames:
        ids, now = [], {}
        for det in np.asarray(people, float).reshape(-1, 18, 3):
            c = _centre(det)
            cands = [
                (float(np.linalg.norm(c - v)), k)
                for k, v in last.items()
                if k not in now and np.all(np.isfinite(v))
            ]
            cands = [ck for ck in cands if np.isfinite(ck[0]) and ck[0] < max_jump_px]
            if cands:
                pid = min(cands)[1]
            else:
                pid, next_id = next_id, next_id + 1
            now[pid] = c
            ids.append(pid)
        last = now
        out.append(ids)
    return out


def anonymous_frames(
    keypoints: np.ndarray, rng: np.random.Generator, miss_prob: float = 0.0
) -> tuple[list[np.ndarray], list[list[int]]]:
    """What a pose detector without a tracker reports for a clip with known identities:
    keypoints (T, P, 18, 3) -> per frame the detections (P_t, 18, 3) in a random order and
    their true ids. People with no seen joint are not detected; each other detection is
    missed (the whole person) with probability ``miss_prob``."""
    frames, truth = [], []
    for kp in np.asarray(keypoints, float):
        seen = [p for p in range(kp.shape[0]) if (kp[p, :, 2] > 0).any()]
        seen = [p for p in seen if rng.random() >= miss_prob]
        order = list(rng.permutation(seen)) if seen else []
        frames.append(kp[order] if order else np.zeros((0, 18, 3)))
        truth.append([int(p) for p in order])
    return frames, truth


def evaluate_tracking(
    clips: list[np.ndarray], seed: int = 0, miss_prob: float = 0.0, **tracker_kw
) -> dict:
    """Strip the identities of multi-person clips (each (T, P, 18, 3)), track, and score.

    -> ``{"tracker": metrics, "greedy": metrics, "per_clip": [...]}`` where metrics pool
    every clip (identities kept apart per clip) as :func:`identity_metrics` gives them, for
    :class:`PoseTracker` and for :func:`greedy_centroid_ids`.
    """
    rng = np.random.default_rng(seed)
    pooled = {"tracker": ([], []), "greedy": ([], [])}
    per_clip = []
    for c, kp in enumerate(clips):
        frames, truth = anonymous_frames(kp, rng, miss_prob)
        gt = [[c * 1000 + g for g in row] for row in truth]
        row = {"clip": c, "people": int(kp.shape[1])}
        for name, ids in (
            ("tracker", track_frames(frames, **tracker_kw)),
            ("greedy", greedy_centroid_ids(frames)),
        ):
            pred = [[c * 1000 + p for p in r] for r in ids]
            pooled[name][0].extend(gt)
            pooled[name][1].extend(pred)
            m = identity_metrics(gt, pred)
            row[f"{name}_id_switches"], row[f"{name}_idf1"] = m["id_switches"], m["idf1"]
        per_clip.append(row)
    return {
        "tracker": identity_metrics(*pooled["tracker"]),
        "greedy": identity_metrics(*pooled["greedy"]),
        "per_clip": per_clip,
    }
