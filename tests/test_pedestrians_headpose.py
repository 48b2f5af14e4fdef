"""Head pose by solvePnP from five facial keypoints (paper 002, section 4.4)."""

import numpy as np

from perceptlab.pedestrians.headpose import (
    _FRONTAL,
    FACE_KEYPOINTS,
    GENERIC_FACE_3D,
    camera_matrix,
    direction_error_deg,
    estimate_head_pose,
    evaluate_head_pose,
)


def _rz(a):
    c, s = np.cos(a), np.sin(a)
    return np.array([[c, -s, 0], [s, c, 0], [0, 0, 1]])


def _ry(a):
    c, s = np.cos(a), np.sin(a)
    return np.array([[c, 0, s], [0, 1, 0], [-s, 0, c]])


def _face(R, t, K, drop=()):
    kp = np.zeros((18, 3))
    for name, i in FACE_KEYPOINTS.items():
        if name in drop:
            continue
        p = K @ (R @ np.asarray(GENERIC_FACE_3D[name]) + t)
        kp[i] = [p[0] / p[2], p[1] / p[2], 0.9]
    return kp


def test_camera_matrix_from_image_size():
    np.testing.assert_allclose(camera_matrix((640, 480)), [[640, 0, 320], [0, 640, 240], [0, 0, 1]])


def test_exact_face_gives_back_yaw_pitch_and_direction():
    K = camera_matrix((640, 480))
    R = _FRONTAL @ _rz(np.radians(30)) @ _ry(np.radians(-12))
    est = estimate_head_pose(_face(R, np.array([0.3, -0.1, 2.5]), K), K)
    assert est["points_used"] == 5
    assert abs(est["yaw_deg"] - 30) < 1e-3 and abs(est["pitch_deg"] + 12) < 1e-3
    assert abs(est["roll_deg"]) < 1e-3
    assert direction_error_deg(est["forward_cam"], R[:, 0]) < 1e-3
    np.testing.assert_allclose(est["t"], [0.3, -0.1, 2.5], atol=1e-6)


def test_missing_keypoint_rule():
    K = camera_matrix((640, 480))
    R, t = _FRONTAL @ _rz(np.radians(-20)), np.array([0.0, 0.0, 3.0])
    four = estimate_head_pose(_face(R, t, K, drop=("left_ear",)), K)
    assert four["points_used"] == 4 and direction_error_deg(four["forward_cam"], R[:, 0]) < 1e-2
    three = _face(R, t, K, drop=("left_ear", "left_eye"))
    assert estimate_head_pose(three, K) is None  # a profile's three points: no estimate
    assert estimate_head_pose(three, K, min_points=3)["points_used"] == 3
    assert (
        estimate_head_pose(_face(R, t, K, drop=("left_ear", "right_ear", "nose")), K, min_points=2)
        is None
    )  # never from two points
    low = _face(R, t, K)
    low[[0, 14, 16], 2] = 0.05  # below min_confidence -> not used
    assert estimate_head_pose(low, K) is None
    tiny = _face(R, np.array([0.0, 0.0, 3000.0]), K)  # a face under a pixel wide
    assert estimate_head_pose(tiny, K) is None


def test_evaluation_counts_coverage():
    from perceptlab.pedestrians.clips import Clip

    K = camera_matrix((640, 480))
    R = _FRONTAL @ _rz(np.radians(10))
    kp = np.stack([_face(R, np.array([0.0, 0.0, 3.0]), K), np.zeros((18, 3))])[None]
    truth = {"head_forward_cam": np.stack([R[:, 0], R[:, 0]])[None]}
    res = evaluate_head_pose([Clip("c", "scene", kp, [0, 1], [None, None], (640, 480), truth)])
    assert res["n_people"] == 2 and res["coverage"] == 0.5
    assert res["direction_error_deg"][0] < 1e-3
