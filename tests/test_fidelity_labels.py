"""Error-rate labels (paper 003, section 2.2): known answers, invariance, real TUM data."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest
from scipy.spatial.transform import Rotation

from perceptlab.fidelity import (
    Trajectory,
    TumFormatError,
    error_rate_labels,
    finite_difference,
    labels_from_files,
)
from perceptlab.fidelity.labels import rpe_rate
from perceptlab.geometry import rotmat_to_quat

REAL = Path(__file__).resolve().parents[2] / "shared" / "real_data" / "tum_fr1_xyz"


def _traj(t, xyz, R=None):
    q = np.tile([1.0, 0, 0, 0], (len(t), 1)) if R is None else rotmat_to_quat(R)
    return Trajectory(np.asarray(t, float), np.asarray(xyz, float), q)


def _loop(n=200, rate=30.0):
    t = np.arange(n) / rate
    xyz = np.stack([np.cos(t), np.sin(1.3 * t), 0.3 * np.sin(0.7 * t) + 1], 1)
    return t, xyz


def test_rigidly_moved_estimate_has_zero_error():
    t, xyz = _loop()
    R = Rotation.from_euler("zyx", [40, -10, 25], degrees=True).as_matrix()
    est = _traj(t, (xyz - 0.5) @ R.T + [3, -1, 2])
    lab = error_rate_labels(est, _traj(t, xyz))
    assert lab.ate_rmse < 1e-9 and np.abs(lab.rate).max() < 1e-6
    assert np.allclose(lab.aligned_xyz, xyz, atol=1e-9)


def test_drift_gives_error_and_rate_is_its_derivative():
    # An estimate drifting at 0.02 m/s in z: the rigid fit cannot absorb all of it.
    t, xyz = _loop(n=300)
    drift = np.outer(t - t.mean(), [0.0, 0.0, 0.02])
    gt = _traj(t, xyz)
    lab = error_rate_labels(_traj(t, xyz + drift), gt)
    # Least squares removes the mean error; the part the rotation cannot absorb remains.
    assert lab.error_norm.max() > 0.005
    direct = finite_difference(lab.t, lab.error_norm)
    assert np.allclose(lab.rate, direct)
    assert np.allclose(lab.rate_mean_axes, lab.rate_xyz.mean(1))


def test_finite_difference_exact_on_quadratics_nonuniform():
    t = np.sort(np.random.default_rng(0).uniform(0, 2, 50))
    d = finite_difference(t, 3 * t**2 + t)
    assert np.allclose(d[1:-1], 6 * t[1:-1] + 1, atol=1e-9)
    with pytest.raises(ValueError):
        finite_difference([0.0], [1.0])


def test_association_tolerance_and_too_few_pairs():
    t, xyz = _loop(n=50)
    gt = _traj(t, xyz)
    far = _traj(t + 100.0, xyz)  # recorded at another time: nothing within 20 ms
    with pytest.raises(TumFormatError, match="only 0 timestamps associate"):
        error_rate_labels(far, gt, max_dt=0.02)
    few = _traj(np.r_[t[:5], t[5:] + 100.0], xyz)
    with pytest.raises(TumFormatError, match="only 5 timestamps .* need at least 10"):
        error_rate_labels(few, gt, max_dt=0.02)
    half = _traj(t + 0.01, xyz)  # within 20 ms
    assert len(error_rate_labels(half, gt, max_dt=0.02)) == 50


def test_stuck_estimate_gets_centroid_alignment():
    t, xyz = _loop(n=60)
    lab = error_rate_labels(_traj(t, np.zeros_like(xyz)), _traj(t, xyz))
    assert np.allclose(lab.error_norm, np.linalg.norm(xyz - xyz.mean(0), axis=1))


@pytest.mark.skipif(not REAL.exists(), reason="../shared/real_data is absent")
def test_real_tum_rgbdslam_labels():
    gt = REAL / "freiburg1_xyz-groundtruth.txt"
    lab = labels_from_files(REAL / "freiburg1_xyz-rgbdslam.txt", gt)
    assert len(lab) > 700  # nearly every 30 Hz estimate finds a 100 Hz ground-truth pose
    # RGB-D SLAM on fr1/xyz: the benchmark's published ATE is about 1.4 cm.
    assert 0.005 < lab.ate_rmse < 0.03
    # Peer check of the alignment: scipy's Kabsch on the centred, associated positions.
    e = lab.est_xyz - lab.est_xyz.mean(0)
    g = lab.gt_xyz - lab.gt_xyz.mean(0)
    rot, _ = Rotation.align_vectors(g, e)
    assert np.allclose(rot.as_matrix(), lab.R, atol=1e-6)
    # The "_drift" file is the same estimate in another unaligned frame: same labels.
    lab2 = labels_from_files(REAL / "freiburg1_xyz-rgbdslam_drift.txt", gt)
    assert np.abs(lab2.est_xyz - lab.est_xyz).max() > 0.1
    n = min(len(lab), len(lab2))
    assert np.allclose(lab2.rate[:n], lab.rate[:n], atol=1e-4)
    assert abs(lab2.ate_rmse - lab.ate_rmse) < 1e-5
    assert np.isfinite(lab.rate).all() and np.abs(lab.rate).mean() < 0.2


def test_rpe_rate_is_alignment_free_and_measures_drift():
    t, xyz = _loop(n=300)
    R = Rotation.from_euler("zyx", [40, -10, 25], degrees=True).as_matrix()
    gt = _traj(t, xyz).poses()
    moved = _traj(t, (xyz - 0.5) @ R.T + [3, -1, 2], np.tile(R, (len(t), 1, 1))).poses()
    assert np.abs(rpe_rate(t, moved, gt, 0.5)).max() < 1e-9  # any rigid motion: no drift
    # drift at 0.03 m/s along x from t = 5 s on (the camera keeps its orientation)
    drift = np.where(t[:, None] > 5.0, np.outer(t - 5.0, [0.03, 0, 0]), 0.0)
    r = rpe_rate(t, _traj(t, xyz + drift).poses(), gt, 0.5)
    assert np.allclose(r[(t > 5.4) & (t < t[-1] - 0.4)], 0.03, atol=1e-6)
    assert np.abs(r[t < 4.6]).max() < 1e-9 and (r >= 0).all()
    lab = error_rate_labels(_traj(t, xyz + drift), _traj(t, xyz), rpe_window_s=0.5)
    assert np.allclose(lab.rpe_rate, r)
    with pytest.raises(ValueError, match="window_s"):
        rpe_rate(t, gt, gt, 0.0)
