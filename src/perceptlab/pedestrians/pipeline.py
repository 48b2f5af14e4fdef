"""The end-to-end output (paper 002, section 5.5, Figure 5.9) as one plain function.

``run_pipeline(frame_keypoints, models)`` takes the recent keypoint tracks of the
pedestrians in view, ``(P, T, 18, 3)`` with the last frame being "now", and returns one
JSON-ready record per pedestrian: id, action, head direction, distances to the others.
``build_frame(n)`` and ``build_models()`` make a frame of n twin pedestrians and a
trained-or-random model, so the pipeline can be timed (notebook 05: 1, 5 and 9 people,
one by one vs batched) and profiled without any data on disk.
"""

from __future__ import annotations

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
    frame_keypoints, models: PipelineModels, batched: bool = True, ids=None, holistic: bool = False
) -> list[dict]:
    """Keypoint tracks (P, T, 18, 3) -> one record per pedestrian (Figure 5.9).

    Action: ST-GCN on each pedestrian's track, all P in one batch (``batched``) or one
    forward pass each; ``holistic`` instead feeds the P skeletons as one sample (M = P),
    the thesis's use, which gives every pedestrian the scene's label. Head direction: PnP
    on the last frame (None where the face is not seen, see :mod:`.headpose`).
    Distances to every other pedestrian (last frame): ``text`` quotes the image-plane
    centroid distance as the thesis's Figure 5.9 does; ``metric_m`` is the 3D estimate
    from the torso-length prior, an extra field.
    Zero pedestrians give [], one gives a record with no distances.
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
    if holistic:
        probs = np.repeat(predict_proba(model, scene_sample(kp), device=dev), P, axis=0)
    elif batched:
        probs = predict_proba(model, person_samples(kp), device=dev)
    else:
        probs = np.concatenate(
            [predict_proba(model, person_samples(kp[p : p + 1]), device=dev) for p in range(P)]
        )
    K_head = camera_matrix(models.image_size)
    K_metric = K_head if models.K is None else np.asarray(models.K)
    pairs = pair_distances(kp, K_metric, models.torso_prior_m)
    records = []
    for p in range(P):
        dists = []
        for d in pairs:
            if p not in (d["i"], d["j"]):
                continue
            other = ids[d["j"] if d["i"] == p else d["i"]]
            plane, metres = d["image_plane_m"], d["metric_m"]
            dists.append(
                {
                    "to": other,
                    "image_plane_m": None if not np.isfinite(plane) else round(plane, 2),
                    "metric_m": None if not np.isfinite(metres) else round(metres, 2),
                    # the thesis's sentence quotes its image-plane centroid distance
                    "text": f"Distance between Person ID {ids[p]} and Person {other} is "
                    + (f"{plane:.2f}m" if np.isfinite(plane) else "unknown"),
                }
            )
        k = int(probs[p].argmax())
        records.append(
            {
                "id": ids[p],
                "action": models.actions[k],
                "action_score": round(float(probs[p, k]), 3),
                "head_direction": _head_record(estimate_head_pose(kp[p, -1], K_head)),
                "distances": dists,
            }
        )
    return records
