import math
import time

import numpy as np
import pytest
import torch
from torch import nn

from perceptlab.profiling import timing as pf


def test_count_parameters_linear_and_trainable_only():
    lin = nn.Linear(10, 5)
    assert pf.count_parameters(lin) == 55
    lin.bias.requires_grad_(False)
    assert pf.count_parameters(lin, trainable_only=True) == 50
    assert pf.count_parameters(lin) == 55
    # tied weights count once, BatchNorm buffers not at all
    a = nn.Linear(4, 4, bias=False)
    tied = nn.Sequential(a, nn.BatchNorm1d(4), a)
    assert pf.count_parameters(tied) == 16 + 8


def test_count_flops_linear_and_conv_formulas():
    assert pf.count_flops(nn.Linear(10, 5), torch.randn(7, 10)) == 2 * 10 * 5 * 7
    conv = nn.Conv2d(3, 8, kernel_size=3, padding=1)
    x = torch.randn(2, 3, 16, 16)
    # each output pixel: 8 channels x (3*3*3) multiply-adds
    assert pf.count_flops(conv, (x,)) == 2 * 2 * 8 * 16 * 16 * 3 * 3 * 3


class MatMul(nn.Module):
    def forward(self, a, b):
        return a @ b


def test_count_flops_tuple_inputs():
    # a tuple is unpacked into positional arguments: (5x3) @ (3x4) = 2*5*3*4 FLOPs
    assert pf.count_flops(MatMul(), (torch.randn(5, 3), torch.randn(3, 4))) == 2 * 5 * 3 * 4


def test_measure_latency_keys_threads_and_inference_mode():
    before = torch.get_num_threads()
    inside = []

    def fn():
        inside.append((torch.get_num_threads(), torch.is_inference_mode_enabled()))
        return torch.randn(32, 32) @ torch.randn(32, 32)

    out = pf.measure_latency(fn, warmup=2, repeats=5, threads=1)
    assert len(inside) == 7 and all(t == (1, True) for t in inside)
    assert torch.get_num_threads() == before
    assert out["repeats"] == 5 and out["threads"] == 1 and out["device"] == "cpu"
    for k in ("median_ms", "iqr_ms", "p10_ms", "p90_ms", "mean_ms", "min_ms"):
        assert math.isfinite(out[k]) and out[k] >= 0
    assert out["median_ms"] > 0
    assert out["p10_ms"] <= out["median_ms"] <= out["p90_ms"]


def test_measure_latency_counts_the_page_faults_of_fresh_memory():
    size = 64 << 20  # above glibc's largest mmap threshold: fresh pages on every call

    def fresh():
        np.frombuffer(bytearray(size), np.uint8)[::4096] = 1  # touch each 4 KB page

    kept = np.zeros(size, np.uint8)

    def reused():
        kept[::4096] = 1

    a = pf.measure_latency(fresh, warmup=1, repeats=3)
    b = pf.measure_latency(reused, warmup=1, repeats=3)
    if a["minor_faults_per_call"] is None:
        pytest.skip("no page-fault counts on this OS")
    assert a["minor_faults_per_call"] > 0.5 * size / 4096
    assert b["minor_faults_per_call"] < 100


def test_threads_restored_after_error_and_custom_sync():
    before = torch.get_num_threads()

    def boom():
        raise RuntimeError("x")

    with pytest.raises(RuntimeError):
        pf.measure_latency(boom, threads=1)
    assert torch.get_num_threads() == before
    syncs = []
    pf.measure_latency(lambda: None, warmup=1, repeats=3, sync=lambda: syncs.append(1))
    assert len(syncs) == 1 + 3  # once after warm-up, once per timed call
    with pytest.raises(ValueError, match="repeats"):
        pf.measure_latency(lambda: None, repeats=0)


def test_matmul_peak_and_profile_model_row():
    peak = pf.matmul_peak_gflops(threads=1, n=128, repeats=3)
    assert math.isfinite(peak) and peak > 0
    model = nn.Sequential(nn.Linear(64, 32), nn.ReLU(), nn.Dropout(0.5), nn.Linear(32, 4))
    model.train()
    row = pf.profile_model(model, torch.randn(8, 64), threads=1, warmup=1, repeats=5,
                           peak_gflops=peak)  # fmt: skip
    assert model.training  # restored
    assert row["params"] == 64 * 32 + 32 + 32 * 4 + 4
    assert row["gflops"] == pytest.approx(2 * 8 * (64 * 32 + 32 * 4) / 1e9)
    assert row["hz"] == pytest.approx(1000 / row["median_ms"])
    assert row["achieved_gflops"] == pytest.approx(row["gflops"] / (row["median_ms"] / 1000))
    assert row["share_of_peak"] == pytest.approx(row["achieved_gflops"] / peak)
    assert row["threads"] == 1
    assert pf.profile_model(model, torch.randn(2, 64), repeats=2)["share_of_peak"] is None


def test_profile_model_name_and_batch():
    row = pf.profile_model(nn.Linear(6, 2), torch.randn(5, 6), warmup=0, repeats=2, name="lin")
    assert row["model"] == "lin" and row["batch"] == 5
    assert pf.profile_model(nn.Linear(6, 2), torch.randn(3, 6), repeats=1)["model"] == "Linear"


def test_thread_counts_and_cuda_status():
    counts = pf.thread_counts()
    assert counts[0] == 1 and list(counts) == sorted(set(counts))
    ok, why = pf.cuda_status()
    assert isinstance(ok, bool) and isinstance(why, str) and why
    assert ok == torch.cuda.is_available()


def test_peak_gflops_table_keys_follow_threads():
    table = pf.peak_gflops_table((1,), n=96, repeats=2, cuda=False)
    assert set(table) == {"1"}
    assert math.isfinite(table["1"]) and table["1"] > 0
    # the thread count is restored after measuring
    before = torch.get_num_threads()
    pf.peak_gflops_table((1, 2), n=64, repeats=1, cuda=False)
    assert torch.get_num_threads() == before


def test_limit_threads_sets_torch_blas_and_opencv_and_restores():
    import cv2
    from threadpoolctl import threadpool_info

    before, cv_before = torch.get_num_threads(), cv2.getNumThreads()
    cv2.setNumThreads(2)
    try:
        with pf.limit_threads(1) as n:
            assert n == 1 and torch.get_num_threads() == 1 and cv2.getNumThreads() == 1
            assert all(p["num_threads"] == 1 for p in threadpool_info())
        assert torch.get_num_threads() == before and cv2.getNumThreads() == 2
    finally:
        cv2.setNumThreads(cv_before)


def test_interleaved_latency_alternates_calls():
    order = []
    out = pf.interleaved_latency(
        {"a": lambda: order.append("a"), "b": lambda: order.append("b")},
        warmup=1,
        repeats=3,
        threads=1,
    )
    assert order == ["a", "b"] + ["a", "b"] * 3  # warm-up of each, then alternating rounds
    assert set(out) == {"a", "b"} and out["a"]["repeats"] == 3 and out["b"]["threads"] == 1
    assert all(v["median_ms"] >= 0 and v["iqr_ms"] >= 0 for v in out.values())
    with pytest.raises(ValueError, match="repeats"):
        pf.interleaved_latency({"a": lambda: None}, repeats=0)


def test_interleaved_latency_settles_before_each_call_untimed():
    stamps = []
    out = pf.interleaved_latency(
        {"a": lambda: stamps.append(time.perf_counter())}, warmup=0, repeats=4, settle_s=0.02
    )
    assert min(b - a for a, b in zip(stamps, stamps[1:])) >= 0.02  # spaced by the pause ...
    assert out["a"]["median_ms"] < 5  # ... which the timings leave out
    with pytest.raises(ValueError, match="settle_s"):
        pf.interleaved_latency({"a": lambda: None}, settle_s=-1)
