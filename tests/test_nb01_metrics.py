"""Notebook 01 on profile tiny: every regressor scored, the error metrics positive, the
feature and split sizes, the paper's printed numbers in the table, and evidence for each claim."""

from __future__ import annotations

import math

from perceptlab.fidelity.classical.regressors import REGRESSORS


def test_nb01(notebook_metrics):
    rec = notebook_metrics("01_classical_baseline")
    m = rec["metrics"]
    assert rec["data"] == "stub" and rec["profile"] == "tiny"
    assert set(m["regressors"]) == set(REGRESSORS)
    assert all(v > 0 and math.isfinite(v) for v in m["regressors"].values())
    assert m["best_regressor"] == min(m["regressors"], key=m["regressors"].get)
    for key in ("test_rmse", "test_rmse_rel", "vo_ate_rmse_m"):
        assert m[key] > 0 and math.isfinite(m[key]), key
    assert m["feature_dim"] == 99
    assert m["n_train"] > 0 and m["n_test"] > 0 and m["n_train"] + m["n_test"] <= m["n_images"]
    assert m["n_images"] >= 40 and m["n_flights"] == 2
    for key in ("test_correlation_eq4", "test_pearson", "blank_view_error_rate_ratio"):
        assert key in m
    if m["test_pearson"] is not None:
        assert -1 <= m["test_pearson"] <= 1
    if m["blank_view_error_rate_ratio"] is not None:
        assert m["blank_view_error_rate_ratio"] > 0
    paper = {r["quantity"]: r["paper"] for r in rec["table"]}
    assert paper["test relative RMSE (Eq. 3), paper's label"] == 6.356
    assert paper["test correlation, Pearson r, paper's label"] == 0.0279
    assert rec["paper"]["test_pearson"] == 0.0279  # stored under the key it is compared with
    for key in ("vo_ate_rmse_m", "blank_share", "blank_view_rpe_ratio", "labels"):
        assert key in m, key
    assert {c["claim"] for c in rec["claims"]} and all("evidence" in c for c in rec["claims"])
