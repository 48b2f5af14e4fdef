"""``make bench``: VGG19 fc7 feature extraction speed on the CPU (paper 004, section 2.1).

Images/s at batch 1 and 16 for 224 x 224 inputs (the paper's size, notebook 03's full
profile) in fp32 and, on the fast path of :mod:`perceptlab.accel`, at batch 16 with its
fc7 parity against fp32; the machine's default torch thread count, median over repeats.
The weights (random here unless an ImageNet checkpoint sits in the torch cache) do not
change the speed.
"""

from __future__ import annotations

import torch

from perceptlab import accel
from perceptlab.camera_pose.features import VGG19FC7, fc7_parity, find_vgg19_weights, run_fc7
from perceptlab.profiling.timing import measure_latency

CASES = ((224, 1, "fc7_batch1"), (224, 16, "fc7_batch16"))


def run(quick: bool = False) -> dict:
    """``make bench`` rows of notebook 03: VGG19 fc7 images/s in fp32 and on the fast path, with
    its parity."""
    weights = find_vgg19_weights()
    net = VGG19FC7(weights)
    out = {
        "input": "224x224 (and 128x128 where named)",
        "threads": torch.get_num_threads(),
        "device": "cpu",
        "weights": "imagenet" if weights is not None else "random",
    }
    for size, batch, name in CASES:  # measure_latency runs under torch.inference_mode
        x = torch.randn(batch, 3, size, size)
        lat = measure_latency(lambda x=x: net(x), warmup=1, repeats=2 if quick else 5)
        out[f"{name}_images_per_s"] = round(batch * 1e3 / lat["median_ms"], 2)
        out[f"{name}_median_ms"] = round(lat["median_ms"], 1)
        out[f"{name}_repeats"] = lat["repeats"]
    fast = accel.resolve("auto", model=net)
    out["fast_path"] = fast.describe()
    if fast.precision != "fp32":
        x = torch.randn(16, 3, 224, 224)
        out["fc7_fast_parity"] = fc7_parity(net, x, fast)
        fast.prepare(net)
        lat = measure_latency(lambda: run_fc7(net, x, fast), warmup=1, repeats=2 if quick else 5)
        out[f"fc7_{fast.precision}_batch16_images_per_s"] = round(16e3 / lat["median_ms"], 2)
    return out
