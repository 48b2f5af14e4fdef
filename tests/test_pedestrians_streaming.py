"""Streaming action decisions: ST-GCN every k frames, staggered, batched, held."""

import numpy as np
import pytest

from perceptlab.pedestrians import ACTIONS, build_frame, build_models, run_pipeline
from perceptlab.pedestrians.clips import Clip
from perceptlab.pedestrians.pipeline import StreamingActions, stream_accuracy

pytestmark = pytest.mark.usefixtures("one_torch_thread")


@pytest.fixture(scope="module")
def models():
    return build_models(tiny=True, seed=0)


def test_every_one_is_the_per_frame_classifier(models):
    fk, ids, _ = build_frame(3, seed=1)
    stream = StreamingActions(models, every=1)
    got = run_pipeline(fk, models, ids=ids, stream=stream)
    want = run_pipeline(fk, models, ids=ids, batched=True)
    assert [r["action_score"] for r in got] == [r["action_score"] for r in want]
    assert stream.classified == 3


def test_refreshes_are_staggered_and_held(models):
    fk, _, _ = build_frame(4, seed=2)
    ids = [0, 1, 2, 3]
    stream = StreamingActions(models, every=4)
    first = stream.step(fk, ids)  # everyone is new: all four classified
    assert stream.classified == 4
    per_frame = []
    for _ in range(8):
        before = stream.classified
        probs = stream.step(fk[:, ::-1].copy(), ids)  # another window: refreshed rows change
        per_frame.append(stream.classified - before)
    assert per_frame == [1] * 8  # one pedestrian per frame, in turn
    assert not np.allclose(probs, first)
    # a new pedestrian is classified at once; a gone one is forgotten
    stream.step(fk[:2], [0, 9])
    assert set(stream.held) == {0, 9}
    with pytest.raises(ValueError, match="every"):
        StreamingActions(models, every=0)


def test_stream_accuracy_counts_decisions_and_work(models):
    T = 14
    fk, ids, _ = build_frame(2, seed=4, n_frames=T)
    clip = Clip("c", "scene", np.moveaxis(fk, 0, 1), ids, [ACTIONS[0], None], (640, 480))
    window = 10
    full = stream_accuracy(models.action_model, [clip], ACTIONS, window, every=1)
    held = stream_accuracy(models.action_model, [clip], ACTIONS, window, every=5)
    assert full["decisions"] == held["decisions"] == T - window + 1
    assert full["classified"] == T - window + 1 and held["classified"] < full["classified"]
    assert 0.0 <= held["accuracy"] <= 1.0
    with pytest.raises(ValueError, match="at least"):
        stream_accuracy(models.action_model, [clip], ACTIONS, window=T + 1, every=1)


def test_budget_refreshes_the_oldest_decisions_round_robin(models):
    fk, _, _ = build_frame(5, seed=5)
    ids = [3, 8, 1, 6, 2]
    stream = StreamingActions(models, budget=2)
    stream.step(fk, ids)
    assert stream.classified == 5  # all new
    refreshed = []
    for _ in range(5):
        before = dict(stream.age)
        stream.step(fk, ids)
        refreshed.append(sorted(i for i in ids if stream.age[i] == 0))
        assert stream.classified - sum(len(r) for r in refreshed) == 5
        # the refreshed ones were the oldest
        assert min(before[i] for i in refreshed[-1]) >= max(
            before[i] for i in ids if i not in refreshed[-1]
        )
    assert all(len(r) == 2 for r in refreshed)
    assert max(stream.age.values()) <= 3  # ceil(5 / 2)
    with pytest.raises(ValueError, match="budget"):
        StreamingActions(models, budget=0)
