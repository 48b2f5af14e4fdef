"""Notebook 01's SVR baseline (paper 003, section 3.2) on notebook 02's rows and splits.

An adapter, not a second implementation: the features are
:func:`perceptlab.fidelity.features.image_features` (LBP + BRISK + Harris) and the model
:func:`perceptlab.fidelity.classical.regressors.make_regressor` ("svm_gaussian",
MATLAB's ``fitrsvm`` defaults). Features are memoised per image next to the flow cache,
in the memo notebook 01 fills too. The SVR is trained on the training rows of the same
:class:`DeepDataset` and scored on the same validation and test rows as the deep models,
on the same label (the error-norm rate), and also on the label the paper's SVR used (the
mean of the per-axis rates).
"""

from __future__ import annotations

import numpy as np

from perceptlab.fidelity.classical.regressors import make_regressor
from perceptlab.fidelity.deep.baselines import BaselineResult
from perceptlab.fidelity.deep.dataset import DeepDataset
from perceptlab.fidelity.deep.evaluation import regression_scores
from perceptlab.fidelity.deep.workers import features_job
from perceptlab.fidelity.feature_memo import memo_covers, memo_path

__all__ = ["svr_features", "run_svr"]


def svr_features(
    ds: DeepDataset, cache_root, progress: bool = False, processes: int = 1
) -> np.ndarray:
    """(N, D) classical features of every row's image, through the per-image memo
    ``cache_root/<sequence>/image_features.npz`` that notebook 01 fills too; sequences
    with images missing from their memo are computed ``processes`` at a time."""
    blocks, todo = {}, []
    for s, name in enumerate(ds.names):
        rows = np.flatnonzero(ds.seq == s)
        files = [str(ds.rgb_files[i]) for i in rows]
        memo = memo_path(cache_root, name)
        job = (files, str(memo), progress, f"features {name}")
        if processes > 1 and not memo_covers(files, memo):
            todo.append((s, rows, job))
        else:
            blocks[s] = (rows, features_job(job))
    if len(todo) == 1:
        s, rows, job = todo.pop()
        blocks[s] = (rows, features_job(job))
    if todo:
        import multiprocessing as mp

        from tqdm.auto import tqdm

        jobs = [(*job[:2], False, "") for _, _, job in todo]
        with mp.get_context("spawn").Pool(min(processes, len(jobs))) as pool:
            done = tqdm(
                pool.imap(features_job, jobs),
                total=len(jobs),
                disable=not progress,
                desc=f"features ({len(jobs)} sequences, {processes} processes)",
            )
            for (s, rows, _), feats in zip(todo, done):
                blocks[s] = (rows, feats)
    out = np.zeros((len(ds), blocks[0][1].shape[1]))
    for rows, feats in blocks.values():
        out[rows] = feats
    return out


def run_svr(
    ds: DeepDataset, splits: dict, features: np.ndarray, seed: int = 0, label: str = "rate"
) -> BaselineResult:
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
