"""The pose tracker (global assignment on keypoint similarity) and its identity metrics."""

import numpy as np
import pytest

from perceptlab.pedestrians.tracking import (
    PoseTracker,
    evaluate_tracking,
    identity_metrics,
    keypoint_similarity,
    track_frames,
)
from perceptlab.pedestrians.twin import crossing_scene


def _skeleton(cx, cy, h=100.0):
    rng = np.random.default_rng(int(cx * 7 + cy))
    kp = np.zeros((18, 3))
    kp[:, 0] = cx + rng.uniform(-0.2, 0.2, 18) * h
    kp[:, 1] = cy + np.linspace(-0.5, 0.5, 18) * h
    kp[:, 2] = 0.8
    return kp


def test_keypoint_similarity_is_one_for_equal_and_falls_with_distance():
    a = _skeleton(100, 100)
    area = 40.0 * 100.0
    assert keypoint_similarity(a, a, area) == pytest.approx(1.0)
    near = keypoint_similarity(a, a + [3.0, 0, 0], area)
    far = keypoint_similarity(a, a + [30.0, 0, 0], area)
    assert 1.0 > near > far > 0.0
    b = a.copy()
    b[:, 2] = 0.0
    assert keypoint_similarity(a, b, area) == 0.0  # no joint seen in both


def test_identity_metrics_known_answers():
    truth = [[0, 1], [0, 1], [0, 1], [0, 1]]
    assert identity_metrics(truth, [[5, 6]] * 4) == {
        "id_switches": 0,
        "idf1": 1.0,
        "n_detections": 8,
        "n_true_ids": 2,
        "n_pred_ids": 2,
    }
    # the two tracks swap after frame 1: two switches, each true id matched half the time
    m = identity_metrics(truth, [[5, 6], [5, 6], [6, 5], [6, 5]])
    assert m["id_switches"] == 2 and m["idf1"] == pytest.approx(0.5)
    # a track broken in two: one switch, IDF1 = (4 + 2) / 8
    m = identity_metrics(truth, [[5, 6], [5, 6], [5, 7], [5, 7]])
    assert m["id_switches"] == 1 and m["idf1"] == pytest.approx(6 / 8)
    with pytest.raises(ValueError, match="frame 0"):
        identity_metrics([[0]], [[0, 1]])


def test_tracker_follows_people_listed_in_any_order_and_over_missed_frames():
    frames, truth = [], []
    rng = np.random.default_rng(0)
    for t in range(12):
        people = [(0, _skeleton(100 + 8 * t, 200)), (1, _skeleton(400 - 8 * t, 210))]
        if t in (4, 5):  # person 0 missed for two frames
            people = people[1:]
        order = rng.permutation(len(people))
        frames.append(np.stack([people[i][1] for i in order]))
        truth.append([people[i][0] for i in order])
    m = identity_metrics(truth, track_frames(frames, max_missed=3))
    assert m["id_switches"] == 0 and m["idf1"] == 1.0 and m["n_pred_ids"] == 2
    # without memory for missed frames the hidden person comes back as somebody new
    m0 = identity_metrics(truth, track_frames(frames, max_missed=0))
    assert m0["n_pred_ids"] == 3 and m0["idf1"] < 1.0


def test_tracker_parameters_are_checked():
    with pytest.raises(ValueError, match="max_missed"):
        PoseTracker(max_missed=-1)
    with pytest.raises(ValueError, match="min_similarity"):
        PoseTracker(min_similarity=1.0)
    assert PoseTracker().update(np.zeros((0, 18, 3))) == []


def test_tracker_beats_the_greedy_linker_on_crossing_twins():
    rng = np.random.default_rng(2)
    clips = [crossing_scene(rng, 16, n_people=2 + k % 2).keypoints for k in range(4)]
    r = evaluate_tracking(clips, seed=0, miss_prob=0.1)
    assert r["tracker"]["n_detections"] == r["greedy"]["n_detections"] > 0
    assert r["tracker"]["idf1"] > r["greedy"]["idf1"]
    assert r["tracker"]["id_switches"] < r["greedy"]["id_switches"]
    assert len(r["per_clip"]) == 4
    assert evaluate_tracking(clips, seed=0, miss_prob=0.1) == r  # same seed, same numbers
