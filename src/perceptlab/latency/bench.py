"""``make bench``: the fast path on the repository's networks, each against eager fp32.

1. Training samples/s (median over interleaved steps) of DONet, MobileNetV2 0.25 and
   ResNet18 person nets, the SqueezeNet flow classifier, and VGG19 fc7 extraction, fp32
   against ``accel.resolve("auto")``, on all of torch's threads (2 on the target machine).
2. Inference at batch 20 (paper 000 Fig. 5): DONet and MobileNetV2 0.25 in Hz for eager
   fp32, the fast path (batch norm folded, channels_last, bf16 where the CPU has it) and
   ONNX Runtime, in interleaved rounds.
3. Parity on a trained DONet: task metrics of every variant against eager fp32.

Every number is a ratio against a baseline measured in the same run; the load average
at start and end is recorded, since the machine may be shared.
"""

from __future__ import annotations

import os
import tempfile

import torch

from perceptlab.latency.fastpath import parity, train_scored_donet, training_throughputs
from perceptlab.profiling.variants import compare_variants

INFERENCE_VARIANTS = ("fast_path", "onnxruntime", "bf16_autocast", "channels_last")


def inference_targets(quick: bool = False, threads: int | None = None) -> dict:
    """Hz at batch 20 of DONet and MobileNetV2 0.25 per variant, interleaved with eager."""
    from perceptlab.person.models import build_person_net

    batch, size = (4, 96) if quick else (20, 224)
    gen = torch.Generator().manual_seed(0)
    out = {}
    for name, hw in (("donet", (126, 48)), ("mobilenet_v2_0.25", (size, size))):
        torch.manual_seed(0)
        x = torch.rand(batch, 1, *hw, generator=gen)
        res = compare_variants(
            build_person_net(name),
            x,
            INFERENCE_VARIANTS,
            threads=threads,
            warmup=1 if quick else 3,
            repeats=3 if quick else 15,
        )
        out[name] = {
            v: {"hz": 1e3 / r["median_ms"], "speedup": r["speedup"]}
            if "median_ms" in r
            else {k: r[k] for k in ("failed", "skipped") if k in r}
            for v, r in res.items()
        }
        out[name]["batch"] = batch
    return out


def run(quick: bool = False) -> dict:
    """``make bench`` rows of notebook 05: training and inference throughput, fp32 against the
    fast path, with parity on a trained DONet."""
    load = [os.getloadavg()[0]]
    threads = torch.get_num_threads()
    train = training_throughputs(quick=quick, repeats=2 if quick else 5)
    infer = inference_targets(quick=quick)
    with tempfile.TemporaryDirectory() as tmp:
        model, test, thr, history, fast = train_scored_donet(
            os.path.join(tmp, "person"), epochs=1 if quick else 8
        )
        scored = parity(model, test, thr)
    load.append(os.getloadavg()[0])
    return {
        "threads": threads,
        "load_average_start_end": load,
        "training_samples_per_s": {
            k: {
                "fp32": v["fp32"].get("samples_per_s"),
                "fast": v["fast"].get("samples_per_s"),
                "speedup": v["fast"].get("speedup"),
                "mode": v["mode"],
                "note": v["note"],
                **({"failed": v["fast"]["failed"]} if "failed" in v["fast"] else {}),
            }
            for k, v in train.items()
        },
        "inference_batch20": infer,
        "parity_trained_donet": {
            "train_epochs": len(history),
            "final_train_loss": history[-1]["train_loss"],
            "fast_path": fast.describe(),
            "variants": scored,
        },
    }
