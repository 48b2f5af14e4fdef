"""Distances between people and the thesis's Figure 5.7 accuracy (paper 002, 4.5, 5.4)."""

import numpy as np
import pytest

from perceptlab.geometry import look_at, project_points, se3_inverse
from perceptlab.pedestrians.proximity import (
    ground_positions,
    pair_distances,
    recompute_figure_5_7,
    thesis_accuracy,
)


def test_thesis_accuracy_formula():
    np.testing.assert_allclose(thesis_accuracy([2.0, 2.0, 1.0], [1.6, 2.4, 3.0]), [0.8, 0.8, -1.0])
    with pytest.raises(ValueError, match="positive"):
        thesis_accuracy([0.0], [1.0])


def test_figure_5_7_recomputed_from_its_own_gt_and_p():
    res = recompute_figure_5_7()
    bad = {(r["video"], r["pair"]) for r in res["rows"] if not r["agrees"]}
    # 0.79/2.47 = 32.0 % (printed 31.6), 0.78/1.74 = 44.8 % (44.5), 1.50/2.47 = 60.7 % (35.3)
    assert bad == {("Video 2", "BC"), ("Video 3", "AB"), ("Video 3", "AC")}
    v3ac = next(r for r in res["rows"] if (r["video"], r["pair"]) == ("Video 3", "AC"))
    assert abs(v3ac["recomputed_pct"] - 100 * 1.50 / 2.47) < 1e-9
    assert abs(res["printed_mean"] - 579.0 / 9) < 1e-9  # mean of the nine printed values
    assert res["per_pair"]["AC"]["printed"] == pytest.approx(67.47, abs=0.01)
    assert res["recomputed_mean"] > res["printed_mean"] + 2.5
    assert res["mae_m"] == pytest.approx(6.12 / 9)


def _person_at(xy, K, T_cw, torso=0.5, height=0.9):
    """Keypoints (18, 3) with neck and hips of an upright torso standing at floor point xy."""
    kp = np.zeros((18, 3))
    pts = {
        1: [xy[0], xy[1], height + torso],
        8: [xy[0], xy[1] - 0.1, height],
        11: [xy[0], xy[1] + 0.1, height],
        10: [xy[0], xy[1] - 0.1, 0.07],
        13: [xy[0], xy[1] + 0.1, 0.07],
    }
    for i, p in pts.items():
        uv, _ = project_points(K, T_cw, np.array([p]))
        kp[i] = [uv[0, 0], uv[0, 1], 0.9]
    return kp


def test_methods_on_exact_geometry():
    K = np.array([[500.0, 0, 320], [0, 500.0, 240], [0, 0, 1]])
    T_cw = se3_inverse(look_at([-6.0, 0.0, 1.2], [0.0, 0.0, 1.2]))  # level camera along +x
    a, b, c = (0.0, -1.0), (0.0, 1.0), (3.0, 1.0)  # a, b side by side; c 3 m farther
    tracks = np.stack([_person_at(p, K, T_cw) for p in (a, b, c)])[:, None]
    d = {(r["i"], r["j"]): r for r in pair_distances(tracks, K, torso_prior_m=0.5)}
    # same depth: every method is right (the neck is 0.5 m above the hips, as the prior says)
    assert d[(0, 1)]["image_plane_m"] == pytest.approx(2.0, rel=1e-3)
    assert d[(0, 1)]["metric_m"] == pytest.approx(2.0, rel=1e-3)
    # depth difference: the image-plane method misses it, the metric one does not
    true_bc = np.hypot(3.0, 0.0)
    assert d[(1, 2)]["metric_m"] == pytest.approx(true_bc, rel=2e-2)
    assert d[(1, 2)]["image_plane_m"] < 0.2 * true_bc
    floor = ground_positions(tracks[:, 0], K, T_cw)
    np.testing.assert_allclose(floor, [a, b, c], atol=1e-6)


def test_no_pairs_for_fewer_than_two_people():
    K = np.eye(3)
    assert pair_distances(np.zeros((1, 3, 18, 3)), K) == []
    assert pair_distances(np.zeros((0, 3, 18, 3)), K) == []
