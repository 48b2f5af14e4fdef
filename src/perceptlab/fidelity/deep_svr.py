"""Notebook 01's SVR baseline (paper 003, section 3.2) on notebook 02's rows and splits.

An adapter, not a second implementation: the features are
:func:`perceptlab.fidelity.features.image_features` (LBP + BRISK + Harris) and the model
:func:`perceptlab.fidelity.regressors.make_regressor` ("svm_gaussian", MATLAB's ``fitrsvm``
defaults). Features are cached per sequence next to the flow cache. The SVR is trained on
the training rows of the same :class:`DeepDataset` and scored on the same validation and
test rows as the deep models, on the same label (the error-norm rate), and also on the
label the paper's SVR used (the mean of the per-axis rates).
"""

from __future__ import annotations

import hashlib
import json
from pathlib import Path

import cv2
import numpy as np

from perceptlab.fidelity.deep_baselines import BaselineResult
from perceptlab.fidelity.deep_dataset import DeepDataset
from perceptlab.fidelity.deep_eval import regression_scores
from perceptlab.fidelity.features import image_features
from perceptlab.fidelity.regressors import make_regressor
from perceptlab.io import atomic_path, write_json

__all__ = ["svr_features", "run_svr"]


def svr_features(ds: DeepDataset, cache_root, progress: bool = False) -> np.ndarray:
    """(N, D) classical features of every row's image, cached in
    ``cache_root/<sequence>/features.npz`` (keyed by the image names and sizes)."""
    from tqdm.auto import tqdm

    blocks = []
    for s, name in enumerate(ds.names):
        rows = np.flatnonzero(ds.seq == s)
        files = [ds.rgb_files[i] for i in rows]
        key = {"version": 1, "sha1": hashlib.sha1("".join(
            f"{f.name}:{f.stat().st_size}\n" for f in files).encode()).hexdigest()}
        folder = Path(cache_root) / name
        npz, cfg = folder / "features.npz", folder / "features.json"
        if npz.exists() and cfg.exists() and json.loads(cfg.read_text()) == key:
            with np.load(npz) as z:
                blocks.append((rows, z["features"]))
            continue
        feats = []
        for f in tqdm(files, desc=f"features {name}", disable=not progress, leave=False):
            img = cv2.imread(str(f), cv2.IMREAD_COLOR)
            if img is None:
                raise ValueError(f"cannot read image {f}")
            feats.append(image_features(cv2.cvtColor(img, cv2.COLOR_BGR2RGB)))
        feats = np.asarray(feats, dtype=np.float64)
        with atomic_path(npz) as tmp:
            np.savez(tmp, features=feats)
        write_json(cfg, key)
        blocks.append((rows, feats))
    out = np.zeros((len(ds), blocks[0][1].shape[1]))
    for rows, feats in blocks:
        out[rows] = feats
    return out


def run_svr(ds: DeepDataset, splits: dict, features: np.ndarray, seed: int = 0,
            label: str = "rate") -> BaselineResult:
    """Gaussian-kernel SVR on the training rows; predictions and scores on val and test.

    ``label``: "rate" (the error-norm rate every model here predicts) or "rate_mean_axes"
    (the mean per-axis rate, the paper's SVR label).
    """
    if label not in ("rate", "rate_mean_axes"):
        raise ValueError(f"parameter 'label' must be 'rate' or 'rate_mean_axes', got {label!r}")
    y = getattr(ds, label)
    tr = splits["train"]
    model = make_regressor("svm_gaussian", y[tr], seed).fit(features[tr], y[tr])
    pred = {s: model.predict(features[splits[s]]) for s in ("val", "test")}
    scores = {s: regression_scores(y[splits[s]], pred[s]) for s in pred}
    return BaselineResult(f"svr_{label}", pred, {s: splits[s] for s in pred}, scores)
