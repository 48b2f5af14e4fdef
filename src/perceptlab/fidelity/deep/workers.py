"""Worker-process jobs for notebook 02's per-flight caches (flow inputs, classical features).

They live in a module that imports only OpenCV, scikit-image and NumPy, because a spawned
worker imports the module of the function it runs: a job defined next to the torch models
would spend longer importing torch than computing a short flight.
"""

from __future__ import annotations

import numpy as np

from perceptlab.fidelity.deep.flow import sequence_inputs
from perceptlab.fidelity.feature_memo import image_features_of

__all__ = ["inputs_job", "features_job"]


def inputs_job(args) -> dict[str, np.ndarray]:
    """``(files, cache_dir, size)`` -> :func:`perceptlab.fidelity.deep.flow.sequence_inputs`."""
    files, cache_dir, size = args
    return sequence_inputs(files, cache_dir, size=size)


def features_job(args) -> np.ndarray:
    """``(files, memo, progress, desc)`` -> LBP + BRISK + Harris features (M, D) of the
    image files, through the per-image memo ``memo`` that notebook 01 shares."""
    files, memo, progress, desc = args
    return image_features_of(files, memo, progress=progress, desc=desc)
