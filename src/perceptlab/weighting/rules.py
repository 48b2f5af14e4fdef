"""The balancing rules as pure functions of the task losses or gradients (no state).

Each is the formula of its paper; the per-method classes in :mod:`.loss_methods` and
:mod:`.gradient_methods` keep the state (histories, targets, random draws) and call these.
``G`` is always the (K, P) matrix of the K task gradients of the P shared parameters.
"""

from __future__ import annotations

from collections.abc import Sequence

import numpy as np
import torch
from scipy.optimize import minimize
from torch import Tensor

__all__ = ["dwa_weights", "pcgrad", "cagrad", "graddrop", "gradvac", "gradnorm_weight_grad"]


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
