"""The one interface every balancing method implements.

:class:`LossWeighting` is the base: it checks the losses, counts the steps (the step
counter seeds the random methods, so a resumed run draws what it would have drawn) and
dispatches to the family:

* :class:`LossFamily`: the method returns a total loss (by default ``sum w_i L_i`` with
  the weights of :meth:`LossWeighting.loss_weights`), back-propagated once;
* :class:`GradientFamily`: each task's weighted loss is back-propagated on its own, the
  per-task gradients of the shared parameters become the rows of ``G`` (K, P) and the
  method's :meth:`GradientFamily.combine` turns them into one gradient. Every other
  parameter gets the gradient of its own weighted task loss, as ``sum(w_i L_i).backward()``
  would give it.

A method is a subclass with a ``name``, the keyword ``hyper`` parameters it takes, and one
or two small methods; :mod:`.registry` lists them all.
"""

from __future__ import annotations

from collections.abc import Sequence
from typing import ClassVar

import numpy as np
import torch
from torch import Tensor, nn


class LossWeighting(nn.Module):
    """One balancing method for ``n_tasks`` losses; build it with :func:`.make_weighting`.

    backward(losses, shared_params, epoch=0) -> np.ndarray (n_tasks,)
        Fills ``.grad`` of every parameter the losses depend on (adding to what is there,
        like ``Tensor.backward``; call ``optimizer.zero_grad()`` first) and returns the
        task weights used (effective weights for GLS and CAGrad, 1 for PCGrad, GradDrop
        and GradVac, whose rule is not a weighting).
    end_epoch(mean_losses)
        Closes an epoch by hand (DWA); the others ignore it.

    Learnable parameters (uncertainty's log-variances, GradNorm's weights) and buffers
    live in the module: attach it to the model (``model.weighting = w``) so they train and
    checkpoint with it.
    """

    name: ClassVar[str] = ""
    hyper: ClassVar[tuple[str, ...]] = ()  # keyword hyper-parameters make_weighting accepts

    def __init__(self, n_tasks: int, *, seed: int = 0):
        super().__init__()
        if isinstance(n_tasks, bool) or int(n_tasks) != n_tasks or n_tasks < 1:
            raise ValueError(f"n_tasks must be a positive integer, got {n_tasks!r}")
        self.n_tasks, self.seed = int(n_tasks), int(seed)
        self.register_buffer("steps", torch.tensor(0))

    def extra_repr(self) -> str:
        return f"{self.name!r}, n_tasks={self.n_tasks}"

    # --- what a method may override --------------------------------------------------
    def loss_weights(self, losses: list[Tensor], epoch: int) -> Tensor:
        """The task weights (n_tasks,) float applied to the losses; 1 by default."""
        return torch.ones(self.n_tasks, device=losses[0].device)

    def end_epoch(self, mean_losses: Sequence[float]) -> None:
        """Record one epoch's mean task losses; only DWA uses them."""

    def before_step(self) -> None:
        """Hook run before the losses are back-propagated (GradNorm renormalises here)."""

    # --- shared pieces -----------------------------------------------------------------
    def generator(self) -> torch.Generator:
        """A generator seeded from (seed, step): the same draws after a resume."""
        return torch.Generator().manual_seed(self.seed * 1_000_003 + int(self.steps))

    def random_orders(self, gen: torch.Generator) -> list[list[int]]:
        """For each task i, the other tasks in a random order (PCGrad, GradVac)."""
        K = self.n_tasks
        return [[j for j in torch.randperm(K, generator=gen).tolist() if j != i] for i in range(K)]

    def backward(
        self, losses: Sequence[Tensor], shared_params: Sequence[Tensor], epoch: int = 0
    ) -> np.ndarray:
        """Back-propagate the combined losses; see the class docstring."""
        losses = list(losses)
        if len(losses) != self.n_tasks:
            raise ValueError(f"{self.name}: expected {self.n_tasks} losses, got {len(losses)}")
        for i, loss in enumerate(losses):
            if loss.dim() != 0:
                raise ValueError(f"{self.name}: loss {i} is not a scalar (shape {loss.shape})")
            if not torch.isfinite(loss.detach()):
                raise FloatingPointError(f"{self.name}: loss {i} is {float(loss)}")
        shared = [p for p in shared_params if p.requires_grad]
        self.before_step()
        try:
            return self._backward(losses, shared, epoch)
        finally:
            self.steps += 1

    def _backward(self, losses: list[Tensor], shared: list[Tensor], epoch: int) -> np.ndarray:
        raise NotImplementedError


class LossFamily(LossWeighting):
    """A method whose total loss is a function of the task losses."""

    def total(self, losses: list[Tensor], epoch: int) -> tuple[Tensor, np.ndarray]:
        """(total loss, weights used (n_tasks,)); by default ``sum w_i L_i``."""
        w = self.loss_weights(losses, epoch)
        total = sum(w[i] * L for i, L in enumerate(losses))
        return total, w.detach().cpu().numpy()

    def _backward(self, losses, shared, epoch):
        total, weights = self.total(losses, epoch)
        total.backward()
        return np.asarray(weights, dtype=float)


class GradientFamily(LossWeighting):
    """A method that combines the per-task gradients of the shared parameters."""

    def combine(
        self, G: Tensor, losses: list[Tensor], weights: np.ndarray, gen: torch.Generator
    ) -> tuple[Tensor, np.ndarray]:
        """G (K, P) weighted task gradients -> (gradient (P,), weights reported)."""
        raise NotImplementedError

    def _backward(self, losses, shared, epoch):
        if not shared:
            raise ValueError(f"{self.name}: no shared parameters that require grad")
        w = self.loss_weights(losses, epoch)
        before = [None if p.grad is None else p.grad.detach().clone() for p in shared]
        G, used = _task_gradients(w, losses, shared)
        weights = w.detach().cpu().numpy().astype(float)
        g, weights = self.combine(G, losses, weights, self.generator())
        offset = 0
        for k, p in enumerate(shared):
            n = p.numel()
            grad = g[offset : offset + n].view_as(p).to(p.dtype)
            offset += n
            if before[k] is not None:
                grad = grad + before[k]
            p.grad = grad if (used[k] or before[k] is not None) else None
        return weights


def _task_gradients(w: Tensor, losses: list[Tensor], shared: list[Tensor]):
    """Back-propagate each ``w_i L_i`` alone; returns (G (K, P), which shared params were
    reached). The task-specific parameters keep the sum of their task gradients."""
    rows, used = [], [False] * len(shared)
    for i, L in enumerate(losses):
        for p in shared:
            p.grad = None
        (w[i] * L).backward(retain_graph=i < len(losses) - 1)
        parts = []
        for k, p in enumerate(shared):
            if p.grad is None:
                parts.append(torch.zeros(p.numel(), device=p.device, dtype=p.dtype))
            else:
                used[k] = True
                parts.append(p.grad.detach().reshape(-1))
        rows.append(torch.cat(parts))
    return torch.stack(rows), used
