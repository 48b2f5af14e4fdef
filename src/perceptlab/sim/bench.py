"""Renderer speed: frames/s at 320x240 for the 12-plane, 10-box room, single-threaded."""

from __future__ import annotations

import time

import numpy as np
from threadpoolctl import threadpool_limits

from perceptlab.sim.camera import PinholeCamera
from perceptlab.sim.render import render
from perceptlab.sim.scenes import benchmark_room


def run(quick: bool = False) -> dict:
    """Time the renderer on :func:`~perceptlab.sim.scenes.benchmark_room` at 320 x 240 px.

    One warm-up frame, then 30 frames (5 with ``quick``) on one BLAS/OpenMP thread.
    Returns frames/s and the median frame time in ms of those repeats, with the counts.
    """
    prims, T_cw = benchmark_room(0)
    cam = PinholeCamera.from_fov(320, 240, 70)
    render(prims, cam, T_cw)  # warm-up: builds the ray cache
    times = []
    with threadpool_limits(1):  # one thread: a per-core figure, comparable across machines
        for _ in range(5 if quick else 30):
            t0 = time.perf_counter()
            render(prims, cam, T_cw)
            times.append(time.perf_counter() - t0)
    med = float(np.median(times))
    return {
        "render_320x240_fps": round(1.0 / med, 1),
        "render_320x240_median_ms": round(1e3 * med, 2),
        "primitives": len(prims),
        "repeats": len(times),
        "threads": 1,
    }
