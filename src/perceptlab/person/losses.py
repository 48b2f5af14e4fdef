"""Task losses of paper 000 section V-A, with missing labels masked out.

- person, posture: cross-entropy over the samples that carry the label;
- orientation: the von Mises loss ``1 - exp(kappa (cos(delta) - 1))`` of the angle
  ``delta`` between predicted and true orientation (kappa = 1, after [28] via [5]).

Dual-task Eq. 1 and triple-task Eq. 2 weights are plain numbers for a "fixed"
:mod:`perceptlab.weighting` method.
"""

from __future__ import annotations

import torch
import torch.nn.functional as F

from perceptlab.person.batches import task_mask


def von_mises_loss(pred: torch.Tensor, theta_deg: torch.Tensor, kappa: float = 1.0) -> torch.Tensor:
    """Per-sample von Mises loss (N,) of unit vectors ``pred`` (N, 2) = (cos, sin)
    against angles ``theta_deg`` (N,); 0 when they agree, 1 - exp(-2 kappa) when opposite."""
    t = torch.deg2rad(theta_deg.to(pred.dtype))
    cos_delta = pred[:, 0] * torch.cos(t) + pred[:, 1] * torch.sin(t)
    return 1.0 - torch.exp(kappa * (cos_delta - 1.0))


def task_losses(
    out: dict[str, torch.Tensor], batch: dict[str, torch.Tensor], tasks, kappa: float = 1.0
) -> list[torch.Tensor]:
    """Mean loss of each task in ``tasks`` over the batch's samples labelled for it.

    A task without any labelled sample in the batch contributes a zero that still
    depends on the head (so every parameter gets a gradient, a zero one).
    """
    losses = []
    for t in tasks:
        m = task_mask(batch, t).to(out[t].device)
        if not m.any():
            losses.append(out[t].sum() * 0.0)
        elif t == "orientation":
            losses.append(von_mises_loss(out[t][m], batch[t].to(out[t].device)[m], kappa).mean())
        else:
            losses.append(F.cross_entropy(out[t][m], batch[t].to(out[t].device)[m]))
    return losses


def eq2_weights(lambda_o: float, lambda_p: float, lambda_i: float) -> dict[str, float]:
    """Eq. 2: L = (1 - l_I)(l_O L_O + l_P L_P) + l_I L_I; with l_I = 0 it is Eq. 1."""
    for name, v in (("lambda_o", lambda_o), ("lambda_p", lambda_p), ("lambda_i", lambda_i)):
        if not 0.0 <= v <= 1.0:
            raise ValueError(f"{name} must be in [0, 1], got {v}")
    return {
        "person": lambda_i,
        "posture": (1 - lambda_i) * lambda_p,
        "orientation": (1 - lambda_i) * lambda_o,
    }
