"""The training step that drives a :class:`.LossWeighting` inside :func:`perceptlab.train.fit`."""

from __future__ import annotations

from collections.abc import Callable

import torch

from perceptlab.weighting.base import LossWeighting

_LOW = (torch.bfloat16, torch.float16)


def weighting_step_fn(
    weighting: LossWeighting,
    task_losses_fn: Callable,
    shared_params_fn: Callable,
    grad_clip: float | None = None,
    fast=None,
) -> Callable:
    """A ``step_fn`` for :func:`perceptlab.train.fit`.

    task_losses_fn(model, batch, device) -> list of scalar losses (or (list, logs dict)).
    shared_params_fn(model) -> the shared parameters (e.g. the backbone's).
    fast: a :class:`perceptlab.accel.FastPath`; the forward passes of ``task_losses_fn``
    run under its autocast and low-precision losses are cast to fp32 before the backward
    passes (the gradient rules see fp32 gradients, the weights being fp32).
    The optimizer must hold ``weighting.parameters()`` too when the method learns
    (or the weighting must be a submodule of the model). Logs ``loss`` (the unweighted
    sum), ``loss_<i>`` and ``weight_<i>``.
    """
    if fast is not None and fast.needs_grad_scaler:
        raise ValueError("weighting_step_fn: fp16 needs a gradient scaler; use bf16 or fp32")

    def step(model, batch, optimizer, device, epoch):
        optimizer.zero_grad(set_to_none=True)
        if fast is None:
            out = task_losses_fn(model, batch, device)
        else:
            with fast.autocast():
                out = task_losses_fn(model, batch, device)
        losses, logs = out if isinstance(out, tuple) else (out, {})
        losses = [x.float() if x.dtype in _LOW else x for x in losses]
        used = weighting.backward(losses, list(shared_params_fn(model)), epoch)
        if grad_clip is not None:
            torch.nn.utils.clip_grad_norm_(model.parameters(), grad_clip)
        optimizer.step()
        logs = dict(logs)
        logs["loss"] = float(sum(float(x.detach()) for x in losses))
        for i, (x, wi) in enumerate(zip(losses, used)):
            logs[f"loss_{i}"] = float(x.detach())
            logs[f"weight_{i}"] = float(wi)
        return logs

    return step
