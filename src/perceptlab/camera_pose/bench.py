"""``make bench``: VGG19 fc7 feature extraction speed on the CPU (paper 004, section 2.1).

Images/s at batch 1 and 16 for 224 x 224 inputs, with the machine's default torch thread
count, median over repeats; the weights (random here unless an ImageNet checkpoint sits in
the torch hub cache) do not change the speed.
"""

from __future__ import annotations

import torch

from perceptlab.profiling import measure_latency

from .features import VGG19FC7, find_vgg19_weights


def run(quick: bool = False) -> dict:
    net = VGG19FC7(find_vgg19_weights())
    out = {"input": "224x224", "threads": torch.get_num_threads(), "device": "cpu"}
    for batch in (1, 16):
        x = torch.randn(batch, 3, 224, 224)
        lat = measure_latency(lambda x=x: net(x), warmup=1, repeats=2 if quick else 5)
        out[f"fc7_batch{batch}_images_per_s"] = round(batch * 1e3 / lat["median_ms"], 2)
        out[f"fc7_batch{batch}_median_ms"] = round(lat["median_ms"], 1)
        out[f"fc7_batch{batch}_repeats"] = lat["repeats"]
    return out
