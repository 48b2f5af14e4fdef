"""Where the time goes: a ``cProfile`` breakdown of a pipeline into named stages.

Paper 002 (Figures 7.2 and 7.3) profiles its end-to-end pedestrian pipeline with
``cProfile`` and reads the share of each component off the call graph (OpenPose 45.8 %,
ST-GCN 15.2 % of the run). :func:`stage_breakdown` does the same in numbers: it runs a
pipeline under ``cProfile`` and reads, for each named stage function, its cumulative time
(time inside the function and everything it calls) as a share of the whole run.

Stages should not call one another (a stage nested in another would be counted twice);
``nested`` in the result flags it when the shares add up to more than the whole.
"""

from __future__ import annotations

import cProfile
import pstats
from collections.abc import Callable, Mapping

__all__ = ["code_key", "stage_breakdown"]


def code_key(fn: Callable) -> tuple[str, int, str]:
    """The ``(file, first line, name)`` key under which ``cProfile`` records ``fn``.

    Accepts plain functions, bound methods and ``nn.Module`` objects (their ``forward``).
    """
    target = fn
    if not hasattr(target, "__code__") and hasattr(target, "forward"):
        target = target.forward  # an nn.Module: the work happens in forward
    target = getattr(target, "__func__", target)  # bound method -> function
    code = getattr(target, "__code__", None)
    if code is None:
        raise TypeError(f"{fn!r} has no Python code object for cProfile to attribute time to")
    return code.co_filename, code.co_firstlineno, code.co_name


def stage_breakdown(
    run_once: Callable[[], object], stages: Mapping[str, Callable], repeats: int = 3
) -> dict:
    """Run ``run_once()`` ``repeats`` times under ``cProfile``; shares of the named stages.

    ``stages`` maps a stage name to the function (or module) doing that stage. Returns
    ``{total_s (profiled seconds per run), stages: {name: {seconds (per run), share,
    calls (per run)}}, other_share (the rest of the run), nested (bool)}``. Times include
    the profiler's own overhead on Python calls, which inflates Python-heavy stages a bit.
    """
    if repeats < 1:
        raise ValueError(f"repeats must be >= 1, got {repeats}")
    keys = {name: code_key(fn) for name, fn in stages.items()}
    prof = cProfile.Profile()
    prof.enable()
    try:
        for _ in range(repeats):
            run_once()
    finally:
        prof.disable()
    stats = pstats.Stats(prof).stats  # key -> (prim calls, calls, own time, cumulative, callers)
    root = code_key(run_once)
    total = stats[root][3] if root in stats else sum(v[2] for v in stats.values())
    out = {}
    for name, key in keys.items():
        _, calls, _, cum, _ = stats.get(key, (0, 0, 0.0, 0.0, {}))
        out[name] = {
            "seconds": cum / repeats,
            "share": cum / total if total > 0 else 0.0,
            "calls": calls / repeats,
        }
    summed = sum(s["share"] for s in out.values())
    return {
        "total_s": total / repeats,
        "stages": out,
        "other_share": max(0.0, 1.0 - summed),
        "nested": summed > 1.0 + 1e-6,
    }
