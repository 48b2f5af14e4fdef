import time

import pytest
from torch import nn

from perceptlab.profiling import stages as ps


def slow(n):
    time.sleep(0.01 * n)


def detect():
    slow(5)


def classify():
    slow(1)


def test_stage_breakdown_calls_shares_and_other():
    def frame():
        detect()
        for _ in range(3):
            classify()
        sum(range(1000))

    out = ps.stage_breakdown(frame, {"detect": detect, "classify": classify}, repeats=2)
    s = out["stages"]
    assert s["detect"]["calls"] == 1 and s["classify"]["calls"] == 3
    # 50 ms of sleep against 30 ms: a ratio of 5/3, far from noise
    assert s["detect"]["share"] > s["classify"]["share"] > 0
    assert 0 <= out["other_share"] < 0.5 and not out["nested"]
    assert sum(v["share"] for v in s.values()) + out["other_share"] == pytest.approx(1.0)
    assert out["total_s"] >= s["detect"]["seconds"] + s["classify"]["seconds"]


def test_nested_stages_are_flagged_and_unused_stage_is_zero():
    out = ps.stage_breakdown(detect, {"detect": detect, "slow": slow, "classify": classify})
    assert out["nested"]
    assert out["stages"]["classify"] == {"seconds": 0.0, "share": 0.0, "calls": 0.0}


def test_code_key_of_module_and_method():
    lin = nn.Linear(2, 2)
    assert ps.code_key(lin)[2] == "forward"
    assert ps.code_key(lin.forward) == ps.code_key(nn.Linear.forward)
    with pytest.raises(TypeError, match="code object"):
        ps.code_key(len)
    with pytest.raises(ValueError, match="repeats"):
        ps.stage_breakdown(detect, {}, repeats=0)
