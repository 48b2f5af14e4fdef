"""``make bench`` figures of the warehouse package: twin rendering rate, depth validation,
localization and network throughput on CPU (medians over repeats)."""

from __future__ import annotations

import time

import numpy as np
import torch


def _median_ms(fn, repeats: int) -> float:
    times = []
    for _ in range(repeats):
        t = time.perf_counter()
        fn()
        times.append(time.perf_counter() - t)
    return float(np.median(times) * 1e3)


def run(quick: bool = False) -> dict:
    from perceptlab.profiling.timing import measure_latency
    from perceptlab.warehouse.depth import validate_keypoint_depth
    from perceptlab.warehouse.localization import KeypointRefiner, MonoLocoBaseline
    from perceptlab.warehouse.models import FreeSpaceNet, KeypointNet, MultiTaskNet
    from perceptlab.warehouse.twin import l515_camera, render_frame

    reps = 2 if quick else 8
    rng = np.random.default_rng(0)
    cam = l515_camera()
    frame_ms = _median_ms(lambda: render_frame(rng, cam), reps)
    depth = rng.uniform(1, 5, (480, 640)).astype(np.float32)
    kp = np.column_stack([rng.uniform(5, 630, 17), rng.uniform(5, 470, 17), np.ones(17)])
    val_ms = _median_ms(lambda: validate_keypoint_depth(depth, kp), reps * 10)
    torch.manual_seed(0)
    x = torch.rand(1, 3, 120, 160)
    boxes = [torch.tensor([[40.0, 20.0, 70.0, 100.0]])]
    out = {
        "twin_frame_640x480_ms": frame_ms,
        "twin_frames_per_s": 1e3 / frame_ms,
        "depth_validation_17kp_ms": val_ms,
    }
    nets = {
        "keypoint_net_ms": (KeypointNet().eval(), (x, boxes)),
        "free_space_net_ms": (FreeSpaceNet().eval(), (x,)),
        "multi_task_net_ms": (MultiTaskNet().eval(), (x, boxes)),
        "monoloco_ms": (MonoLocoBaseline().eval(), (torch.rand(1, 34),)),
        "refiner_ms": (KeypointRefiner().eval(), (torch.rand(1, 17, 3),)),
    }
    for name, (net, args) in nets.items():
        out[name] = measure_latency(lambda n=net, a=args: n(*a), warmup=2, repeats=reps * 3)[
            "median_ms"
        ]
    out["input"] = "160x120 network input, batch 1, CPU"
    out["threads"] = torch.get_num_threads()
    return out
