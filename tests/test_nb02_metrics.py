"""Notebook 02 on the tiny stub: classifier and baseline metrics in their ranges, the chance
yardstick, the paper's numbers in the table, the claims left undecided on stub data, and a
bad parameter failing at once with its name."""

from __future__ import annotations

import math

import pytest


@pytest.mark.notebook
def test_nb02(notebook_metrics):
    rec = notebook_metrics("02_squeezenet_odometry_error")
    m = rec["metrics"]
    for key in (
        "n_bins",
        "train_accuracy",
        "val_accuracy",
        "val_within_one_accuracy",
        "chance_accuracy",
        "val_rmse_rel",
        "val_pearson",
        "val_correlation_eq4",
    ):
        assert key in m, key
    assert m["chance_accuracy"] == pytest.approx(1 / m["n_bins"])
    for key in ("train_accuracy", "val_accuracy", "val_within_one_accuracy"):
        assert 0 <= m[key] <= 1
    assert m["val_within_one_accuracy"] >= m["val_accuracy"]
    assert m["val_rmse_rel"] > 0
    for name in ("rnn_imu", "cnn_lstm", "squeezenet_lstm", "svr"):
        assert {"rmse_rel", "pearson"} <= set(m[name]), name
        if m[name]["rmse_rel"] is not None:
            assert m[name]["rmse_rel"] > 0
        if m[name]["pearson"] is not None:
            assert -1 <= m[name]["pearson"] <= 1
    assert set(m["train_val_gap"]) == {"paper (no regularisation)", "regularised", "manoeuvre"}
    assert all(math.isfinite(g) for g in m["train_val_gap"].values())
    quantities = {row["quantity"] for row in rec["table"]}
    assert "SqueezeNet validation accuracy" in quantities
    paper = {row["quantity"]: row["paper"] for row in rec["table"]}
    assert paper["SqueezeNet correlation (Pearson)"] == 0.504
    claims = {c["claim"]: c for c in rec["claims"]}
    claim = claims["the deep CNN beats the classical and recurrent baselines in correlation"]
    assert claim["reproduced"] is None  # stub data proves nothing either way
    assert "SqueezeNet" in claim["evidence"]


@pytest.mark.notebook
@pytest.mark.parametrize("param,value", [("n_bins", 200), ("reduction", "resize")])
def test_nb02_bad_parameter_fails_at_once_naming_it(tmp_path, param, value):
    from conftest import execute_notebook

    with pytest.raises(pytest.fail.Exception, match=f"'{param}'") as info:
        execute_notebook("02_squeezenet_odometry_error", tmp_path, **{param: value})
    # cell 1 sets the defaults, 2 is papermill's injected parameters, 3 checks them at once
    assert "failed in cell 3:" in str(info.value)
    assert not (tmp_path / "metrics.json").exists()
