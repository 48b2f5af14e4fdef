"""Localization of paper 001 (sections 3.1.1, 3.4): inputs, loss, transformer, metrics."""

import numpy as np
import pytest
import torch

from perceptlab.sim import PinholeCamera
from perceptlab.warehouse.localization import (
    COCO_FLIP,
    KeypointRefiner,
    MonoLocoBaseline,
    group_folds,
    laplacian_loss,
    localization_metrics,
    mirror,
    monoloco_inputs,
    out_of_fold,
    person_points,
    predict,
    refinement_tokens,
    top_down_location,
    train_regressor,
)

CAM = PinholeCamera.from_intrinsics(600, 600, 319, 248, 640, 480)


pytestmark = pytest.mark.usefixtures("one_torch_thread")


def _person(u0=300.0, v0=200.0, conf=0.9, depth=0.0):
    kp = np.zeros((17, 4))
    kp[:, 0] = u0 + np.arange(17)
    kp[:, 1] = v0 + 2 * np.arange(17)
    kp[:, 2] = conf
    kp[:, 3] = depth
    return kp


def test_monoloco_inputs_normalised_centred_and_low_confidence_zeroed():
    kp = _person()
    kp[3, 2] = 0.2  # exactly 20 %: does not count
    box = np.array([[300.0, 200.0, 340.0, 260.0]])
    x = monoloco_inputs(kp[None], box, CAM).reshape(17, 2)
    assert x.shape == (17, 2)
    assert x[0, 0] == pytest.approx((300 - 320) / 600) and x[0, 1] == pytest.approx(
        (200 - 230) / 600
    )
    np.testing.assert_array_equal(x[3], [0, 0])
    with pytest.raises(ValueError, match="17"):
        monoloco_inputs(np.zeros((1, 16, 3)), box, CAM)


def test_laplacian_loss_known_value_and_minimum_at_truth():
    pred = torch.tensor([[4.0, np.log(0.5)]])
    target = torch.tensor([5.0])
    expect = abs(1 - 4 / 5) / 0.5 + np.log(0.5)
    assert laplacian_loss(pred, target).item() == pytest.approx(expect, rel=1e-6)
    mus = torch.linspace(3, 7, 41)
    losses = [laplacian_loss(torch.stack([m, torch.tensor(0.0)])[None], target) for m in mus]
    assert mus[int(np.argmin(losses))].item() == pytest.approx(5.0)


def test_tokens_fill_missing_depth_with_baseline_distance():
    kp = _person(u0=319, v0=248, depth=0.0)
    kp[0, 3] = 3.0  # one measured keypoint, on the optical axis: range = depth
    kp[1, 3] = 3.0
    kp[1, 2] = 0.1  # measured but not confident: ignored
    tok = refinement_tokens(kp[None], np.array([[300.0, 200, 340, 300]]), CAM, np.array([7.0]))
    assert tok.shape == (1, 17, 3)
    assert tok[0, 0, 2] == pytest.approx(0.3)
    np.testing.assert_allclose(tok[0, 1:, 2], 0.7)


def test_per_person_attention_ignores_the_batch_but_batch_attention_does_not():
    torch.manual_seed(0)
    tokens = torch.randn(6, 17, 3)
    for mode, independent in (("person", True), ("batch", False)):
        torch.manual_seed(1)
        m = KeypointRefiner(attention=mode).eval()
        with torch.no_grad():
            alone, together = m(tokens[:1])[0], m(tokens)[0]
        assert torch.allclose(alone, together, atol=1e-5) == independent, mode
    with pytest.raises(ValueError, match="attention"):
        KeypointRefiner(attention="frame")


def test_mirror_is_an_involution_and_swaps_sides():
    kp = _person()[None]
    box = np.array([[290.0, 190, 350, 260]])
    k2, b2 = mirror(*mirror(kp, box, CAM), CAM)
    np.testing.assert_allclose(k2, kp)
    np.testing.assert_allclose(b2, box)
    k1, b1 = mirror(kp, box, CAM)
    assert k1[0, 1, 0] == pytest.approx(2 * CAM.cx - kp[0, COCO_FLIP[1], 0])
    assert b1[0, 0] < b1[0, 2]


def test_localization_metrics_known_values():
    gt = np.array([1.0, 2.0, 4.0, 8.0])
    pred = np.array([1.5, 2.0, 3.0, 8.0])
    m = localization_metrics(gt, pred)
    assert m["mae"] == pytest.approx(0.375) and m["max_ae"] == pytest.approx(1.0)
    assert m["mae_0_3m"] == pytest.approx(0.25) and m["max_ae_3m_plus"] == pytest.approx(1.0)
    perfect = localization_metrics(gt, 2 * gt + 1)
    assert perfect["slope"] == pytest.approx(2) and perfect["offset"] == pytest.approx(1)
    assert perfect["r2"] == pytest.approx(1)


def test_person_points_lie_on_the_ray_at_the_distance():
    kp = np.zeros((1, 17, 4))
    kp[0, :, :2] = [CAM.cx, CAM.cy]
    kp[0, :, 2] = 0.9
    p = person_points(kp, np.array([[300.0, 200, 340, 300]]), np.array([5.0]), CAM)
    np.testing.assert_allclose(p, [[0, 0, 5.0]], atol=1e-9)
    kp[0, :, 0] = CAM.cx + CAM.fx  # 45 degrees to the right
    xz = top_down_location(kp, np.array([[300.0, 200, 340, 300]]), np.array([2.0]), CAM)
    np.testing.assert_allclose(xz, [[np.sqrt(2), np.sqrt(2)]], atol=1e-9)


def _toy_people(n, rng):
    """Persons of a fixed skeleton at distance d: keypoint spread scales as 1 / d."""
    d = rng.uniform(1, 10, n)
    base = rng.normal(0, 1, (17, 2)) * [0.15, 0.4]
    kp = np.zeros((n, 17, 4))
    kp[..., 0] = CAM.cx + CAM.fx * base[:, 0] / d[:, None]
    kp[..., 1] = CAM.cy + CAM.fy * base[:, 1] / d[:, None]
    kp[..., 2] = 0.9
    boxes = np.stack([kp[..., 0].min(1), kp[..., 1].min(1), kp[..., 0].max(1) + 1,
                      kp[..., 1].max(1) + 1], 1)  # fmt: skip
    return kp, boxes, d.astype(np.float32)


def test_monoloco_learns_distance_from_scale_and_is_seeded():
    rng = np.random.default_rng(0)
    kp, boxes, d = _toy_people(128, rng)
    x = monoloco_inputs(kp, boxes, CAM)
    preds = []
    for _ in range(2):
        torch.manual_seed(0)
        m = train_regressor(MonoLocoBaseline(), x, d, epochs=20, seed=0, lr=3e-3)
        preds.append(predict(m, x))
    np.testing.assert_array_equal(preds[0], preds[1])
    assert np.mean(np.abs(preds[0] - d)) < 0.5 * np.mean(np.abs(d.mean() - d))


def test_errors_by_range_bins_and_depth_share():
    from perceptlab.warehouse.localization import errors_by_range

    gt = np.array([1.0, 2.0, 4.0, 10.0, 11.0])
    rows = errors_by_range(gt, {"a": gt + [0.5, 0.1, 1.0, 2.0, 0.0]}, np.array([3, 0, 2, 0, 0]))
    assert [(r["lo"], r["n"]) for r in rows] == [(0, 2), (3, 1), (9, 2)]  # 6-9 m empty: left out
    assert [r["with_depth"] for r in rows] == [0.5, 1.0, 0.0]
    assert [r["mae_a"] for r in rows] == pytest.approx([0.3, 1.0, 1.0])


def test_group_folds_partition_without_splitting_a_group():
    groups = ["f1", "f1", "f2", "f3", "f3", "f3", "f4", "f5", "f1"]
    folds = group_folds(groups, 3, seed=2)
    assert len(folds) == 3
    allidx = np.sort(np.concatenate(folds))
    np.testing.assert_array_equal(allidx, np.arange(len(groups)))  # disjoint and covering
    for f in folds:
        inside = {groups[i] for i in f}
        outside = {groups[i] for g in folds if g is not f for i in g}
        assert not inside & outside
    assert [f.tolist() for f in group_folds(groups, 3, seed=2)] == [f.tolist() for f in folds]
    with pytest.raises(ValueError, match="at least 3 groups"):
        group_folds(["a", "a", "b"], 3)
    with pytest.raises(ValueError, match="k must be"):
        group_folds(groups, 1)


def test_out_of_fold_never_predicts_a_sample_seen_in_training():
    n = 12
    folds = group_folds(np.arange(n) // 2, 4, seed=0)
    calls = []

    def fit_predict(train_idx, held_idx):
        assert not set(train_idx) & set(held_idx)
        calls.append(len(held_idx))
        # a "model" that memorises: it predicts the mean of its training indices
        return np.full(len(held_idx), np.mean(train_idx))

    out = out_of_fold(fit_predict, folds, n)
    assert len(calls) == 4 and sum(calls) == n
    for f in folds:
        expected = np.mean(np.setdiff1d(np.arange(n), f))
        np.testing.assert_allclose(out[f], expected)
    with pytest.raises(ValueError, match="cover"):
        out_of_fold(fit_predict, folds[:3], n)
