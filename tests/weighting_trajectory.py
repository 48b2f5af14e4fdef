"""A fixed toy trajectory of every weighting method, shared by the regression test and the
script that wrote ``tests/golden/weighting_golden.json`` (from the single-class implementation
that the per-method classes replaced).

Toy: a float64 trunk (4 -> 3) shared by two linear heads, six Adam steps with the epoch
advancing every two steps (so DWA leaves its warm-up), fixed inputs. Recorded per step:
the weights ``backward`` returned and the trunk's gradient; at the end every parameter and
buffer of the weighting.
"""

from __future__ import annotations

import torch

HYPER = {"fixed": {"weights": [1.5, 0.5]}, "rlw": {"seed": 4}, "pcgrad": {"seed": 4},
         "graddrop": {"seed": 4}, "gradvac": {"seed": 4, "beta": 0.3}}  # fmt: skip


def trajectory(make_weighting, name: str) -> dict:
    """Run the toy for ``name``; returns lists of floats (JSON-ready)."""
    g = torch.Generator().manual_seed(0)
    x = torch.randn(16, 4, generator=g, dtype=torch.float64)
    y1 = torch.sin(x[:, 0]) + x[:, 1]
    y2 = x[:, 2] * x[:, 3] - x[:, 0]
    trunk = torch.nn.Linear(4, 3).double()
    heads = [torch.nn.Linear(3, 1).double() for _ in range(2)]
    with torch.no_grad():
        for k, p in enumerate([*trunk.parameters(), *(q for h in heads for q in h.parameters())]):
            p.copy_(torch.linspace(-0.5, 0.5, p.numel(), dtype=torch.float64).view_as(p) * (k + 1))
    w = make_weighting(name, 2, **HYPER.get(name, {})).double()
    params = [*trunk.parameters(), *(q for h in heads for q in h.parameters()), *w.parameters()]
    opt = torch.optim.Adam(params, lr=0.05)
    out = {"weights": [], "trunk_grad": []}
    for step in range(6):
        opt.zero_grad()
        z = torch.tanh(trunk(x))
        losses = [((heads[0](z).squeeze(1) - y1) ** 2).mean(),
                  ((heads[1](z).squeeze(1) - y2) ** 2).mean()]  # fmt: skip
        used = w.backward(losses, list(trunk.parameters()), epoch=step // 2)
        out["weights"].append([float(v) for v in used])
        out["trunk_grad"].append(trunk.weight.grad.reshape(-1).tolist())
        opt.step()
    out["state"] = {k: v.double().reshape(-1).tolist() for k, v in w.state_dict().items()}
    return out
