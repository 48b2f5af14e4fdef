"""Notebook 04 on the tiny stubs: the metrics.json keys the issue asks for."""

from __future__ import annotations

import math

KEYS = ("orientation_mae_deg", "posture_bacc", "person_f1")


def test_nb04(notebook_metrics):
    rec = notebook_metrics("04_multitask_person_net")
    m = rec["metrics"]
    for part in ("single_task", "triple_task"):
        assert m[part], part
        for backbone, r in m[part].items():
            assert set(KEYS) <= set(r), (part, backbone)
            assert 0 <= r["orientation_mae_deg"] <= 180
            assert 0 <= r["posture_bacc"] <= 1 and 0 <= r["person_f1"] <= 1
    assert m["dual_task_grid"] and all({"orientation_mae_deg", "posture_bacc"} <= set(v)
                                       for v in m["dual_task_grid"].values())
    assert {"dwa", "uncertainty", "gradnorm"} <= set(m["weighting"])
    assert {"rank_sum", "best_person", "best_posture", "best_orientation"} <= set(
        m["best_epoch_rule"])
    assert 0 <= m["proposal_recall"] <= 1 and math.isfinite(m["proposal_recall"])
    assert m["detection"] and all(0 <= v["miss_rate_at_1_fppf"] <= 1
                                  for v in m["detection"].values())
    claims = {c["claim"] for c in rec["claims"]}
    assert any("person classification" in c for c in claims)
    assert any("posture classification" in c for c in claims)
    assert any("orientation" in c for c in claims)
    assert any(r["quantity"].startswith("Table I") for r in rec["table"])
