"""The per-method weighting classes give the numbers of the single-class implementation
they replaced (golden trajectories in tests/golden/weighting_golden.json, written by
``weighting_trajectory.trajectory`` with that implementation), and the registry is the one
list of methods."""

import json
from pathlib import Path

import numpy as np
import pytest
import torch
from weighting_trajectory import trajectory

from perceptlab import weighting
from perceptlab.weighting import (
    GRADIENT_METHODS,
    METHODS,
    REGISTRY,
    GradientFamily,
    LossFamily,
    LossWeighting,
    make_weighting,
    weighting_step_fn,
)

GOLDEN = json.loads((Path(__file__).parent / "golden" / "weighting_golden.json").read_text())


@pytest.mark.parametrize("name", METHODS)
def test_same_numbers_as_the_single_class_implementation(name):
    got, want = trajectory(make_weighting, name), GOLDEN[name]
    np.testing.assert_allclose(got["weights"], want["weights"], rtol=1e-9, atol=1e-12)
    np.testing.assert_allclose(got["trunk_grad"], want["trunk_grad"], rtol=1e-9, atol=1e-12)
    assert set(got["state"]) == set(want["state"])  # checkpoints keep their keys
    for k, v in want["state"].items():
        np.testing.assert_allclose(got["state"][k], v, rtol=1e-9, atol=1e-12, err_msg=k)


def test_registry_is_the_one_list():
    assert set(GOLDEN) == set(METHODS) == set(REGISTRY)
    assert set(GRADIENT_METHODS) == {"gradnorm", "cagrad", "graddrop", "gradvac", "pcgrad"}
    for name, cls in REGISTRY.items():
        assert cls.name == name and issubclass(cls, LossWeighting)
        family = GradientFamily if name in GRADIENT_METHODS else LossFamily
        assert issubclass(cls, family)
        hyper = {"weights": [1.0, 1.0]} if name == "fixed" else {}
        assert isinstance(make_weighting(name, 2, **hyper), cls)
    assert weighting.METHODS is METHODS


def test_bad_n_tasks_rejected():
    for bad in (0, 1.5, True):
        with pytest.raises(ValueError, match="n_tasks"):
            make_weighting("equal", bad)


def test_step_fn_runs_the_forward_under_the_fast_path_and_casts_losses():
    from perceptlab.accel import FastPath

    seen = []

    class Spy(FastPath):
        def autocast(self):
            seen.append(torch.is_autocast_enabled("cpu"))
            return torch.autocast("cpu", dtype=torch.bfloat16)

    torch.manual_seed(0)
    net = torch.nn.ModuleDict({"t": torch.nn.Linear(4, 4), "a": torch.nn.Linear(4, 1),
                               "b": torch.nn.Linear(4, 1)})  # fmt: skip
    x = torch.randn(8, 4)

    def losses(m, batch, device):
        z = m["t"](batch)
        out = [m["a"](z).pow(2).mean(), m["b"](z).abs().mean()]
        assert out[0].dtype == torch.bfloat16  # autocast was on around the forward
        return out

    w = make_weighting("pcgrad", 2)
    step = weighting_step_fn(w, losses, lambda m: m["t"].parameters(), fast=Spy("bf16"))
    opt = torch.optim.SGD(net.parameters(), lr=0.1)
    logs = step(net, x, opt, "cpu", 0)
    assert seen == [False] and np.isfinite(logs["loss"])
    assert all(p.grad is not None and p.grad.dtype == torch.float32 for p in net.parameters())
