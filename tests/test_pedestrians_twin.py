"""The skeleton twin: motion of the six actions and the detector-like projection (4.1)."""

import numpy as np
import pytest

from perceptlab.geometry import project_points
from perceptlab.pedestrians.motion import ACTIONS, ActionStyle, action_pose
from perceptlab.pedestrians.twin import DetectorNoise, simulate
from perceptlab.sim.body import OPENPOSE18, body_joints, keypoints

EXACT = DetectorNoise(scale=0.0, drop_prob=0.0, self_occlusion=False)


def _neck_speed(action, seed=0):
    st = ActionStyle.sample(action, np.random.default_rng(seed))
    necks = [body_joints(st.shape, action_pose(st, t / 10))["neck"] for t in range(20)]
    return np.linalg.norm(necks[-1][:2] - necks[0][:2]) / 1.9


def test_actions_differ_the_way_gaits_do():
    speeds = {a: np.mean([_neck_speed(a, s) for s in range(5)]) for a in ACTIONS}
    assert speeds["standing"] < 0.1 and speeds["sitting"] < 0.1
    assert speeds["walking"] < speeds["jogging"] < speeds["running"]
    st = ActionStyle.sample("sitting", np.random.default_rng(0))
    sit = body_joints(st.shape, action_pose(st, 0.5))
    stand = body_joints(st.shape, action_pose(ActionStyle("standing", st.shape), 0.5))
    assert sit["pelvis"][2] < 0.75 * stand["pelvis"][2]
    with pytest.raises(ValueError, match="action must be one of"):
        ActionStyle.sample("dancing", np.random.default_rng(0))


def test_noise_free_twin_is_the_pinhole_projection_of_the_joints():
    rng = np.random.default_rng(1)
    cap = simulate(["walking", "standing"], rng, 5, spread=1.0, noise=EXACT)
    assert cap.keypoints.shape == (5, 2, 18, 3)
    seen = cap.keypoints[..., 2] > 0
    assert seen.mean() > 0.9
    # the neck, projected from the truth centroid's frame, lands where the twin says
    np.testing.assert_allclose(np.linalg.norm(cap.head_forward_cam, axis=-1), 1.0, atol=1e-9)
    uv, z = project_points(cap.K, cap.T_cw, cap.centroid_world[2])
    kp = cap.keypoints[2]
    mid = (kp[:, 1, :2] + kp[:, 8, :2] + kp[:, 11, :2]) / 3  # projection of a mean ~ mean
    assert np.all(z > 0) and np.abs(uv - mid).max() < 3.0


def test_detector_noise_misses_and_scores():
    rng = np.random.default_rng(2)
    cap = simulate(
        ["jogging"] * 3, rng, 10, spread=2.0, noise=DetectorNoise(scale=0.3, drop_prob=0.2)
    )
    kp = cap.keypoints
    missing = kp[..., 2] == 0
    assert 0.15 < missing.mean() < 0.6
    assert np.all(kp[missing][:, :2] == 0)  # OpenPose writes 0, 0, 0
    c = kp[..., 2][~missing]
    assert c.min() > 0 and c.max() <= 1.0
    w, h = cap.image_size
    assert np.all((kp[~missing][:, 0] >= 0) & (kp[~missing][:, 0] < w))


def test_far_ear_of_a_profile_is_missing():
    rng = np.random.default_rng(3)
    shape = ActionStyle.sample("standing", rng).shape
    from perceptlab.pedestrians.twin import _face_visibility

    j = body_joints(shape, action_pose(ActionStyle("standing", shape, look_amp=0.0), 0.0))
    left_side = j["head"] + np.array([0.0, 5.0, 0.0])  # camera on the person's left
    seen = _face_visibility(j, left_side)
    assert seen["left_ear"] and not seen["right_ear"]
    front = _face_visibility(j, j["head"] + np.array([5.0, 0.0, 0.0]))
    assert all(front.values())
    assert keypoints(j, OPENPOSE18).shape == (18, 3)


def test_same_seed_same_clip():
    a = simulate(["skateboarding", "sitting"], np.random.default_rng(7), 6, spread=2.0)
    b = simulate(["skateboarding", "sitting"], np.random.default_rng(7), 6, spread=2.0)
    np.testing.assert_array_equal(a.keypoints, b.keypoints)
    with pytest.raises(ValueError, match="n_frames"):
        simulate(["walking"], np.random.default_rng(0), 0)
