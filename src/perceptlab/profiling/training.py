"""Training throughput (samples per second) of a network, eager fp32 against the fast path.

:func:`training_throughput` runs the default step of :func:`perceptlab.train.fit`
(zero_grad, loss under the path's autocast, backward, optimizer step) for each
:class:`perceptlab.accel.FastPath` on its own copy of the model and optimizer, in
interleaved rounds (fp32 step, fast step, fp32 step, ...), so a change of the machine's
load hits every path alike; the ratio of two medians is then a fair speed-up even on a
shared machine. :func:`extraction_throughput` does the same for a forward pass only (a
frozen feature extractor). Both are paper-agnostic: the caller builds the models.
"""

from __future__ import annotations

import contextlib
import copy
import time
from collections.abc import Callable, Mapping

import numpy as np
import torch

from perceptlab.accel import FastPath
from perceptlab.profiling.timing import limit_threads

__all__ = ["extraction_throughput", "training_throughput"]


def _summary(seconds: list[float], batch: int) -> dict:
    s = np.asarray(seconds)
    q1, med, q3 = np.percentile(s, [25, 50, 75])
    return {
        "samples_per_s": float(batch / med),
        "median_step_ms": float(med * 1e3),
        "iqr_step_ms": float((q3 - q1) * 1e3),
        "steps": len(seconds),
    }


def training_throughput(
    model: torch.nn.Module,
    batch,
    loss_fn: Callable,
    paths: Mapping[str, FastPath],
    *,
    optimizer: Callable = lambda params: torch.optim.Adam(params, lr=1e-3),
    batch_size: int | None = None,
    warmup: int = 2,
    repeats: int = 5,
    threads: int | None = None,
) -> dict[str, dict]:
    """Training samples/s of ``model`` on ``batch`` for each named path.

    loss_fn(model, batch) -> scalar loss (called under the path's autocast; the loss is
    cast to fp32 before backward, as ``fit`` does). ``optimizer(params)`` builds the
    optimizer of each copy. ``batch_size`` defaults to the first dimension of
    ``batch["x"]`` or ``batch[0]``. ``warmup`` untimed steps per path first (a compiled
    path compiles there: that time is returned as ``warmup_s``), then ``repeats`` timed
    rounds. Returns ``{name: {samples_per_s, median_step_ms, iqr_step_ms, steps,
    warmup_s, path}}`` plus, for each name other than the first, ``speedup`` over the
    first path. A path that fails is reported as ``{"failed": reason}``.
    """
    if repeats < 1:
        raise ValueError(f"repeats must be >= 1, got {repeats}")
    if batch_size is None:
        first = batch["x"] if isinstance(batch, Mapping) else batch[0]
        batch_size = int(first.shape[0])
    steps: dict[str, Callable[[], None]] = {}
    out: dict[str, dict] = {}

    def make(fp: FastPath) -> Callable[[], None]:
        m = fp.prepare(copy.deepcopy(model).train())
        opt = optimizer(m.parameters())
        if isinstance(batch, Mapping):  # the input in the path's layout, labels as they are
            b = {k: fp.inputs(v) if k == "x" else v for k, v in batch.items()}
        else:
            b = type(batch)(fp.inputs(v) if i == 0 else v for i, v in enumerate(batch))

        def step():
            opt.zero_grad(set_to_none=True)
            with fp.autocast():
                loss = loss_fn(m, b)
            loss.float().backward()
            opt.step()

        return step

    with limit_threads(threads) if threads else contextlib.nullcontext():
        for name, fp in paths.items():
            try:
                step = make(fp)
                t0 = time.perf_counter()
                for _ in range(warmup):
                    step()
                out[name] = {"warmup_s": time.perf_counter() - t0, "path": fp.describe()}
                steps[name] = step
            except Exception as exc:  # reported, never dropped
                out[name] = {"failed": f"{type(exc).__name__}: {' '.join(str(exc).split())[:300]}"}
        times: dict[str, list[float]] = {k: [] for k in steps}
        for _ in range(repeats):
            for name, step in steps.items():
                t0 = time.perf_counter()
                step()
                times[name].append(time.perf_counter() - t0)
    for name, ts in times.items():
        out[name].update(_summary(ts, batch_size))
    names = list(paths)
    ref = out.get(names[0], {}).get("samples_per_s")
    for name in names[1:]:
        if ref and "samples_per_s" in out[name]:
            out[name]["speedup"] = out[name]["samples_per_s"] / ref
    return out


def extraction_throughput(
    model: torch.nn.Module,
    x: torch.Tensor,
    paths: Mapping[str, FastPath],
    *,
    warmup: int = 1,
    repeats: int = 5,
    threads: int | None = None,
) -> dict[str, dict]:
    """Forward-only samples/s (a frozen feature extractor) for each path, interleaved.

    Each path runs :func:`perceptlab.accel.inference_runner` of ``model`` (batch norm
    folded, layout, autocast, inference mode). Same result structure as
    :func:`training_throughput`, with ``rel_error`` (relative L2 distance of the outputs
    from the first path's).
    """
    from perceptlab.accel import inference_runner

    runners, out, first_out = {}, {}, None
    with limit_threads(threads) if threads else contextlib.nullcontext():
        for name, fp in paths.items():
            try:
                run = inference_runner(model, fp)
                t0 = time.perf_counter()
                for _ in range(max(warmup, 1)):
                    y = run(x)
                out[name] = {"warmup_s": time.perf_counter() - t0, "path": fp.describe()}
                if first_out is None:
                    first_out = y
                out[name]["rel_error"] = float((y - first_out).norm() / first_out.norm())
                runners[name] = run
            except Exception as exc:
                out[name] = {"failed": f"{type(exc).__name__}: {' '.join(str(exc).split())[:300]}"}
        times: dict[str, list[float]] = {k: [] for k in runners}
        for _ in range(repeats):
            for name, run in runners.items():
                t0 = time.perf_counter()
                run(x)
                times[name].append(time.perf_counter() - t0)
    for name, ts in times.items():
        out[name].update(_summary(ts, int(x.shape[0])))
    names = list(paths)
    ref = out.get(names[0], {}).get("samples_per_s")
    for name in names[1:]:
        if ref and "samples_per_s" in out[name]:
            out[name]["speedup"] = out[name]["samples_per_s"] / ref
    return out
