"""The end-to-end output (paper 002, section 5.5, Figure 5.9) as one plain function.

``run_pipeline(frame_keypoints, models)`` takes the recent keypoint tracks of the
pedestrians in view, ``(P, T, 18, 3)`` with the last frame being "now", and returns one
JSON-ready record per pedestrian: id, action, head direction, distances to the others.
``build_frame(n)`` and ``build_models()`` make a frame of n twin pedestrians and a
trained-or-random model, so the pipeline can be timed (notebook 05: 1, 5 and 9 people,
one by one vs batched) and profiled without any data on disk.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
import torch

from perceptlab.pedestrians.actions import person_samples, predict_proba, scene_sample
from perceptlab.pedestrians.headpose import camera_matrix, estimate_head_pose
from perceptlab.pedestrians.motion import ACTIONS
from perceptlab.pedestrians.proximity import TORSO_PRIOR_M, pair_distances
from perceptlab.pedestrians.stgcn import STGCN
from perceptlab.pedestrians.twin import IMAGE_SIZE, simulate


@dataclass
class PipelineModels:
    """What the pipeline needs: the action model and its class names, the image size
    (the head-pose camera matrix comes from it, section 4.4), optional intrinsics for the
    metric distances (None: the same image-size matrix) and the torso prior (m)."""

    action_model: torch.nn.Module
    actions: tuple[str, ...] = ACTIONS
    image_size: tuple[int, int] = IMAGE_SIZE
    K: np.ndarray | None = None
    torso_prior_m: float = TORSO_PRIOR_M
    device: str = "cpu"


def build_models(
    state_dict=None, tiny: bool = False, seed: int = 0, image_size=IMAGE_SIZE, K=None
) -> PipelineModels:
    """ST-GCN (full stack, or the tiny one) with trained weights ``state_dict`` or random
    ones drawn with ``seed``, in eval mode, wrapped for :func:`run_pipeline`."""
    torch.manual_seed(seed)
    model = STGCN.tiny(len(ACTIONS)) if tiny else STGCN(len(ACTIONS))
    if state_dict is not None:
        model.load_state_dict(state_dict)
    return PipelineModels(model.eval(), ACTIONS, tuple(image_size), K)


def build_frame(n_pedestrians: int, seed: int = 0, n_frames: int = 20):
    """A twin frame of ``n_pedestrians`` doing random actions -> (frame_keypoints (P, T,
    18, 3), ids, the :class:`~perceptlab.pedestrians.twin.Capture` with the truth)."""
    if n_pedestrians < 0:
        raise ValueError(f"n_pedestrians must be >= 0, got {n_pedestrians}")
    if n_pedestrians == 0:
        return np.zeros((0, n_frames, 18, 3)), [], None
    rng = np.random.default_rng(seed)
    acts = [str(a) for a in rng.choice(ACTIONS, size=n_pedestrians)]
    cap = simulate(
        acts, rng, n_frames, spread=0.0 if n_pedestrians == 1 else 2.5, distance=(5.0, 10.0)
    )
    return np.moveaxis(cap.keypoints, 1, 0), cap.person_ids, cap


class StreamingActions:
    """Action decisions over a stream of frames, ST-GCN run on a few pedestrians per frame.

    The pipeline would otherwise re-run ST-GCN over the whole window for every pedestrian
    at every frame. Here each pedestrian's decision is held between refreshes, and the
    refreshes of a frame run in one batched call. Two schedules:

    - ``every=k``: pedestrian ``i`` is refreshed when ``(frame + i) % k == 0`` (staggered
      by track id), so a frame runs ST-GCN on about ``P / k`` pedestrians;
    - ``budget=b``: the ``b`` pedestrians whose decisions are oldest are refreshed each
      frame (round robin), so a frame runs ST-GCN on ``b`` pedestrians whatever P is and
      each decision is at most ``ceil(P / b)`` frames old.

    A pedestrian seen for the first time is always classified at once. ``every=1`` (the
    default, no budget) is the plain per-frame classifier. Call :meth:`step` per frame.
    """

    def __init__(self, models: PipelineModels, every: int = 1, budget: int | None = None):
        if every < 1:
            raise ValueError(f"every must be >= 1, got {every}")
        if budget is not None and budget < 1:
            raise ValueError(f"budget must be >= 1 or None, got {budget}")
        self.models, self.every, self.budget = models, int(every), budget
        self.frame = 0
        self.held: dict[int, np.ndarray] = {}
        self.age: dict[int, int] = {}  # frames since the last refresh
        self.classified = 0  # ST-GCN samples run so far

    def _due(self, ids: list[int]) -> list[int]:
        new = [p for p, i in enumerate(ids) if i not in self.held]
        if self.budget is None:
            old = [p for p, i in enumerate(ids) if i in self.held]
            return new + [p for p in old if (self.frame + ids[p]) % self.every == 0]
        rest = sorted(
            (p for p, i in enumerate(ids) if i in self.held),
            key=lambda p: (-self.age[ids[p]], ids[p]),
        )
        return new + rest[: max(0, self.budget - len(new))]

    def step(self, kp: np.ndarray, ids) -> np.ndarray:
        """Class scores (P, classes) for the window ``kp`` (P, T, 18, 3) of pedestrians ``ids``."""
        ids = [int(i) for i in ids]
        todo = sorted(self._due(ids))
        for i in ids:
            self.age[i] = self.age.get(i, 0) + 1
        if todo:
            m = self.models
            probs = predict_proba(m.action_model, person_samples(kp[todo]), device=m.device)
            for p, pr in zip(todo, probs, strict=True):
                self.held[ids[p]], self.age[ids[p]] = pr, 0
            self.classified += len(todo)
        self.frame += 1
        seen = set(ids)  # a pedestrian no longer in view is forgotten
        self.held = {i: v for i, v in self.held.items() if i in seen}
        self.age = {i: v for i, v in self.age.items() if i in seen}
        return np.stack([self.held[i] for i in ids])


def stream_clips(n_clips: int, n_people: int, n_frames: int, seed: int = 0) -> list:
    """Multi-person twin clips (each :class:`~perceptlab.pedestrians.clips.Clip`, split
    "stream") longer than one classifier window, so decisions can be followed over time:
    ``n_people`` pedestrians doing random actions for ``n_frames`` frames, as in
    :func:`build_frame`."""
    from perceptlab.pedestrians.clips import Clip

    rng = np.random.default_rng(seed)
    out = []
    for c in range(n_clips):
        acts = [str(a) for a in rng.choice(ACTIONS, size=n_people)]
        cap = simulate(acts, rng, n_frames, spread=2.5, distance=(5.0, 10.0))
        out.append(Clip(f"s{c:03d}", "stream", cap.keypoints, list(cap.person_ids), acts,
                        tuple(IMAGE_SIZE)))  # fmt: skip
    return out


def stream_accuracy(
    model,
    clips,
    actions,
    window: int,
    every: int = 1,
    budget: int | None = None,
    device: str = "cpu",
) -> dict:
    """Accuracy of per-frame decisions over multi-person clips under a streaming schedule
    (``every`` / ``budget`` as in :class:`StreamingActions`).

    Each clip (T, P, 18, 3) is played frame by frame from frame ``window - 1`` on; at each
    frame every labelled pedestrian gets the decision of a :class:`StreamingActions` over
    the last ``window`` frames. Returns ``{"accuracy", "decisions", "classified"}``
    (``classified``: ST-GCN samples run, against ``decisions`` for ``every=1``).
    """
    hits = n = classified = 0
    for c in clips:
        tracks = np.moveaxis(np.asarray(c.keypoints, float), 1, 0)  # (P, T, 18, 3)
        keep = [p for p, a in enumerate(c.actions) if a is not None]
        if not keep or tracks.shape[1] < window:
            continue
        truth = np.array([actions.index(c.actions[p]) for p in keep])
        models = PipelineModels(model, tuple(actions), device=device)
        stream = StreamingActions(models, every, budget)
        ids = [int(c.person_ids[p]) for p in keep]
        for t in range(window, tracks.shape[1] + 1):
            probs = stream.step(tracks[keep, t - window : t], ids)
            hits += int((probs.argmax(1) == truth).sum())
            n += len(keep)
        classified += stream.classified
    if n == 0:
        raise ValueError(f"no clip with a labelled pedestrian and at least {window} frames")
    return {"accuracy": hits / n, "decisions": n, "classified": classified}


def _head_record(pose: dict | None) -> dict | None:
    if pose is None:
        return None
    return {
        "yaw_deg": round(pose["yaw_deg"], 1),
        "pitch_deg": round(pose["pitch_deg"], 1),
        "roll_deg": round(pose["roll_deg"], 1),
        "direction_cam": [round(float(v), 3) for v in pose["forward_cam"]],
        "points_used": pose["points_used"],
    }


def run_pipeline(
    frame_keypoints,
    models: PipelineModels,
    batched: bool = True,
    ids=None,
    holistic: bool = False,
    stream: StreamingActions | None = None,
) -> list[dict]:
    """Keypoint tracks (P, T, 18, 3) -> one record per pedestrian (Figure 5.9).

    Action: ST-GCN on each pedestrian's track, all P in one batch (``batched``) or one
    forward pass each; ``holistic`` instead feeds the P skeletons as one sample (M = P),
    the thesis's use, which gives every pedestrian the scene's label. Head direction: PnP
    on the last frame (None where the face is not seen, see :mod:`.headpose`).
    Distances to every other pedestrian (last frame): ``text`` quotes the image-plane
    centroid distance as the thesis's Figure 5.9 does; ``metric_m`` is the 3D estimate
    from the torso-length prior, an extra field.
    Zero pedestrians give [], one gives a record with no distances. ``stream`` (a
    :class:`StreamingActions` kept across frames) replaces the per-frame classification:
    decisions refreshed every ``stream.every`` frames, batched, held in between.
    """
    kp = np.asarray(frame_keypoints, float)
    if kp.ndim != 4 or kp.shape[2:] != (18, 3):
        raise ValueError(f"frame_keypoints must be (P, T, 18, 3), got {kp.shape}")
    P = kp.shape[0]
    ids = list(range(P)) if ids is None else [int(i) for i in ids]
    if len(ids) != P:
        raise ValueError(f"ids has {len(ids)} entries for {P} pedestrians")
    if P == 0:
        return []
    model, dev = models.action_model, models.device
    if stream is not None:
        probs = stream.step(kp, ids)
    elif holistic:
        probs = np.repeat(predict_proba(model, scene_sample(kp), device=dev), P, axis=0)
    elif batched:
        probs = predict_proba(model, person_samples(kp), device=dev)
    else:
        probs = np.concatenate(
            [predict_proba(model, person_samples(kp[p : p + 1]), device=dev) for p in range(P)]
        )
    K_head = camera_matrix(models.image_size)
    K_metric = K_head if models.K is None else np.asarray(models.K)
    dists: list[list[dict]] = [[] for _ in range(P)]
    for d in pair_distances(kp, K_metric, models.torso_prior_m):  # pairs in (i, j) order
        for p, q in ((d["i"], d["j"]), (d["j"], d["i"])):
            dists[p].append(_distance_record(ids[p], ids[q], d))
    records = []
    for p in range(P):
        k = int(probs[p].argmax())
        records.append(
            {
                "id": ids[p],
                "action": models.actions[k],
                "action_score": round(float(probs[p, k]), 3),
                "head_direction": _head_record(estimate_head_pose(kp[p, -1], K_head)),
                "distances": dists[p],
            }
        )
    return records


def _distance_record(me: int, other: int, pair: dict) -> dict:
    plane, metres = pair["image_plane_m"], pair["metric_m"]
    return {
        "to": other,
        "image_plane_m": None if not math.isfinite(plane) else round(plane, 2),
        "metric_m": None if not math.isfinite(metres) else round(metres, 2),
        # the thesis's sentence quotes its image-plane centroid distance
        "text": f"Distance between Person ID {me} and Person {other} is "
        + (f"{plane:.2f}m" if math.isfinite(plane) else "unknown"),
    }
