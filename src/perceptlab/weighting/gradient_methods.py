"""Gradient methods: one backward pass per task, and a rule on the per-task gradients of
the shared parameters. Defaults follow paper 001 section 3.5; where they differ from
LibMTL's implementation the class docstring says so."""

from __future__ import annotations

import numpy as np
import torch

from perceptlab.weighting.base import GradientFamily
from perceptlab.weighting.rules import cagrad, graddrop, gradnorm_weight_grad, gradvac, pcgrad


class GradNorm(GradientFamily):
    """GradNorm (Chen et al. 2018) with asymmetry ``alpha``: learnable task weights, kept
    positive and summing to K, pulled towards equal weighted gradient norms scaled by the
    relative inverse training rates. The optimizer steps the weights: the method fills
    ``task_weights.grad``."""

    name = "gradnorm"
    hyper = ("alpha",)

    def __init__(self, n_tasks: int, *, alpha: float = 1.5, seed: int = 0):
        super().__init__(n_tasks, seed=seed)
        self.alpha = alpha
        self.task_weights = torch.nn.Parameter(torch.ones(self.n_tasks))
        self.register_buffer("initial_losses", torch.zeros(self.n_tasks, dtype=torch.float64))

    def before_step(self):
        with torch.no_grad():  # positive and summing to K (section 3.1 of the paper)
            w = self.task_weights.clamp_min(1e-3)
            self.task_weights.copy_(w * self.n_tasks / w.sum())

    def loss_weights(self, losses, epoch):
        return self.task_weights.detach().to(losses[0].device)

    def combine(self, G, losses, weights, gen):
        L = np.array([float(x.detach()) for x in losses])
        if int(self.steps) == 0 or (self.initial_losses == 0).all():
            self.initial_losses.copy_(torch.as_tensor(L))
        ratios = L / np.maximum(self.initial_losses.cpu().numpy(), 1e-20)
        norms = (G.double().norm(dim=1).cpu().numpy()) / np.maximum(weights, 1e-20)
        grad = gradnorm_weight_grad(norms, weights, ratios, self.alpha)
        tw = self.task_weights
        gt = torch.as_tensor(grad, dtype=tw.dtype, device=tw.device)
        tw.grad = gt if tw.grad is None else tw.grad + gt
        return G.sum(0), weights


class CAGrad(GradientFamily):
    """Conflict-averse gradient descent (Liu et al. 2021) with ball radius ``c``. Returns
    ``K d`` (so ``c = 0`` is the plain sum); LibMTL further divides by ``1 + c^2``."""

    name = "cagrad"
    hyper = ("c",)

    def __init__(self, n_tasks: int, *, c: float = 0.5, seed: int = 0):
        super().__init__(n_tasks, seed=seed)
        self.c = c

    def combine(self, G, losses, weights, gen):
        return cagrad(G, self.c)


class GradDrop(GradientFamily):
    """Gradient sign dropout (Chen et al. 2020) on the shared parameters' gradients, one
    uniform draw per element; ``leak`` lets that fraction through. The paper (and LibMTL)
    drop at an activation layer shared by the tasks; here the tasks see different images,
    so no activation is shared and the rule acts on the parameter gradients."""

    name = "graddrop"
    hyper = ("leak", "seed")

    def __init__(self, n_tasks: int, *, leak: float = 0.0, seed: int = 0):
        super().__init__(n_tasks, seed=seed)
        self.leak = leak

    def combine(self, G, losses, weights, gen):
        return graddrop(G, torch.rand(G.shape[1], generator=gen).to(G.device), self.leak), weights


class GradVac(GradientFamily):
    """Gradient vaccine (Wang et al. 2021) with EMA rate ``beta`` over the whole shared
    gradient (one cosine goal per task pair). LibMTL's default is beta = 0.5 and it can
    also work per layer; paper 001 gives no value, 0.01 follows the GradVac paper."""

    name = "gradvac"
    hyper = ("beta", "seed")

    def __init__(self, n_tasks: int, *, beta: float = 0.01, seed: int = 0):
        super().__init__(n_tasks, seed=seed)
        self.beta = beta
        self.register_buffer(
            "targets", torch.zeros(self.n_tasks, self.n_tasks, dtype=torch.float64)
        )

    def combine(self, G, losses, weights, gen):
        g, self.targets = gradvac(G.double(), self.targets, self.beta, self.random_orders(gen))
        return g.to(G.dtype), weights


class PCGrad(GradientFamily):
    """Projecting conflicting gradients (Yu et al. 2020), the other tasks in a random order
    per task and step."""

    name = "pcgrad"
    hyper = ("seed",)

    def combine(self, G, losses, weights, gen):
        return pcgrad(G, self.random_orders(gen)), weights
