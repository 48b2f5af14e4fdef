"""Worker-process jobs for notebook 02's per-flight caches (flow inputs, classical features).

They live in a module that imports only OpenCV, scikit-image and NumPy, because a spawned
worker imports the module of the function it runs: a job defined next to the torch models
would spend longer importing torch than computing a short flight.
"""

from __future__ import annotations

import hashlib
from pathlib import Path

import cv2
import numpy as np

from perceptlab.fidelity.features import image_features
from perceptlab.fidelity.flow import sequence_inputs
from perceptlab.io import atomic_path, write_json

__all__ = ["inputs_job", "features_key", "features_job"]


def inputs_job(args) -> dict[str, np.ndarray]:
    """``(files, cache_dir, size)`` -> :func:`perceptlab.fidelity.flow.sequence_inputs`."""
    files, cache_dir, size = args
    return sequence_inputs(files, cache_dir, size=size)


def features_key(files) -> dict:
    """Cache key of a flight's classical features: the image names and sizes."""
    return {"version": 1, "sha1": hashlib.sha1("".join(
        f"{Path(f).name}:{Path(f).stat().st_size}\n" for f in files).encode()).hexdigest()}


def features_job(args) -> np.ndarray:
    """``(files, folder, progress, desc)`` -> LBP + BRISK + Harris features (M, D) of the
    image files, also written to ``folder/features.npz`` and ``features.json``."""
    files, folder, progress, desc = args
    from tqdm.auto import tqdm

    feats = []
    for f in tqdm(files, desc=desc, disable=not progress, leave=False):
        img = cv2.imread(str(f), cv2.IMREAD_COLOR)
        if img is None:
            raise ValueError(f"cannot read image {f}")
        feats.append(image_features(cv2.cvtColor(img, cv2.COLOR_BGR2RGB)))
    feats = np.asarray(feats, dtype=np.float64)
    folder = Path(folder)
    with atomic_path(folder / "features.npz") as tmp:
        np.savez(tmp, features=feats)
    write_json(folder / "features.json", features_key(files))
    return feats
