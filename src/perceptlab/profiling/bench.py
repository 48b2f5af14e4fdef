"""``make bench`` for notebook 05: the machine's ceiling and latency rows of reference nets.

Latency rows (model, batch, threads, device, median ms, IQR, Hz, params,
GFLOPs, share of peak), measured on torchvision classifiers with a one-channel (depth)
stem, i.e. the backbones the person nets of paper 000 are built on. A shared module may
not import a paper package, so the person nets themselves are timed in notebook 05; the
backbones dominate their cost (the heads are a few linear layers). Batch 20 is paper 000's
average number of candidates per frame (section V-B).
"""

from __future__ import annotations

import torch
import torchvision
from torch import nn

from perceptlab.profiling.timing import cuda_status, peak_gflops_table, profile_model, thread_counts
from perceptlab.profiling.variants import compare_variants

REFERENCE_NETS = ("mobilenet_v2_0.25", "mobilenet_v2_1.0", "resnet18")


def reference_net(name: str) -> nn.Module:
    """A torchvision classifier (random weights) whose first convolution takes 1 channel."""
    tv = torchvision.models
    if name.startswith("mobilenet_v2_"):
        net = tv.mobilenet_v2(weights=None, width_mult=float(name.rsplit("_", 1)[1]))
        c = net.features[0][0]
        net.features[0][0] = nn.Conv2d(1, c.out_channels, 3, 2, 1, bias=False)
    elif name in ("resnet18", "resnet34", "resnet50"):
        net = getattr(tv, name)(weights=None)
        net.conv1 = nn.Conv2d(1, 64, 7, 2, 3, bias=False)
    else:
        raise ValueError(f"unknown reference net {name!r}; choose from {REFERENCE_NETS}")
    return net.eval()


def run(quick: bool = False) -> dict:
    """Peak GFLOP/s per thread count and one row per (net, thread count); medians in ms."""
    batch, size = (4, 112) if quick else (20, 224)
    warmup, repeats = (1, 3) if quick else (2, 10)
    threads = thread_counts()
    peak = peak_gflops_table(threads, n=512 if quick else 1024, repeats=3 if quick else 5)
    x = torch.randn(batch, 1, size, size, generator=torch.Generator().manual_seed(0))
    rows = []
    for name in REFERENCE_NETS:
        net = reference_net(name)
        for t in threads:
            row = profile_model(
                net,
                x,
                threads=t,
                warmup=warmup,
                repeats=repeats,
                peak_gflops=peak[str(t)],
                name=name,
            )
            row["input"] = [1, size, size]
            rows.append(row)
    variants = compare_variants(
        reference_net("mobilenet_v2_0.25"),
        x,
        ("channels_last", "bf16_autocast", "int8_dynamic_linear", "torch_compile", "fp16_cuda"),
        threads=1,
        warmup=warmup,
        repeats=repeats,
        skip={
            "torch_compile": "not in the bench (compiling takes 1-3 min "
            "per net, cold cache); see notebook 05"
        },
    )
    speedups = {k: v.get("speedup", v.get("failed", v.get("skipped"))) for k, v in variants.items()}
    return {
        "peak_gflops": peak,
        "cuda": cuda_status()[1],
        "rows": rows,
        # one thread, interleaved rounds: a ratio a busy shared machine disturbs least
        "mobilenet_v2_0.25_speedup_1thread": speedups,
    }
