"""Notebook 06 on the stub: the metrics.json keys of issue 7 and sane ranges."""

import math

import pytest

NB = "06_warehouse_localization_free_space"
LOC_KEYS = {"mae", "max_ae", "mae_0_3m", "max_ae_0_3m", "mae_3m_plus", "max_ae_3m_plus", "r2",
            "slope", "offset"}  # fmt: skip
TABLE3 = {"equal", "dwa", "gls", "rlw", "uncertainty", "gradnorm", "cagrad", "graddrop",
          "gradvac", "pcgrad"}  # fmt: skip


@pytest.mark.notebook
def test_nb06(notebook_metrics):
    rec = notebook_metrics(NB)
    m = rec["metrics"]
    for model in ("monoloco", "ours"):
        assert LOC_KEYS <= set(m["localization"][model])
        assert m["localization"][model]["mae"] >= 0
        assert m["localization"][model]["max_ae"] >= m["localization"][model]["mae"]
    fs = m["free_space"]
    assert {"miou", "obstacle_recall", "min_iou", "max_iou"} <= set(fs)
    assert 0 <= fs["min_iou"] <= fs["max_iou"] <= 1 and 0 <= fs["miou"] <= 1
    assert 0 <= fs["obstacle_recall"] <= 1
    assert set(m["balancing"]) == TABLE3
    for row in m["balancing"].values():
        assert {"mae", "max_ae", "miou", "obstacle_recall", "delta_mtl"} <= set(row)
        assert 0 <= row["miou"] <= 1 and math.isfinite(row["delta_mtl"])
    c = m["cost"]
    assert {
        "params_single_sum",
        "params_multi",
        "latency_single_sum_ms",
        "latency_multi_ms",
    } <= set(c)
    assert c["params_multi"] < c["params_single_sum"]  # the shared backbone is counted once
    assert m["data"]["validated_depth_agreement"] == 1.0  # annotations match the depth maps
    assert m["data"]["person_attention_gap_m"] < 1e-4 < m["data"]["batch_attention_gap_m"]
    assert {c["claim"] for c in rec["claims"]}
