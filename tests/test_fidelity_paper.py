"""Paper 003's claim functions: known answers for reproduced, not reproduced, not testable."""

from __future__ import annotations

import math

from perceptlab.fidelity import paper as P


def test_seed_spread_and_verdict_rules():
    assert P.seed_spread([0.3, 0.5, 0.4]) == 0.5 - 0.3
    assert P.seed_spread([0.2]) == 0.0
    assert math.isnan(P.seed_spread([float("nan"), None]))
    v = P.verdict("c", True, 0.05, 0.1, "e")
    assert v["reproduced"] is None and "within the seed spread" in v["verdict"]
    v = P.verdict("c", False, -0.3, 0.1, "e")
    assert v["reproduced"] is False and v["verdict"] == "not reproduced"
    assert P.verdict("c", True, 0.3, 0.1, "e", why="stub data")["verdict"].endswith("stub data")


def test_cnn_beats_baselines_needs_both_splits_and_the_spread():
    base = {"svr": {"val": 0.1, "test": 0.2}, "rnn_imu": {"val": 0.25, "test": 0.05}}
    ok = P.claim_cnn_beats_baselines({"val": 0.5, "test": 0.45}, base, spread=0.05)
    assert ok["reproduced"] is True and abs(ok["margin"] - 0.25) < 1e-12  # min(0.25, 0.25)
    # better on validation, worse on test: not reproduced
    no = P.claim_cnn_beats_baselines({"val": 0.5, "test": 0.1}, base, spread=0.02)
    assert no["reproduced"] is False and abs(no["margin"] + 0.1) < 1e-12
    # a margin inside the seed spread is not evidence either way
    tie = P.claim_cnn_beats_baselines({"val": 0.3, "test": 0.3}, base, spread=0.1)
    assert tie["reproduced"] is None and "seed spread" in tie["verdict"]
    # beating baselines that are all negative with a negative r does not clear the yardstick
    neg = {"svr": {"val": -0.4, "test": -0.5}}
    yard = P.claim_cnn_beats_baselines({"val": -0.1, "test": -0.2}, neg, spread=0.01)
    assert yard["reproduced"] is None and "yardstick" in yard["verdict"]
    stub = P.claim_cnn_beats_baselines({"val": 0.5, "test": 0.45}, base, 0.0, testable=False)
    assert stub["reproduced"] is None


def test_overfitting_and_weak_baseline_and_svm_best():
    o = P.claim_cnn_overfits(0.51, 0.09, regularised_gap=0.1)
    assert o["reproduced"] is True and abs(o["margin"] - 0.32) < 1e-12
    assert P.claim_cnn_overfits(0.20, 0.18)["reproduced"] is False
    w = P.claim_baseline_weak({"val": 1.4, "test": 6.3}, {"val": 0.0, "test": 0.03})
    assert w["reproduced"] is True and abs(w["margin"] - 0.4) < 1e-12
    assert (
        P.claim_baseline_weak({"val": 0.9, "test": 1.2}, {"val": 0.3, "test": 0.2})["reproduced"]
        is False
    )
    s = P.claim_svm_best({"svm_gaussian": 0.10, "svm_linear": 0.12, "tree": 0.13})
    assert s["reproduced"] is True and abs(s["margin"] - 0.03) < 1e-12
    assert P.claim_svm_best({"svm_gaussian": 0.14, "tree": 0.13})["reproduced"] is False
    assert P.claim_svm_best({"tree": 0.13})["reproduced"] is None


def test_blank_views_drift_needs_every_flight():
    d = P.claim_blank_views_drift(0.3, 0.1, per_flight_ratios=[2.5, 3.1, 4.0])
    assert d["reproduced"] is True and abs(d["margin"] - 2.0) < 1e-9
    one_flight_against = P.claim_blank_views_drift(0.3, 0.1, per_flight_ratios=[2.5, 0.8])
    assert one_flight_against["reproduced"] is False
    assert P.claim_blank_views_drift(0.3, float("nan"))["reproduced"] is None
