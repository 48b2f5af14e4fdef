import cv2
import numpy as np
import pytest
from scipy.spatial.transform import Rotation

from perceptlab import geometry as g


def random_quats(rng, n):
    q = rng.normal(size=(n, 4))
    return q / np.linalg.norm(q, axis=1, keepdims=True)


def scipy_R(q_wxyz):
    # scipy stores quaternions scalar-last
    return Rotation.from_quat(np.roll(q_wxyz, -1, axis=-1)).as_matrix()


def test_quat_to_rotmat_matches_scipy_and_normalises():
    rng = np.random.default_rng(0)
    q = random_quats(rng, 50)
    np.testing.assert_allclose(g.quat_to_rotmat(q), scipy_R(q), atol=1e-12)
    # unnormalised input is the same rotation
    np.testing.assert_allclose(g.quat_to_rotmat(3.7 * q[0]), scipy_R(q[0]), atol=1e-12)
    # a known answer: 90 degrees about z maps x to y
    q90 = [np.cos(np.pi / 4), 0, 0, np.sin(np.pi / 4)]
    np.testing.assert_allclose(g.quat_to_rotmat(q90) @ [1, 0, 0], [0, 1, 0], atol=1e-12)


def test_quat_to_rotmat_zero_norm_raises():
    with pytest.raises(ValueError, match="zero norm"):
        g.quat_to_rotmat([0, 0, 0, 0])
    with pytest.raises(ValueError, match="shape"):
        g.quat_to_rotmat([1, 0, 0])


def test_rotmat_quat_round_trip_random_and_180():
    rng = np.random.default_rng(1)
    q = random_quats(rng, 200)
    # 180-degree rotations (w = 0) and near-180 are where naive conversions fail
    axes = rng.normal(size=(20, 3))
    axes /= np.linalg.norm(axes, axis=1, keepdims=True)
    q180 = np.concatenate([np.zeros((20, 1)), axes], axis=1)
    q_near = np.concatenate([np.full((5, 1), 1e-9), axes[:5]], axis=1)
    eye = np.array([[1.0, 0, 0, 0]])
    q_all = np.concatenate([q, q180, q_near, eye, -q[:3]])
    back = g.rotmat_to_quat(g.quat_to_rotmat(q_all))
    assert np.all(back[:, 0] >= 0)
    np.testing.assert_allclose(np.abs(np.sum(back * g.quat_normalize(q_all), axis=1)), 1, atol=1e-9)
    np.testing.assert_allclose(g.quat_to_rotmat(back), g.quat_to_rotmat(q_all), atol=1e-12)
    # single matrix in, single quaternion out, canonical sign
    np.testing.assert_allclose(g.rotmat_to_quat(g.quat_to_rotmat(-q[0])), g.quat_canonical(q[0]))


def test_rotmat_to_quat_matches_scipy():
    R = Rotation.random(100, random_state=3).as_matrix()
    ours = g.rotmat_to_quat(R)
    ref = g.quat_canonical(np.roll(Rotation.from_matrix(R).as_quat(), 1, axis=-1))
    np.testing.assert_allclose(ours, ref, atol=1e-10)


def test_quat_multiply_conjugate_and_canonical():
    rng = np.random.default_rng(2)
    a, b = random_quats(rng, 10), random_quats(rng, 10)
    ab = g.quat_multiply(a, b)
    np.testing.assert_allclose(
        g.quat_to_rotmat(ab), g.quat_to_rotmat(a) @ g.quat_to_rotmat(b), atol=1e-12
    )
    ident = g.quat_multiply(a, g.quat_conjugate(a))
    np.testing.assert_allclose(ident, np.tile([1.0, 0, 0, 0], (10, 1)), atol=1e-12)
    c = g.quat_canonical(-a)
    assert np.all(c[:, 0] >= 0)
    np.testing.assert_allclose(np.abs(c), np.abs(a), atol=1e-12)
    assert np.allclose(g.quat_canonical([0, -1, 0, 0]), [0, 1, 0, 0])


def test_tum_order_conversion():
    q = np.array([0.1, 0.2, 0.3, 0.9])  # TUM: qx qy qz qw
    wxyz = g.quat_xyzw_to_wxyz(q)
    np.testing.assert_array_equal(wxyz, [0.9, 0.1, 0.2, 0.3])
    np.testing.assert_array_equal(g.quat_wxyz_to_xyzw(wxyz), q)
    batch = np.tile(q, (3, 1))
    np.testing.assert_array_equal(g.quat_xyzw_to_wxyz(batch)[:, 0], 0.9)


def test_se3_compose_inverse_identity():
    rng = np.random.default_rng(4)
    R = Rotation.random(6, random_state=4).as_matrix()
    t = rng.normal(size=(6, 3))
    T = g.se3(R, t)
    assert T.shape == (6, 4, 4)
    np.testing.assert_allclose(
        g.se3_compose(T, g.se3_inverse(T)), np.tile(np.eye(4), (6, 1, 1)), atol=1e-12
    )
    np.testing.assert_allclose(g.se3_inverse(T[0]), np.linalg.inv(T[0]), atol=1e-12)
    np.testing.assert_allclose(g.se3_compose(T[0], T[1]), T[0] @ T[1])
    # transforming by A then B equals transforming by B @ A
    pts = rng.normal(size=(10, 3))
    np.testing.assert_allclose(
        g.transform_points(T[1], g.transform_points(T[0], pts)),
        g.transform_points(g.se3_compose(T[1], T[0]), pts),
        atol=1e-12,
    )
    with pytest.raises(ValueError, match="batch shape"):
        g.se3(R, t[:2])


def test_pose_from_quat_t_and_rotation_angle():
    q = [np.cos(np.radians(30) / 2), np.sin(np.radians(30) / 2), 0, 0]
    T = g.pose_from_quat_t(q, [1, 2, 3])
    np.testing.assert_allclose(T[:3, 3], [1, 2, 3])
    assert g.rotation_angle_deg(T[:3, :3]) == pytest.approx(30.0, abs=1e-10)
    R = Rotation.random(20, random_state=5)
    np.testing.assert_allclose(
        g.rotation_angle_deg(R.as_matrix()), np.degrees(R.magnitude()), atol=1e-9
    )
    assert g.rotation_angle_deg(np.diag([1.0, -1, -1])) == pytest.approx(180.0)
    tiny = g.rotation_angle_deg(g.so3_exp([1e-9, 0, 0]))
    assert tiny == pytest.approx(np.degrees(1e-9), rel=1e-6)


def test_skew_exp_log():
    rng = np.random.default_rng(6)
    v, u = rng.normal(size=3), rng.normal(size=3)
    np.testing.assert_allclose(g.skew(v) @ u, np.cross(v, u), atol=1e-12)
    w = rng.normal(size=(30, 3))
    w *= (rng.uniform(0, np.pi - 1e-3, size=30) / np.linalg.norm(w, axis=1))[:, None]
    np.testing.assert_allclose(g.so3_exp(w), Rotation.from_rotvec(w).as_matrix(), atol=1e-12)
    np.testing.assert_allclose(g.so3_log(g.so3_exp(w)), w, atol=1e-9)
    np.testing.assert_allclose(g.so3_exp(np.zeros(3)), np.eye(3))
    np.testing.assert_allclose(g.so3_log(np.eye(3)), np.zeros(3), atol=1e-15)
    tiny = np.array([1e-10, -2e-10, 3e-10])
    np.testing.assert_allclose(g.so3_log(g.so3_exp(tiny)), tiny, rtol=1e-6, atol=0)
    # at 180 degrees the axis is recovered up to sign
    w_pi = np.array([0.0, 0.0, np.pi])
    assert np.allclose(np.abs(g.so3_log(g.so3_exp(w_pi))), [0, 0, np.pi])


def test_look_at_opencv_axes():
    eye, target = np.array([0.0, 0.0, 1.5]), np.array([4.0, 0.0, 1.5])
    T_wc = g.look_at(eye, target)
    R = T_wc[:3, :3]
    np.testing.assert_allclose(R[:, 2], [1, 0, 0], atol=1e-12)  # forward = +x world
    np.testing.assert_allclose(R[:, 0], [0, -1, 0], atol=1e-12)  # right = -y world
    np.testing.assert_allclose(R[:, 1], [0, 0, -1], atol=1e-12)  # down = -z world
    assert np.linalg.det(R) == pytest.approx(1.0)
    # the target projects to the principal point; a point above it projects higher (smaller v)
    K = np.array([[500.0, 0, 320], [0, 500, 240], [0, 0, 1]])
    uv, z = g.project_points(K, g.se3_inverse(T_wc), np.array([target, target + [0, 0, 1]]))
    np.testing.assert_allclose(uv[0], [320, 240], atol=1e-9)
    assert z[0] == pytest.approx(4.0) and uv[1, 1] < 240
    with pytest.raises(ValueError, match="parallel"):
        g.look_at([0, 0, 0], [0, 0, 5])
    with pytest.raises(ValueError, match="coincide"):
        g.look_at([1, 1, 1], [1, 1, 1])


def make_alignment_problem(rng, n=200, scale=1.0):
    R = Rotation.random(random_state=int(rng.integers(1 << 30))).as_matrix()
    t = rng.normal(size=3) * 5
    est = rng.normal(size=(n, 3)) * [3.0, 2.0, 1.0]
    ref = scale * est @ R.T + t
    return est, ref, R, t


def test_umeyama_recovers_known_similarity_from_noisy_points():
    rng = np.random.default_rng(7)
    est, ref, R, t = make_alignment_problem(rng, n=500, scale=2.5)
    ref_noisy = ref + rng.normal(scale=0.01, size=ref.shape)
    R_hat, t_hat, s_hat = g.umeyama_alignment(est, ref_noisy, with_scale=True)
    assert g.rotation_angle_deg(R_hat.T @ R) < 0.05
    np.testing.assert_allclose(t_hat, t, atol=0.01)
    assert s_hat == pytest.approx(2.5, rel=1e-3)
    aligned = g.apply_alignment(R_hat, t_hat, s_hat, est)
    assert np.sqrt(np.mean(np.sum((aligned - ref_noisy) ** 2, axis=1))) < 0.03


def test_umeyama_rigid_exact_and_scale_one():
    rng = np.random.default_rng(8)
    est, ref, R, t = make_alignment_problem(rng, n=3)
    R_hat, t_hat, s_hat = g.umeyama_alignment(est, ref)
    assert s_hat == 1.0
    np.testing.assert_allclose(R_hat, R, atol=1e-9)
    np.testing.assert_allclose(t_hat, t, atol=1e-9)
    # without scale, a scaled copy still yields a proper rotation and s = 1
    R2, _, s2 = g.umeyama_alignment(est, 3 * ref)
    assert s2 == 1.0 and np.linalg.det(R2) == pytest.approx(1.0)


def test_umeyama_reflection_returns_proper_rotation():
    rng = np.random.default_rng(9)
    est = rng.normal(size=(50, 3))
    ref = est * [1.0, 1.0, -1.0]  # a mirror image: the unconstrained fit is a reflection
    R, t, s = g.umeyama_alignment(est, ref, with_scale=True)
    assert np.linalg.det(R) == pytest.approx(1.0)
    np.testing.assert_allclose(R @ R.T, np.eye(3), atol=1e-12)
    # a planar mirror (all z = 0) is exactly reachable by a rotation about the plane
    planar = est.copy()
    planar[:, 2] = 0
    mirrored = planar * [1.0, -1.0, 1.0]
    R, t, s = g.umeyama_alignment(planar, mirrored)
    assert np.linalg.det(R) == pytest.approx(1.0)
    np.testing.assert_allclose(g.apply_alignment(R, t, s, planar), mirrored, atol=1e-9)


@pytest.mark.parametrize(
    "est, ref, match",
    [
        (np.zeros((2, 3)), np.zeros((2, 3)), "at least 3 points"),
        (np.ones((5, 3)), np.ones((5, 3)), "degenerate"),
        (np.outer(np.arange(6.0), [1, 2, 3]), np.outer(np.arange(6.0), [3, 2, 1]), "collinear"),
        (np.array([[0, 0, 0], [1, 0, 0], [np.nan, 1, 0]]), np.eye(3), "NaN or inf"),
        (np.array([[0, 0, 0], [1, 0, 0], [np.inf, 1, 0]]), np.eye(3), "NaN or inf"),
        (np.zeros((4, 3)), np.zeros((5, 3)), "shape mismatch"),
        (np.zeros((4, 2)), np.zeros((4, 2)), r"\(N, 3\)"),
    ],
)
def test_umeyama_degenerate_inputs_raise(est, ref, match):
    with pytest.raises(ValueError, match=match):
        g.umeyama_alignment(est, ref)


def test_project_points_matches_cv2():
    rng = np.random.default_rng(10)
    K = np.array([[525.0, 0, 319.5], [0, 520.0, 239.5], [0, 0, 1]])
    T_wc = g.look_at([2.0, -3.0, 1.2], [0.0, 0.0, 0.8])
    T_cw = g.se3_inverse(T_wc)
    pts = rng.uniform(-1, 1, size=(40, 3)) + [0, 0, 0.8]
    uv, z = g.project_points(K, T_cw, pts)
    rvec, _ = cv2.Rodrigues(T_cw[:3, :3])
    uv_cv, _ = cv2.projectPoints(pts, rvec, T_cw[:3, 3], K, np.zeros(5))
    np.testing.assert_allclose(uv, uv_cv.reshape(-1, 2), atol=1e-6)
    np.testing.assert_allclose(z, g.transform_points(T_cw, pts)[:, 2])
    assert np.all(z > 0)


def test_backproject_inverts_projection():
    rng = np.random.default_rng(11)
    K = np.array([[400.0, 0, 160], [0, 410.0, 120], [0, 0, 1]])
    pc = rng.uniform([-1, -1, 0.5], [1, 1, 6], size=(25, 3))
    uv, z = g.project_points(K, np.eye(4), pc)
    np.testing.assert_allclose(g.backproject(K, uv, z), pc, atol=1e-12)
    np.testing.assert_allclose(g.backproject(K, [160, 120], 2.0), [0, 0, 2.0])
    with pytest.raises(ValueError, match="depths"):
        g.backproject(K, uv, z[:3])
