"""Loss-weighting methods: the total loss is a function of the task losses and is
back-propagated once. Defaults follow paper 001 section 3.5."""

from __future__ import annotations

from collections.abc import Sequence

import numpy as np
import torch
from torch import nn

from perceptlab.weighting.base import LossFamily
from perceptlab.weighting.rules import dwa_weights


class Equal(LossFamily):
    """Equal weighting: ``sum L_i`` (the baseline every other method is compared with)."""

    name = "equal"


class Fixed(LossFamily):
    """Hand-set weights: ``sum w_i L_i`` with ``weights`` (n_tasks,) given."""

    name = "fixed"
    hyper = ("weights",)

    def __init__(self, n_tasks: int, *, weights=None, seed: int = 0):
        super().__init__(n_tasks, seed=seed)
        if weights is None or len(weights) != self.n_tasks:
            raise ValueError(
                f"'fixed' needs weights=... with {self.n_tasks} values, got {weights!r}"
            )
        self.register_buffer("fixed_weights", torch.as_tensor(weights, dtype=torch.float64))

    def loss_weights(self, losses, epoch):
        return self.fixed_weights.float().to(losses[0].device)


class DWA(LossFamily):
    """Dynamic Weight Average (Liu et al. 2019, Eq. 7) with temperature ``T``.

    The weights come from the ratio of the mean task losses of the last two epochs; the
    first two epochs use equal weights. ``backward`` closes an epoch by itself when
    ``epoch`` increases (from the mean of the losses it saw), so a training loop needs no
    call of :meth:`end_epoch`.
    """

    name = "dwa"
    hyper = ("T",)

    def __init__(self, n_tasks: int, *, T: float = 2.0, seed: int = 0):
        super().__init__(n_tasks, seed=seed)
        self.T = T
        nan = torch.full((2, self.n_tasks), float("nan"), dtype=torch.float64)
        self.register_buffer("epoch_means", nan)  # mean losses of epochs t-1, t-2
        self.register_buffer("running", torch.zeros(self.n_tasks + 1, dtype=torch.float64))
        self.register_buffer("current_epoch", torch.tensor(-1))

    def end_epoch(self, mean_losses: Sequence[float]) -> None:
        m = torch.as_tensor(np.asarray(mean_losses, float), dtype=torch.float64)
        if m.shape != (self.n_tasks,):
            raise ValueError(f"end_epoch: expected {self.n_tasks} mean losses, got {m.shape}")
        self.epoch_means[1] = self.epoch_means[0].clone()
        self.epoch_means[0] = m
        self.running.zero_()

    def loss_weights(self, losses, epoch):
        dev = losses[0].device
        if int(self.current_epoch) >= 0 and epoch > int(self.current_epoch):
            cnt = float(self.running[-1])
            if cnt > 0:
                self.end_epoch((self.running[:-1] / cnt).numpy())
        self.current_epoch.fill_(epoch)
        self.running[:-1] += torch.stack([loss.detach().double().cpu() for loss in losses])
        self.running[-1] += 1
        if torch.isnan(self.epoch_means).any():  # first two epochs: equal weights
            return torch.ones(self.n_tasks, device=dev)
        w = dwa_weights(self.epoch_means[0].numpy(), self.epoch_means[1].numpy(), self.T)
        return torch.as_tensor(w, dtype=torch.float32, device=dev)


class GLS(LossFamily):
    """Geometric loss strategy (Chennupati et al. 2019): the geometric mean of the losses,
    ``(prod L_i)^(1/K)``; reports the effective weights ``total / (K L_i)``."""

    name = "gls"

    def total(self, losses, epoch):
        stacked = torch.stack(losses)
        if (stacked.detach() <= 0).any():
            raise ValueError("gls: the geometric loss strategy needs positive losses")
        total = torch.exp(torch.log(stacked).mean())
        return total, (total.detach() / (self.n_tasks * stacked.detach())).cpu().numpy()


class RLW(LossFamily):
    """Random loss weighting (Lin et al. 2022): each step, the softmax of K standard normal
    draws, seeded from (seed, step)."""

    name = "rlw"
    hyper = ("seed",)

    def loss_weights(self, losses, epoch):
        w = torch.softmax(torch.randn(self.n_tasks, generator=self.generator()), 0)
        return w.to(losses[0].device)


class Uncertainty(LossFamily):
    """Uncertainty weighting (Kendall et al. 2018, Eq. 7 form): ``sum_i L_i / (2 sigma_i^2)
    + log sigma_i`` with learnable ``log_vars`` s_i = log sigma_i^2; reports
    ``1 / (2 sigma_i^2)``."""

    name = "uncertainty"

    def __init__(self, n_tasks: int, *, seed: int = 0):
        super().__init__(n_tasks, seed=seed)
        self.log_vars = nn.Parameter(torch.zeros(self.n_tasks))

    def total(self, losses, epoch):
        s = self.log_vars.to(losses[0].device)
        total = sum(0.5 * torch.exp(-s[i]) * L + 0.5 * s[i] for i, L in enumerate(losses))
        return total, (0.5 * torch.exp(-s.detach())).cpu().numpy()
