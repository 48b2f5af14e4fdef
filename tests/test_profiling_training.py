import pytest
import torch

from perceptlab import accel
from perceptlab.profiling.training import extraction_throughput, training_throughput


def _net():
    torch.manual_seed(0)
    return torch.nn.Sequential(
        torch.nn.Conv2d(1, 4, 3, padding=1),
        torch.nn.BatchNorm2d(4),
        torch.nn.ReLU(),
        torch.nn.Flatten(),
        torch.nn.Linear(4 * 8 * 8, 3),
    )


def _loss(model, batch):
    return torch.nn.functional.cross_entropy(model(batch["x"]), batch["y"])


def test_training_throughput_times_each_path_and_trains_copies():
    net = _net()
    before = [p.detach().clone() for p in net.parameters()]
    batch = {"x": torch.randn(6, 1, 8, 8), "y": torch.randint(0, 3, (6,))}
    paths = {"fp32": accel.FP32, "fast": accel.FastPath("bf16", channels_last=True, reason="t")}
    res = training_throughput(net, batch, _loss, paths, warmup=1, repeats=3, threads=1)
    assert list(res) == ["fp32", "fast"]
    for r in res.values():
        assert r["steps"] == 3 and r["samples_per_s"] > 0 and r["iqr_step_ms"] >= 0
    assert res["fast"]["speedup"] == pytest.approx(
        res["fast"]["samples_per_s"] / res["fp32"]["samples_per_s"]
    )
    assert res["fast"]["path"]["precision"] == "bf16"
    # the caller's model is not trained (each path steps its own copy)
    assert all(torch.equal(a, b) for a, b in zip(before, net.parameters(), strict=True))


def test_a_failing_path_is_reported_not_dropped():
    def bad_loss(model, batch):
        raise RuntimeError("no kernel for this")

    batch = (torch.randn(4, 1, 8, 8), torch.zeros(4, dtype=torch.long))
    res = training_throughput(_net(), batch, bad_loss, {"fp32": accel.FP32}, repeats=1)
    assert "RuntimeError: no kernel" in res["fp32"]["failed"]
    with pytest.raises(ValueError, match="repeats"):
        training_throughput(_net(), batch, bad_loss, {"fp32": accel.FP32}, repeats=0)


def test_extraction_throughput_compares_outputs():
    net = _net().eval()
    x = torch.randn(5, 1, 8, 8)
    paths = {"fp32": accel.FP32, "bf16": accel.FastPath("bf16", reason="t")}
    res = extraction_throughput(net, x, paths, repeats=2, threads=1)
    assert res["fp32"]["rel_error"] == 0.0 and 0 < res["bf16"]["rel_error"] < 0.05
    assert res["bf16"]["samples_per_s"] > 0 and "speedup" in res["bf16"]
