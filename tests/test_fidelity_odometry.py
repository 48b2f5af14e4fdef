"""The black-box odometry: tracks textured views, falls back on blank ones (paper 003's cause)."""

from __future__ import annotations

import cv2
import numpy as np
import pytest

from perceptlab.fidelity import RGBDOdometry, TwinConfig, tango_room
from perceptlab.fidelity.twin import camera_of
from perceptlab.geometry import look_at, rotation_angle_deg, se3_inverse
from perceptlab.sim import render
from perceptlab.sim import textures as tx
from perceptlab.sim.primitives import Rectangle


@pytest.fixture(scope="module")
def room():
    prims, _ = tango_room(0, n_sheets=0)
    return prims, camera_of(TwinConfig(width=320, height=240))


def _frames(prims, cam, poses):
    out = []
    for T in poses:
        f = render(prims, cam, se3_inverse(T))
        out.append((cv2.cvtColor(f.rgb, cv2.COLOR_RGB2GRAY), f.depth))
    return out


def _path(n=8, step=(0.015, 0.0, 0.005)):
    T0 = look_at((3.0, 3.0, 1.4), (3.0, 0.0, 1.3))
    poses = []
    for i in range(n):
        T = T0.copy()
        T[:3, 3] += i * np.asarray(step)
        poses.append(T)
    return poses


def test_tracks_a_textured_view(room):
    prims, cam = room
    poses = _path()
    vo = RGBDOdometry(cam.K)
    for i, (g, d) in enumerate(_frames(prims, cam, poses)):
        T, info = vo.track(g, d, i / 30)
        assert info.tracked, info
    true_rel = se3_inverse(poses[0]) @ poses[-1]
    assert np.linalg.norm(T[:3, 3] - true_rel[:3, 3]) < 0.03  # 11 cm travelled
    assert rotation_angle_deg(T[:3, :3] @ true_rel[:3, :3].T) < 1.5
    assert info.n_inliers >= 30


def test_blank_view_falls_back_to_constant_velocity(room):
    prims, cam = room
    poses = _path(n=6)
    frames = _frames(prims, cam, poses[:3])
    # A white sheet right in front of the camera: no corners at all.
    sheet = Rectangle((3.0, 2.6, 1.4), (1, 0, 0), (0, 0, 1), (6.0, 3.0), tx.white_sheet(), 5, 99)
    frames += _frames(prims + [sheet], cam, poses[3:])
    vo = RGBDOdometry(cam.K)
    infos, Ts = [], []
    for i, (g, d) in enumerate(frames):
        T, info = vo.track(g, d, i / 30)
        infos.append(info), Ts.append(T)
    assert all(i.tracked for i in infos[:3])
    assert not any(i.tracked for i in infos[3:]) and infos[4].n_keypoints < 10
    # constant velocity: every fallback step repeats the last tracked one
    last = se3_inverse(Ts[1]) @ Ts[2]
    for a, b in zip(Ts[2:-1], Ts[3:]):
        assert np.allclose(se3_inverse(a) @ b, last, atol=1e-9)


def test_hold_fallback_and_bad_arguments(room):
    prims, cam = room
    with pytest.raises(ValueError, match="'fallback'"):
        RGBDOdometry(cam.K, fallback="kalman")
    with pytest.raises(ValueError, match="K must be"):
        RGBDOdometry(np.eye(2))
    vo = RGBDOdometry(cam.K, fallback="hold")
    g = np.full((240, 320), 200, np.uint8)
    d = np.full((240, 320), 2.0, np.float32)
    for _ in range(3):
        T, info = vo.track(g, d)
    assert np.allclose(T, np.eye(4)) and not info.tracked
    with pytest.raises(ValueError, match="differ in shape"):
        vo.track(g, d[:10])
    with pytest.raises(ValueError, match="uint8"):
        vo.track(g.astype(np.float32), d)


def test_same_input_same_estimate(room):
    prims, cam = room
    frames = _frames(prims, cam, _path(n=4))
    runs = [
        RGBDOdometry(cam.K).run([(i / 30, g, d) for i, (g, d) in enumerate(frames)])[0]
        for _ in range(2)
    ]
    assert np.array_equal(runs[0].xyz, runs[1].xyz) and np.array_equal(runs[0].q, runs[1].q)


def test_gyro_fallback_integrates_the_rotation(room):
    from perceptlab.geometry import so3_exp

    prims, cam = room
    ((g, d),) = _frames(prims, cam, _path(n=1))
    vo = RGBDOdometry(cam.K, fallback="gyro")
    vo.track(g, d, 0.0)
    blank = np.full_like(g, 235)
    w = np.array([0.0, 0.3, 0.0])  # rad/s about the camera's y axis
    gyro = np.array([[0.0, *w], [1 / 60, *w], [1 / 30, *w]])
    T, info = vo.track(blank, d, 1 / 30, gyro=gyro)
    assert not info.tracked
    assert np.allclose(T[:3, :3], so3_exp(w / 30), atol=1e-9)


def _imu_rows(poses, t, a_bias=(0.0, 0.0, 0.0), per_frame=4):
    """Camera-frame IMU rows (t, f, w, gdir) of a camera moving with constant velocity and
    fixed attitude: specific force R^T g e3 (+ bias), no rotation, gravity R^T (-e3)."""
    R = poses[0][:3, :3]
    f = R.T @ np.array([0, 0, 9.81]) + np.asarray(a_bias)
    g = R.T @ np.array([0, 0, -1.0])
    out = []
    for i in range(len(t)):
        if i == 0:
            out.append(np.array([[t[0], *f, 0, 0, 0, *g]]))
            continue
        ts = np.linspace(t[i - 1], t[i], per_frame + 1)
        out.append(np.array([[s, *f, 0, 0, 0, *g] for s in ts]))
    return out


def test_imu_fallback_dead_reckons_through_a_blank_stretch(room):
    prims, cam = room
    poses = _path(n=21)  # 1.5 cm per frame at 30 Hz: 0.45 m/s
    t = np.arange(21) / 30
    sheet = Rectangle((3.0, 2.6, 1.4), (1, 0, 0), (0, 0, 1), (6.0, 3.0), tx.white_sheet(), 5, 99)
    frames = _frames(prims, cam, poses[:6]) + _frames(prims + [sheet], cam, poses[6:])
    true_rel = se3_inverse(poses[0]) @ poses[-1]
    errors = {}
    for name, bias in (("clean", (0, 0, 0)), ("biased", (0.5, 0, 0))):
        vo = RGBDOdometry(cam.K, fallback="imu")
        imu = _imu_rows(poses, t, bias)
        infos = []
        for i, (g, d) in enumerate(frames):
            T, info = vo.track(g, d, t[i], imu=imu[i])
            infos.append(info)
        assert all(x.tracked for x in infos[:6]) and not any(x.tracked for x in infos[7:])
        errors[name] = np.linalg.norm(T[:3, 3] - true_rel[:3, 3])
    # 0.5 s blind: the clean IMU carries the fitted velocity on; a 0.5 m/s^2 bias adds
    # about 0.5 * 0.5 * 0.5^2 = 6 cm
    assert errors["clean"] < 0.03, errors  # 30 cm travelled; the fitted velocity is noisy
    assert errors["biased"] > errors["clean"] + 0.03, errors
    with pytest.raises(ValueError, match="IMU samples"):
        RGBDOdometry(cam.K, fallback="imu").track(*frames[0], 0.0)
