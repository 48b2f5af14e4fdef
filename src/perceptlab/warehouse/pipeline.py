"""The notebook-06 pipeline in a few calls: localizers, network keypoints with depth,
the balancing study (Table 3) and the cost table (Table 4)."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import torch

from perceptlab.metrics import delta_mtl
from perceptlab.profiling.timing import count_parameters, measure_latency
from perceptlab.warehouse.depth import validate_keypoint_depth
from perceptlab.warehouse.formats import Annotations, read_depth
from perceptlab.warehouse.localization import (
    KeypointRefiner,
    MonoLocoBaseline,
    localization_metrics,
    mirror,
    monoloco_inputs,
    predict,
    refinement_tokens,
    train_regressor,
)
from perceptlab.warehouse.models import FreeSpaceNet, KeypointNet, MultiTaskNet, example_inputs
from perceptlab.warehouse.training import (
    free_space_metrics,
    net_fns,
    predict_free_space,
    predict_keypoints,
)

TABLE3_METHODS = (
    "equal",
    "dwa",
    "gls",
    "rlw",
    "uncertainty",
    "gradnorm",
    "cagrad",
    "graddrop",
    "gradvac",
    "pcgrad",
)


def fit_localizers(
    train: Annotations, camera, *, epochs: int, seed: int = 0, checkpoint_dir=None
) -> tuple[MonoLocoBaseline, KeypointRefiner]:
    """Train the MonoLoco-like baseline, then the refinement on its (training) predictions.

    The training set is doubled by left-right mirroring (the distance does not change).
    """
    kp_m, box_m = mirror(train.keypoints, train.boxes, camera)
    kp = np.concatenate([train.keypoints, kp_m])
    boxes = np.concatenate([train.boxes, box_m])
    d = np.concatenate([train.distance, train.distance]).astype(np.float32)
    ck = (lambda name: Path(checkpoint_dir) / name) if checkpoint_dir else (lambda name: None)
    torch.manual_seed(seed)
    mono = train_regressor(
        MonoLocoBaseline(),
        monoloco_inputs(kp, boxes, camera),
        d,
        epochs=epochs,
        seed=seed,
        checkpoint_dir=ck("monoloco"),
    )
    d_mono = predict(mono, monoloco_inputs(kp, boxes, camera))
    torch.manual_seed(seed)
    ref = train_regressor(
        KeypointRefiner(),
        refinement_tokens(kp, boxes, camera, d_mono),
        d,
        epochs=epochs,
        seed=seed,
        checkpoint_dir=ck("refiner"),
    )
    return mono, ref


def localize(
    mono, refiner, keypoints: np.ndarray, boxes: np.ndarray, camera
) -> tuple[np.ndarray, np.ndarray]:
    """(MonoLoco-like distance, refined distance), each (N,), from keypoints (N, 17, 4)."""
    d_mono = predict(mono, monoloco_inputs(keypoints, boxes, camera))
    return d_mono, predict(refiner, refinement_tokens(keypoints, boxes, camera, d_mono))


def with_depth(keypoints: np.ndarray, ann: Annotations, data_dir, depth_scale: float) -> np.ndarray:
    """Network keypoints (N, 17, 3) + validated depth from each frame's depth map -> (N, 17, 4)."""
    out = np.zeros((len(keypoints), 17, 4))
    out[..., :3] = keypoints
    cache: dict[str, np.ndarray] = {}
    for i, path in enumerate(ann.depth_maps):
        if path not in cache:
            cache[path] = read_depth(Path(data_dir) / path, depth_scale)
        out[i, :, 3] = validate_keypoint_depth(cache[path], keypoints[i])
    return out


def evaluate_network(
    net, test_frames, test: Annotations, data_dir, depth_scale, camera, mono, refiner
) -> dict:
    """Localization (through the trained localizers) and free-space numbers of a network."""
    segment, heatmaps = net_fns(net)
    out = {}
    if heatmaps is not None:
        kp = predict_keypoints(heatmaps, test_frames, len(test))
        _, d = localize(
            mono, refiner, with_depth(kp, test, data_dir, depth_scale), test.boxes, camera
        )
        out["localization"] = localization_metrics(test.distance, d)
        ok = test.keypoints[..., 2] > 0.2
        out["keypoint_error_px"] = float(
            np.median(np.linalg.norm(kp[..., :2] - test.keypoints[..., :2], axis=-1)[ok])
        )
    if segment is not None:
        pred = predict_free_space(segment, test_frames)
        out["free_space"] = free_space_metrics(pred, test_frames.masks_full)
        out["pred"] = pred
    return out


def balancing_row(multi: dict, single_kp: dict, single_fs: dict) -> dict:
    """One Table 3 row: mAE, maxAE, mIoU, obstacle recall and Delta_MTL (Eq. 5, summed
    terms, in percent) of a multi-task network against the single-task networks."""
    loc, fs = multi["localization"], multi["free_space"]
    d = delta_mtl(
        {"mae": loc["mae"], "miou": fs["miou"]},
        {"mae": single_kp["localization"]["mae"], "miou": single_fs["free_space"]["miou"]},
        {"mae": True, "miou": False},
    )
    return {
        "mae": loc["mae"],
        "max_ae": loc["max_ae"],
        "miou": fs["miou"],
        "obstacle_recall": fs["obstacle_recall"],
        "delta_mtl": d,
    }


def cost_table(net_size, localizer_models, repeats: int = 20, threads: int | None = None) -> dict:
    """Table 4 on this CPU: parameters and median latency (batch 1, one person) of the
    single-task networks, their sum (with the localizer), and the multi-task network.

    The networks see :func:`.models.example_inputs` (one frame at ``net_size`` = (w, h),
    one person box), the inputs notebook 05 times them on."""
    x, boxes = example_inputs("keypoints", net_size)  # the frame notebook 05 times
    mono, refiner = localizer_models
    tokens = torch.rand(1, 17, 3)
    feats = torch.rand(1, 34)
    kp_net, fs_net, mt_net = KeypointNet().eval(), FreeSpaceNet().eval(), MultiTaskNet().eval()
    mono.eval(), refiner.eval()

    def lat(fn):
        return measure_latency(fn, warmup=3, repeats=repeats, threads=threads)["median_ms"]

    loc_params = count_parameters(mono) + count_parameters(refiner)
    loc_ms = lat(lambda: refiner(tokens) + mono(feats).sum())
    rows = {
        "keypoint_net": {"params": count_parameters(kp_net), "ms": lat(lambda: kp_net(x, boxes))},
        "localization": {"params": loc_params, "ms": loc_ms},
        "free_space_net": {"params": count_parameters(fs_net), "ms": lat(lambda: fs_net(x))},
        "multi_task_net": {"params": count_parameters(mt_net), "ms": lat(lambda: mt_net(x, boxes))},
    }
    single_p = sum(rows[k]["params"] for k in ("keypoint_net", "localization", "free_space_net"))
    single_ms = sum(rows[k]["ms"] for k in ("keypoint_net", "localization", "free_space_net"))
    multi_p = rows["multi_task_net"]["params"] + loc_params
    multi_ms = rows["multi_task_net"]["ms"] + loc_ms
    return {
        "rows": rows,
        "params_single_sum": single_p,
        "params_multi": multi_p,
        "latency_single_sum_ms": single_ms,
        "latency_multi_ms": multi_ms,
        "params_saving": 1 - multi_p / single_p,
        "latency_saving": 1 - multi_ms / single_ms,
    }


def md_table(headers: list, rows: list) -> str:
    """A Markdown table from a header list and rows of cells."""
    lines = ["| " + " | ".join(map(str, headers)) + " |", "|" + "---|" * len(headers)]
    lines += ["| " + " | ".join(map(str, r)) + " |" for r in rows]
    return "\n".join(lines)
