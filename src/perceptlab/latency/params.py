"""Notebook 05's knobs, declared once (name, per-profile default, range, help)."""

from __future__ import annotations

from perceptlab.notebook import Param, Params

# the eight backbones of paper 000 Fig. 5, in the paper's order
FIG5 = (
    "donet",
    "mobilenet_v2_0.25",
    "mobilenet_v2_1.0",
    "efficientnet_b0",
    "resnet18",
    "resnet34",
    "resnet50",
    "resnext50",
)
TWO = {"tiny": ["donet"], "full": ["donet", "mobilenet_v2_0.25"]}

DECLARED = Params(
    Param("backbones", {"tiny": ["donet", "mobilenet_v2_0.25"], "full": list(FIG5)},
          kind="list", choices=FIG5, help="person-net backbones of section 2 (Fig. 5)"),
    Param("batch", {"tiny": 4, "full": 20}, kind="int", lo=1, hi=1024,
          help="patches per forward pass (paper 000: 20 candidates per frame)"),
    Param("image_size", {"tiny": 64, "full": 224}, kind="int", lo=32, hi=1024,
          help="side of the torchvision backbones' input (paper: 224); DONet is 126x48"),
    Param("warmup", {"tiny": 1, "full": 2}, kind="int", lo=0, hi=100,
          help="untimed calls before timing"),
    Param("repeats", {"tiny": 2, "full": 5}, kind="int", lo=1, hi=1000,
          help="timed calls per measurement (at most, see row_budget_s)"),
    Param("row_budget_s", {"tiny": 0.2, "full": 1.5}, kind="float", lo=0, hi=600,
          help="seconds of timing per (network, threads) row in section 2"),
    Param("ratio_threads", 1, kind="int", lo=1, hi=1024,
          help="CPU threads for sections 3-6 (1: steadiest on a shared machine)"),
    Param("single_task_backbones", TWO, kind="list", choices=FIG5,
          help="backbones timed as three single-task networks too"),
    Param("optimise_backbones", TWO, kind="list", choices=FIG5,
          help="person nets that get the optimisation variants"),
    Param("compile_models", {"tiny": [], "full": ["donet", "stgcn"]}, kind="list",
          choices=(*FIG5, "stgcn"), help="which of them (and 'stgcn') try torch.compile"),
    Param("train_epochs", {"tiny": 1, "full": 8}, kind="int", lo=1, hi=500,
          help="epochs of the DONet trained (on the fast path) to score the variants"),
    Param("stgcn_epochs", {"tiny": 2, "full": 12}, kind="int", lo=1, hi=500,
          help="epochs of the small-stack ST-GCN trained to score the variants"),
    Param("max_train", {"tiny": 0, "full": 2000}, kind="int", lo=0, hi=10**7,
          help="cap on the ST-GCN's training samples (0: all)"),
    Param("warehouse_width", 160, kind="int", lo=32, hi=1280,
          help="input width of the paper 001 networks (height 3/4)"),
    Param("warehouse_people", 2, kind="int", lo=1, hi=100,
          help="person boxes per frame for their keypoint head"),
    Param("people_counts", [1, 5, 9], kind="list", item="int", lo=1, hi=100,
          help="pedestrians per frame (paper 002, Figs. 5.2 and 5.8)"),
    Param("fps_repeats", {"tiny": 2, "full": 30}, kind="int", lo=1, hi=10000,
          help="timed frames per people count of the FPS sweeps (the counts interleaved)"),
    Param("stage_repeats", {"tiny": 2, "full": 10}, kind="int", lo=1, hi=1000,
          help="cProfile runs of the largest pedestrian frame"),
    Param("stream_budget", 1, kind="int", lo=1, hi=100,
          help="streaming ST-GCN: pedestrians re-classified per frame (oldest first)"),
    Param("stream_clips", {"tiny": 2, "full": 10}, kind="int", lo=1, hi=1000,
          help="five-pedestrian twin clips (twice the training window) of the streaming check"),
)  # fmt: skip
