"""The Tango twin: flights, IMU physics, determinism, on-disk layout and the config cache."""

from __future__ import annotations

import hashlib
from dataclasses import replace

import numpy as np
import pytest

from perceptlab.fidelity import (
    TwinConfig,
    ensure_twin,
    error_rate_labels,
    generate_twin,
    imu_measurements,
    load_sequence,
    plan_waypoints,
    read_blank,
    sample_flight,
    tango_room,
)
from perceptlab.fidelity.flights import GRAVITY, body_rates, min_jerk
from perceptlab.fidelity.twin import disparity_quantize

TINY = TwinConfig(n_flights=1, duration_s=1.0, width=64, height=48, fps=10.0, imu_per_frame=4)


@pytest.fixture(scope="module")
def flight():
    _, sheets = tango_room(0)
    rng = np.random.default_rng(1)
    wp = plan_waypoints(rng, (6.0, 6.0, 3.0), sheets, 20.0, sheet_share=0.3)
    return sample_flight(*wp, np.arange(0, 20.0, 1 / 120)), sheets


def test_flight_stays_in_the_room_and_is_smooth(flight):
    fl, _ = flight
    assert (fl.p[:, :2] > 0.5).all() and (fl.p[:, :2] < 5.5).all()
    assert (fl.p[:, 2] > 0.8).all() and (fl.p[:, 2] < 2.0).all()
    assert np.linalg.norm(fl.v, axis=1).max() < 2.0  # m/s
    assert np.allclose(min_jerk(np.array([0.0, 0.5, 1.0])), [0, 0.5, 1])
    R = fl.T_wc[:, :3, :3]
    assert np.allclose(np.einsum("nji,njk->nik", R, R), np.eye(3), atol=1e-9)
    # the camera looks roughly horizontally (8 degrees down plus the tilt)
    assert np.abs(R[:, 2, 2]).max() < np.sin(np.deg2rad(30))


def test_imu_physics(flight):
    fl, _ = flight
    clean = imu_measurements(
        fl,
        np.random.default_rng(0),
        accel_noise=0,
        gyro_noise=0,
        accel_bias=0,
        gyro_bias=0,
        bias_walk=0,
        gravity_noise=0,
    )
    f, w, g = clean[:, :3], clean[:, 3:6], clean[:, 6:9]
    hover = np.linalg.norm(fl.a, axis=1) < 1e-3
    assert hover.sum() > 100
    # hovering: the accelerometer reads +g along body z, the gravity sensor -z
    assert np.allclose(f[hover], [0, 0, GRAVITY], atol=0.02)
    assert np.allclose(g[hover], [0, 0, -1], atol=2e-3)
    # a quadcopter's thrust is along body z: no lateral specific force in the body frame
    assert np.abs(f[:, :2]).max() < 0.05
    # integrating the gyroscope reproduces the attitude change over 1 s
    from perceptlab.geometry import rotation_angle_deg, so3_exp

    R = fl.R_wb[0]
    for k in range(120):
        R = R @ so3_exp(0.5 * (w[k] + w[k + 1]) / 120)
    assert rotation_angle_deg(R.T @ fl.R_wb[120]) < 0.2
    noisy = imu_measurements(fl, np.random.default_rng(0))
    assert 0.03 < np.std(noisy[hover, 0] - f[hover, 0]) < 0.3
    assert np.allclose(body_rates(fl.R_wb, fl.t), w)


def test_every_flight_spends_its_share_on_sheet_passes():
    _, sheets = tango_room(0)

    def hover_share(seed, share):
        """Share of the flight hovering within 1.5 m of a sheet."""
        times, pos, _ = plan_waypoints(
            np.random.default_rng(seed), (6.0, 6.0, 3.0), sheets, 30.0, sheet_share=share
        )
        near = np.array(
            [min(np.linalg.norm((p - s.center)[:2]) for s in sheets) < 1.5 for p in pos[1:]]
        )
        still = np.diff(times) * (np.linalg.norm(np.diff(pos, axis=0), axis=1) < 1e-9)
        return float(np.sum(still * near)) / times[-1]

    quota = [hover_share(seed, 0.2) for seed in range(6)]
    free = [hover_share(seed, 0.0) for seed in range(6)]
    # every flight hovers in front of sheets; the quota counts the approach too, so the
    # hovers alone take less than the share
    assert min(quota) > 0.03 and max(quota) < 0.2, quota
    assert np.mean(quota) > 2 * np.mean(free), (quota, free)


def test_sheet_passes_face_a_sheet():
    prims, sheets = tango_room(0)
    assert len(sheets) == 3 and all(s.texture.blank for s in sheets)
    assert sum(p.class_id == 5 for p in prims) == 3


def test_disparity_quantisation_steps_grow_with_depth():
    z = np.linspace(0.5, 5.0, 200000)
    q = disparity_quantize(z)
    u = np.unique(q)
    steps = np.diff(u)
    near, far = steps[u[:-1] < 1.0], steps[u[:-1] > 4.0]
    assert near.max() < 0.004 and far.min() > 0.04  # k z^2: 2.85 mm at 1 m, 4.6 cm at 4 m
    assert np.abs(q - z).max() < 0.5 * 2.85e-3 * 5.0**2 + 1e-3
    assert disparity_quantize(np.zeros(3)).tolist() == [0, 0, 0]


def _digest(root):
    h = hashlib.sha256()
    for p in sorted(root.rglob("*")):
        if p.is_file():
            h.update(p.relative_to(root).as_posix().encode())
            h.update(p.read_bytes())
    return h.hexdigest()


def test_same_seed_same_twin_and_cache(tmp_path):
    a = generate_twin(tmp_path / "a", TINY, progress=False)
    b = generate_twin(tmp_path / "b", TINY, progress=False)
    assert _digest(tmp_path / "a") == _digest(tmp_path / "b")
    c = generate_twin(tmp_path / "c", replace(TINY, seed=1), progress=False)
    assert _digest(tmp_path / "c") != _digest(tmp_path / "a")
    seq = load_sequence(a[0])
    assert len(seq) == 10 and len(seq.groundtruth) == 40 and seq.estimate is not None
    assert seq.intrinsics.width == 64 and len(read_blank(a[0])[1]) == 10
    lab = error_rate_labels(seq.estimate, seq.groundtruth)
    assert len(lab) == 10 and np.isfinite(lab.rate).all()
    # the cache: same config -> untouched; another config -> regenerated
    stamp = (tmp_path / "a" / "twin_config.json").stat().st_mtime_ns
    ensure_twin(tmp_path / "a", TINY, processes=1)
    assert (tmp_path / "a" / "twin_config.json").stat().st_mtime_ns == stamp
    ensure_twin(tmp_path / "a", replace(TINY, seed=1), processes=1)
    assert _digest(tmp_path / "a") == _digest(tmp_path / "c")
    assert b and c
