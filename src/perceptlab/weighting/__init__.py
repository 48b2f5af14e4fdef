"""Multi-task loss weighting and gradient surgery behind one interface.

Paper 001 (section 3.5, Table 3) compares ten ways of balancing its two tasks; paper 000
uses fixed weights and learned uncertainties. All of them are a :class:`LossWeighting`:

>>> w = make_weighting("pcgrad", n_tasks=2, seed=0)
>>> optimizer.zero_grad()
>>> used = w.backward([loss_a, loss_b], shared_params)   # fills every .grad
>>> optimizer.step()

Two families:

* loss weighting ("equal", "fixed", "dwa", "gls", "rlw", "uncertainty"): the total loss
  is a function of the task losses and is back-propagated once;
* gradient methods ("gradnorm", "cagrad", "graddrop", "gradvac", "pcgrad"): each task's
  loss is back-propagated on its own (one backward pass per task), the per-task gradients
  of the *shared* parameters are flattened into rows ``G`` (shape ``(n_tasks, P)``) and
  combined by the method's rule. Every other parameter gets the gradient of its own
  weighted task loss, exactly as ``sum(w_i * L_i).backward()`` would give it.

Learnable weighting parameters ("uncertainty" log-variances, "gradnorm" weights) live in
the module: add ``weighting.parameters()`` to the optimizer, or attach the weighting to
the model as a submodule (``model.weighting = w``), which also puts its buffers (DWA's
loss history, GradNorm's initial losses, GradVac's targets, the step counter that seeds
the random methods) into the model's ``state_dict``, so ``perceptlab.train.fit``
checkpoints and resumes it exactly.

Scale convention: with equal weights every method reduces to the *sum* of the task
gradients (the "equal" baseline); CAGrad's update is scaled by ``n_tasks`` accordingly.
"""

from __future__ import annotations

from collections.abc import Callable, Sequence

import numpy as np
import torch
from scipy.optimize import minimize
from torch import Tensor, nn

__all__ = [
    "METHODS",
    "LossWeighting",
    "make_weighting",
    "weighting_step_fn",
    "dwa_weights",
    "pcgrad",
    "cagrad",
    "graddrop",
    "gradvac",
    "gradnorm_weight_grad",
]

METHODS = (
    "equal", "fixed", "dwa", "gls", "rlw", "uncertainty",
    "gradnorm", "cagrad", "graddrop", "gradvac", "pcgrad",
)  # fmt: skip
_GRADIENT_METHODS = ("gradnorm", "cagrad", "graddrop", "gradvac", "pcgrad")


# --------------------------------------------------------------------------- pure rules


def dwa_weights(prev: Sequence[float], prev2: Sequence[float], T: float = 2.0) -> np.ndarray:
    """Dynamic Weight Average (Liu et al. 2019, Eq. 7): ``w_i = K exp(r_i / T) /
    sum_j exp(r_j / T)`` with ``r_i = L_i(t-1) / L_i(t-2)``, the ratio of the mean task
    losses of the last two epochs. Shape ``(K,)``, sums to K."""
    prev, prev2 = np.asarray(prev, float), np.asarray(prev2, float)
    if prev.shape != prev2.shape or prev.ndim != 1:
        raise ValueError(f"dwa_weights: loss histories of shapes {prev.shape}, {prev2.shape}")
    if np.any(prev2 <= 0):
        raise ValueError("dwa_weights: losses must be positive")
    if T <= 0:
        raise ValueError(f"dwa_weights: temperature T must be > 0, got {T}")
    r = prev / prev2 / T
    e = np.exp(r - r.max())
    return len(prev) * e / e.sum()


def pcgrad(G: Tensor, order: Sequence[Sequence[int]] | None = None) -> Tensor:
    """Projecting Conflicting Gradients (Yu et al. 2020, Alg. 1).

    G: (K, P) task gradients. For each task i, for the other tasks j in ``order[i]``
    (random in the paper), if ``g_i . g_j < 0`` the component of the (already projected)
    ``g_i`` along ``g_j`` is removed. Returns the sum of the projected gradients, (P,).
    """
    K = G.shape[0]
    out = torch.zeros_like(G[0])
    for i in range(K):
        gi = G[i].clone()
        for j in order[i] if order is not None else [j for j in range(K) if j != i]:
            dot = gi @ G[j]
            if dot < 0:
                gi = gi - dot / (G[j] @ G[j]).clamp_min(1e-20) * G[j]
        out += gi
    return out


def cagrad(G: Tensor, c: float = 0.5) -> tuple[Tensor, np.ndarray]:
    """Conflict-Averse Gradient descent (Liu et al. 2021, Eq. 4 and its dual).

    With ``g0`` the mean gradient, CAGrad looks for the update ``d`` that maximises the
    worst task improvement ``min_i g_i . d`` within the ball ``|d - g0| <= c |g0|``. The
    dual is ``min_{w in simplex} g_w . g0 + c |g0| |g_w|`` with ``g_w = sum w_i g_i``, and
    ``d = g0 + c |g0| / |g_w| * g_w``. Returns ``(K * d, per-task weights)`` so that ``c = 0``
    gives the plain sum of the gradients; the weights satisfy ``K * d = sum w_i g_i``.
    """
    K = G.shape[0]
    GG = (G.double() @ G.double().T).cpu().numpy()
    g0_norm = float(np.sqrt(max(GG.mean(), 0.0)))
    if c == 0 or g0_norm == 0:
        return G.sum(0), np.ones(K)
    sqrt_phi = c * g0_norm
    b = GG.mean(1)  # g_i . g0

    def f(w):
        gw2 = max(w @ GG @ w, 1e-20)
        val = w @ b + sqrt_phi * np.sqrt(gw2)
        return val, b + sqrt_phi * (GG @ w) / np.sqrt(gw2)

    res = minimize(f, np.full(K, 1.0 / K), jac=True, method="SLSQP",
                   bounds=[(0.0, 1.0)] * K,
                   constraints=[{"type": "eq", "fun": lambda w: w.sum() - 1.0,
                                 "jac": lambda w: np.ones_like(w)}],
                   options={"ftol": 1e-12, "maxiter": 200})  # fmt: skip
    w = np.clip(res.x, 0.0, None)
    w = w / w.sum()
    gw_norm = float(np.sqrt(max(w @ GG @ w, 1e-20)))
    coef = 1.0 / K + sqrt_phi / gw_norm * w  # d = sum coef_i g_i
    weights = K * coef
    return (torch.as_tensor(weights, dtype=G.dtype, device=G.device) @ G), weights


def graddrop(G: Tensor, u: Tensor, leak: float = 0.0) -> Tensor:
    """Gradient Sign Dropout (Chen et al. 2020, Eqs. 1-3), applied per gradient element.

    Positive sign purity ``P = (1 + sum_i g_i / sum_i |g_i|) / 2``; with ``u ~ U(0, 1)`` per
    element, task i's element is kept if ``P > u`` and ``g_i > 0`` or ``P < u`` and
    ``g_i < 0``. ``leak`` in [0, 1] lets that fraction of every gradient through anyway.
    (The paper drops at an activation layer; here it acts on the shared parameters.)
    """
    P = 0.5 * (1.0 + G.sum(0) / G.abs().sum(0).clamp_min(1e-20))
    keep = ((P > u) & (G > 0)) | ((P < u) & (G < 0))
    return (G * (leak + (1.0 - leak) * keep.to(G.dtype))).sum(0)


def gradvac(
    G: Tensor, targets: Tensor, beta: float = 0.01, order: Sequence[Sequence[int]] | None = None
) -> tuple[Tensor, Tensor]:
    """Gradient Vaccine (Wang et al. 2021, Eqs. 4 and 5).

    For each ordered pair (i, j), with ``phi`` the cosine of the (updated) ``g_i`` and
    ``g_j`` and ``phi_t = targets[i, j]`` the EMA goal, if ``phi < phi_t``:
    ``g_i += g_j |g_i| (phi_t sqrt(1 - phi^2) - phi sqrt(1 - phi_t^2)) / (|g_j| sqrt(1 -
    phi_t^2))``, which sets their cosine to ``phi_t``. The goal then moves,
    ``phi_t <- (1 - beta) phi_t + beta phi``. With goals 0 the first update is PCGrad's.
    Returns (sum of the updated gradients (P,), new targets (K, K)).
    """
    K = G.shape[0]
    targets = targets.clone()
    out = torch.zeros_like(G[0])
    for i in range(K):
        gi = G[i].clone()
        for j in order[i] if order is not None else [j for j in range(K) if j != i]:
            ni, nj = gi.norm(), G[j].norm()
            if ni == 0 or nj == 0:
                continue
            phi = float((gi @ G[j]) / (ni * nj))
            phi_t = float(targets[i, j])
            if phi < phi_t:
                num = phi_t * np.sqrt(max(1 - phi**2, 0.0)) - phi * np.sqrt(max(1 - phi_t**2, 0.0))
                gi = gi + G[j] * ni * num / (nj * np.sqrt(max(1 - phi_t**2, 1e-12)))
            targets[i, j] = (1 - beta) * phi_t + beta * phi
        out += gi
    return out, targets


def gradnorm_weight_grad(
    grad_norms: np.ndarray, weights: np.ndarray, loss_ratios: np.ndarray, alpha: float = 1.5
) -> np.ndarray:
    """Gradient of GradNorm's loss ``sum_i |w_i |g_i| - mean_j(w_j |g_j|) r_i^alpha|``
    with respect to the task weights (Chen et al. 2018, Eqs. 1-2), the target held
    constant as in the paper. ``grad_norms`` are the unweighted |grad L_i| (K,),
    ``loss_ratios`` are ``L_i(t) / L_i(0)`` (K,); ``r_i`` is that ratio over its mean."""
    G = weights * grad_norms
    r = loss_ratios / loss_ratios.mean()
    target = G.mean() * r**alpha
    return np.sign(G - target) * grad_norms


# --------------------------------------------------------------------------- the module


class LossWeighting(nn.Module):
    """One balancing method for ``n_tasks`` losses; build it with :func:`make_weighting`.

    backward(losses, shared_params, epoch=0) -> np.ndarray (n_tasks,)
        Fills ``.grad`` of every parameter the losses depend on (adding to what is there,
        like ``Tensor.backward``; call ``optimizer.zero_grad()`` first) and returns the
        task weights used (effective weights for GLS and CAGrad, 1 for PCGrad, GradDrop
        and GradVac, whose rule is not a weighting).
    end_epoch(mean_losses)
        Closes a DWA epoch by hand. ``backward`` also does it by itself when ``epoch``
        increases, from the mean of the losses it saw, so fit's ``step_fn`` needs nothing.
    """

    def __init__(self, name: str, n_tasks: int, *, weights=None, T: float = 2.0,
                 alpha: float = 1.5, c: float = 0.5, beta: float = 0.01, leak: float = 0.0,
                 seed: int = 0):  # fmt: skip
        super().__init__()
        if name not in METHODS:
            raise ValueError(f"unknown weighting method {name!r}; choose one of {METHODS}")
        if int(n_tasks) != n_tasks or n_tasks < 1:
            raise ValueError(f"n_tasks must be a positive integer, got {n_tasks!r}")
        self.name, self.n_tasks, self.seed = name, int(n_tasks), int(seed)
        self.T, self.alpha, self.c, self.beta, self.leak = T, alpha, c, beta, leak
        n = self.n_tasks
        if name == "fixed":
            if weights is None or len(weights) != n:
                raise ValueError(f"'fixed' needs weights=... with {n} values, got {weights!r}")
            self.register_buffer("fixed_weights", torch.as_tensor(weights, dtype=torch.float64))
        elif weights is not None:
            raise ValueError(f"weights=... is only for 'fixed', not {name!r}")
        if name == "uncertainty":  # s_i = log sigma_i^2 (Kendall et al. 2018)
            self.log_vars = nn.Parameter(torch.zeros(n))
        if name == "gradnorm":
            self.task_weights = nn.Parameter(torch.ones(n))
            self.register_buffer("initial_losses", torch.zeros(n, dtype=torch.float64))
        if name == "gradvac":
            self.register_buffer("targets", torch.zeros(n, n, dtype=torch.float64))
        if name == "dwa":
            nan = torch.full((2, n), float("nan"), dtype=torch.float64)
            self.register_buffer("epoch_means", nan)  # mean losses of epochs t-1, t-2
            self.register_buffer("running", torch.zeros(n + 1, dtype=torch.float64))
            self.register_buffer("current_epoch", torch.tensor(-1))
        self.register_buffer("steps", torch.tensor(0))

    def extra_repr(self) -> str:
        return f"{self.name!r}, n_tasks={self.n_tasks}"

    # --- helpers -----------------------------------------------------------------
    def _generator(self) -> torch.Generator:
        # seeded from (seed, step) so that a resumed run draws what it would have drawn
        return torch.Generator().manual_seed(self.seed * 1_000_003 + int(self.steps))

    def _orders(self, gen: torch.Generator) -> list[list[int]]:
        K = self.n_tasks
        return [[j for j in torch.randperm(K, generator=gen).tolist() if j != i] for i in range(K)]

    def end_epoch(self, mean_losses: Sequence[float]) -> None:
        """Record one epoch's mean task losses (DWA); other methods ignore it."""
        if self.name != "dwa":
            return
        m = torch.as_tensor(np.asarray(mean_losses, float), dtype=torch.float64)
        if m.shape != (self.n_tasks,):
            raise ValueError(f"end_epoch: expected {self.n_tasks} mean losses, got {m.shape}")
        self.epoch_means[1] = self.epoch_means[0].clone()
        self.epoch_means[0] = m
        self.running.zero_()

    def _loss_weights(self, losses: list[Tensor], epoch: int) -> Tensor:
        """Weights of the loss-weighting family, as a float tensor (n,)."""
        n, dev = self.n_tasks, losses[0].device
        if self.name in ("equal", "pcgrad", "graddrop", "gradvac", "cagrad"):
            return torch.ones(n, device=dev)
        if self.name == "fixed":
            return self.fixed_weights.float().to(dev)
        if self.name == "rlw":  # Lin et al. 2022: softmax of standard normal draws
            return torch.softmax(torch.randn(n, generator=self._generator()), 0).to(dev)
        if self.name == "dwa":
            if int(self.current_epoch) >= 0 and epoch > int(self.current_epoch):
                cnt = float(self.running[-1])
                if cnt > 0:
                    self.end_epoch((self.running[:-1] / cnt).numpy())
            self.current_epoch.fill_(epoch)
            vals = torch.stack([loss.detach().double().cpu() for loss in losses])
            self.running[:-1] += vals
            self.running[-1] += 1
            if torch.isnan(self.epoch_means).any():  # first two epochs: equal weights
                return torch.ones(n, device=dev)
            w = dwa_weights(self.epoch_means[0].numpy(), self.epoch_means[1].numpy(), self.T)
            return torch.as_tensor(w, dtype=torch.float32, device=dev)
        if self.name == "gradnorm":
            return self.task_weights.detach().to(dev)
        raise AssertionError(self.name)

    # --- the step ------------------------------------------------------------------
    def backward(self, losses: Sequence[Tensor], shared_params: Sequence[Tensor],
                 epoch: int = 0) -> np.ndarray:  # fmt: skip
        losses = list(losses)
        if len(losses) != self.n_tasks:
            raise ValueError(f"{self.name}: expected {self.n_tasks} losses, got {len(losses)}")
        for i, loss in enumerate(losses):
            if loss.dim() != 0:
                raise ValueError(f"{self.name}: loss {i} is not a scalar (shape {loss.shape})")
            if not torch.isfinite(loss.detach()):
                raise FloatingPointError(f"{self.name}: loss {i} is {float(loss)}")
        shared = [p for p in shared_params if p.requires_grad]
        if self.name == "gradnorm":
            with torch.no_grad():  # keep the weights positive and summing to n (section 3.1)
                w = self.task_weights.clamp_min(1e-3)
                self.task_weights.copy_(w * self.n_tasks / w.sum())
        try:
            if self.name in _GRADIENT_METHODS:
                return self._gradient_backward(losses, shared, epoch)
            return self._loss_backward(losses, epoch)
        finally:
            self.steps += 1

    def _loss_backward(self, losses: list[Tensor], epoch: int) -> np.ndarray:
        if self.name == "gls":  # Chennupati et al. 2019: geometric mean of the losses
            stacked = torch.stack(losses)
            if (stacked.detach() <= 0).any():
                raise ValueError("gls: the geometric loss strategy needs positive losses")
            total = torch.exp(torch.log(stacked).mean())
            weights = (total.detach() / (self.n_tasks * stacked.detach())).cpu().numpy()
        elif self.name == "uncertainty":
            # Kendall et al. 2018 Eq. 7 form: L_i / (2 sigma_i^2) + log(sigma_i) per task
            s = self.log_vars.to(losses[0].device)
            total = sum(0.5 * torch.exp(-s[i]) * L + 0.5 * s[i] for i, L in enumerate(losses))
            weights = (0.5 * torch.exp(-s.detach())).cpu().numpy()
        else:
            w = self._loss_weights(losses, epoch)
            total = sum(w[i] * L for i, L in enumerate(losses))
            weights = w.detach().cpu().numpy()
        total.backward()
        return np.asarray(weights, dtype=float)

    def _gradient_backward(self, losses: list[Tensor], shared: list[Tensor],
                           epoch: int) -> np.ndarray:  # fmt: skip
        if not shared:
            raise ValueError(f"{self.name}: no shared parameters that require grad")
        w = self._loss_weights(losses, epoch)
        before = [None if p.grad is None else p.grad.detach().clone() for p in shared]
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
        G = torch.stack(rows)  # weighted task gradients w_i g_i, (K, P)
        weights = w.detach().cpu().numpy().astype(float)
        gen = self._generator()
        if self.name == "gradnorm":
            self._gradnorm_update(G, losses, weights)
            g = G.sum(0)
        elif self.name == "pcgrad":
            g = pcgrad(G, self._orders(gen))
        elif self.name == "gradvac":
            g, self.targets = gradvac(G.double(), self.targets, self.beta, self._orders(gen))
            g = g.to(G.dtype)
        elif self.name == "graddrop":
            g = graddrop(G, torch.rand(G.shape[1], generator=gen).to(G.device), self.leak)
        else:  # cagrad
            g, weights = cagrad(G, self.c)
        offset = 0
        for k, p in enumerate(shared):
            n = p.numel()
            grad = g[offset : offset + n].view_as(p).to(p.dtype)
            offset += n
            if before[k] is not None:
                grad = grad + before[k]
            p.grad = grad if (used[k] or before[k] is not None) else None
        return weights

    def _gradnorm_update(self, G: Tensor, losses: list[Tensor], weights: np.ndarray) -> None:
        """Fill ``task_weights.grad`` with GradNorm's rule; the optimizer then steps them."""
        L = np.array([float(x.detach()) for x in losses])
        if int(self.steps) == 0 or (self.initial_losses == 0).all():
            self.initial_losses.copy_(torch.as_tensor(L))
        ratios = L / np.maximum(self.initial_losses.cpu().numpy(), 1e-20)
        norms = (G.double().norm(dim=1).cpu().numpy()) / np.maximum(weights, 1e-20)
        grad = gradnorm_weight_grad(norms, weights, ratios, self.alpha)
        tw = self.task_weights
        gt = torch.as_tensor(grad, dtype=tw.dtype, device=tw.device)
        tw.grad = gt if tw.grad is None else tw.grad + gt


def make_weighting(name: str, n_tasks: int, **hyper) -> LossWeighting:
    """Build a balancing method by name (one of :data:`METHODS`).

    Hyper-parameters (defaults follow paper 001 section 3.5): ``fixed``: ``weights``;
    ``dwa``: ``T=2``; ``gradnorm``: ``alpha=1.5``; ``cagrad``: ``c=0.5``; ``gradvac``:
    ``beta=0.01``; ``graddrop``: ``leak=0``; ``rlw``, ``pcgrad``, ``graddrop``, ``gradvac``:
    ``seed=0``. An argument a method does not use is rejected.
    """
    allowed = {"fixed": {"weights"}, "dwa": {"T"}, "gradnorm": {"alpha"}, "cagrad": {"c"},
               "gradvac": {"beta", "seed"}, "graddrop": {"leak", "seed"},
               "rlw": {"seed"}, "pcgrad": {"seed"}}  # fmt: skip
    if name not in METHODS:
        raise ValueError(f"unknown weighting method {name!r}; choose one of {METHODS}")
    extra = set(hyper) - allowed.get(name, set())
    if extra:
        raise ValueError(f"{name!r} does not take {sorted(extra)}")
    return LossWeighting(name, n_tasks, **hyper)


def weighting_step_fn(
    weighting: LossWeighting,
    task_losses_fn: Callable,
    shared_params_fn: Callable,
    grad_clip: float | None = None,
) -> Callable:
    """A ``step_fn`` for :func:`perceptlab.train.fit`.

    task_losses_fn(model, batch, device) -> list of scalar losses (or (list, logs dict)).
    shared_params_fn(model) -> the shared parameters (e.g. the backbone's).
    The optimizer must hold ``weighting.parameters()`` too when the method learns
    (or the weighting must be a submodule of the model). Logs ``loss`` (the unweighted
    sum), ``loss_<i>`` and ``weight_<i>``.
    """

    def step(model, batch, optimizer, device, epoch):
        optimizer.zero_grad(set_to_none=True)
        out = task_losses_fn(model, batch, device)
        losses, logs = out if isinstance(out, tuple) else (out, {})
        used = weighting.backward(list(losses), list(shared_params_fn(model)), epoch)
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
