"""One seed for Python, numpy and torch: same seed, same metrics."""

from __future__ import annotations

import os
import random

import numpy as np


def seed_everything(seed: int, deterministic: bool = True) -> np.random.Generator:
    """Seed ``random``, numpy's legacy global state and torch; return a fresh Generator.

    With ``deterministic`` torch is asked for deterministic kernels (``warn_only`` so
    an operator without a deterministic version still runs) and cuDNN autotuning is
    switched off, because autotuning picks kernels by timing and timing is not repeatable.
    """
    if not isinstance(seed, int | np.integer) or seed < 0:
        raise ValueError(f"seed must be a non-negative integer, got {seed!r}")
    seed = int(seed)
    random.seed(seed)
    np.random.seed(seed % 2**32)
    os.environ.setdefault("CUBLAS_WORKSPACE_CONFIG", ":4096:8")
    try:
        import torch
    except ImportError:  # the renderer and loaders work without torch
        return np.random.default_rng(seed)
    torch.manual_seed(seed)
    if deterministic:
        torch.use_deterministic_algorithms(True, warn_only=True)
        torch.backends.cudnn.benchmark = False
        torch.backends.cudnn.deterministic = True
    return np.random.default_rng(seed)


def resolve_device(device: str) -> str:
    """Map the notebook parameter ``device`` ("auto" | "cpu" | "cuda") to a torch device string."""
    allowed = ("auto", "cpu", "cuda")
    if device not in allowed:
        raise ValueError(f"parameter 'device' must be one of {allowed}, got {device!r}")
    import torch

    if device == "auto":
        return "cuda" if torch.cuda.is_available() else "cpu"
    if device == "cuda" and not torch.cuda.is_available():
        raise ValueError("parameter 'device' is 'cuda' but torch sees no CUDA device")
    return device
