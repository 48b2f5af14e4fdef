"""End-to-end records (paper 002, section 5.5, Figure 5.9), training and determinism."""

import json

import numpy as np
import pytest
import torch

from perceptlab.pedestrians import ACTIONS, build_frame, build_models, run_pipeline
from perceptlab.pedestrians.actions import (
    clip_tensors,
    normalize_skeleton,
    scene_accuracies,
    train_action_model,
)
from perceptlab.pedestrians.clips import Clip
from perceptlab.pedestrians.stgcn import STGCN
from perceptlab.pedestrians.twin import simulate

pytestmark = pytest.mark.usefixtures("one_torch_thread")


@pytest.fixture(scope="module")
def models():
    return build_models(tiny=True, seed=0)


def test_records_have_id_action_head_and_distances(models):
    fk, ids, cap = build_frame(4, seed=3)
    recs = run_pipeline(fk, models, ids=[10, 11, 12, 13])
    assert [r["id"] for r in recs] == [10, 11, 12, 13]
    json.dumps(recs)  # JSON-ready
    for r in recs:
        assert r["action"] in ACTIONS and 0 < r["action_score"] <= 1
        assert sorted(d["to"] for d in r["distances"]) == sorted({10, 11, 12, 13} - {r["id"]})
        for d in r["distances"]:  # Figure 5.9's sentence quotes the image-plane distance
            plane = "unknown" if d["image_plane_m"] is None else f"{d['image_plane_m']:.2f}m"
            assert (
                d["text"] == f"Distance between Person ID {r['id']} and Person {d['to']} is {plane}"
            )
            assert d["metric_m"] is None or d["metric_m"] > 0
        assert r["head_direction"] is None or {"yaw_deg", "pitch_deg", "roll_deg"} <= set(
            r["head_direction"]
        )


def test_batched_equals_one_by_one_and_holistic_gives_one_label(models):
    fk, ids, _ = build_frame(5, seed=4)
    a = run_pipeline(fk, models, batched=True)
    b = run_pipeline(fk, models, batched=False)
    assert [r["action"] for r in a] == [r["action"] for r in b]
    np.testing.assert_allclose(
        [r["action_score"] for r in a], [r["action_score"] for r in b], atol=2e-3
    )
    h = run_pipeline(fk, models, holistic=True)
    assert len({r["action"] for r in h}) == 1


def test_empty_and_single_frames(models):
    assert run_pipeline(np.zeros((0, 20, 18, 3)), models) == []
    fk, _, _ = build_frame(1, seed=5)
    (rec,) = run_pipeline(fk, models)
    assert rec["distances"] == []
    blank = run_pipeline(np.zeros((2, 20, 18, 3)), models)  # nobody detected at all
    assert blank[0]["head_direction"] is None and blank[0]["distances"][0]["metric_m"] is None
    with pytest.raises(ValueError, match=r"\(P, T, 18, 3\)"):
        run_pipeline(np.zeros((2, 18, 3)), models)


def test_normalisation_is_invariant_to_image_position_and_scale():
    kp = simulate(["walking"], np.random.default_rng(0), 8).keypoints[:, 0]
    moved = kp.copy()
    seen = kp[..., 2] > 0
    moved[..., :2] = np.where(seen[..., None], 2.0 * kp[..., :2] + 37.0, 0.0)
    np.testing.assert_allclose(normalize_skeleton(moved), normalize_skeleton(kp), atol=1e-5)


def _clips(seed, n=2):
    rng = np.random.default_rng(seed)
    out = []
    for i, a in enumerate(ACTIONS * n):
        cap = simulate([a], rng, 12)
        out.append(
            Clip(f"c{i}", "train", cap.keypoints, cap.person_ids, cap.actions, cap.image_size)
        )
    return out


def test_training_is_deterministic_and_resumes(tmp_path):
    train, val = clip_tensors(_clips(0), ACTIONS), clip_tensors(_clips(1, 1), ACTIONS)

    def small():
        torch.manual_seed(0)  # the same seed gives the same initial weights
        return STGCN(6, channels=(8, 8), strides=(1, 2))

    runs = [
        train_action_model(
            small(), train, val, epochs=2, progress=False, checkpoint_dir=tmp_path / f"r{i}"
        )
        for i in range(2)
    ]
    h0, h1 = ([{k: v for k, v in e.items() if k != "seconds"} for e in r.history] for r in runs)
    assert h0 == h1
    again = train_action_model(
        small(), train, val, epochs=2, progress=False, checkpoint_dir=tmp_path / "r0"
    )
    assert again.resumed_from == 1
    scene = [
        Clip(
            "s",
            "scene",
            np.concatenate([c.keypoints for c in _clips(2, 1)[:3]], 1),
            [0, 1, 2],
            list(ACTIONS[:3]),
            (640, 480),
        )
    ]
    acc = scene_accuracies(runs[0].model, scene, ACTIONS)
    assert acc["n_pedestrians"] == 3 and len(set(acc["holistic_pred"])) == 1
