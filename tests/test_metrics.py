import numpy as np
import pytest
import sklearn.metrics as skm
from scipy import stats
from scipy.spatial.transform import Rotation

from perceptlab import metrics as m


def test_rmse_and_relative_rmse_known_answers():
    y = np.array([1.0, -1.0, 1.0, -1.0])
    assert m.rmse(y, y + 0.5) == pytest.approx(0.5)
    assert m.rmse([[0, 0], [0, 0]], [[3, 4], [0, 0]]) == pytest.approx(np.sqrt(25 / 4))
    # zero prediction -> exactly 1 (paper 003's "nominal")
    assert m.relative_rmse(y, np.zeros(4)) == pytest.approx(1.0)
    # denominator is sqrt(mean(y^2)), not the standard deviation: y = 3 + noise
    y2 = np.array([2.0, 4.0, 3.0, 3.0])
    assert m.relative_rmse(y2, y2 - 1) == pytest.approx(1 / np.sqrt(np.mean(y2**2)))
    assert m.rmse(y2, y2 - 1) == pytest.approx(np.sqrt(skm.mean_squared_error(y2, y2 - 1)))
    with pytest.raises(ValueError, match="every label is zero"):
        m.relative_rmse([0, 0], [1, 1])


def test_shape_mismatch_names_the_inputs():
    with pytest.raises(ValueError, match=r"y has shape \(3,\) but y_hat has shape \(4,\)"):
        m.rmse([1, 2, 3], [1, 2, 3, 4])
    with pytest.raises(ValueError, match="pred_mask"):
        m.iou(np.zeros((2, 2)), np.zeros((2, 3)), 1)
    with pytest.raises(ValueError, match="empty"):
        m.accuracy([], [])


def test_pearson_matches_scipy_and_eq4_differs_as_documented():
    rng = np.random.default_rng(0)
    y = rng.normal(size=500)
    y_hat = 0.3 * y + rng.normal(size=500)
    assert m.pearson_r(y, y_hat) == pytest.approx(stats.pearsonr(y, y_hat)[0], abs=1e-12)
    assert m.pearson_r(y, -y) == pytest.approx(-1.0)
    # printed Eq. 4 (with 1/N): perfect linear relation -> 1, also for a negative slope
    assert m.correlation_eq4(y, 2 * y + 1) == pytest.approx(1.0)
    assert m.correlation_eq4(y, -y) == pytest.approx(1.0)
    # by Cauchy-Schwarz it is at least |r| ...
    assert m.correlation_eq4(y, y_hat) >= abs(m.pearson_r(y, y_hat))
    # ... and for independent Gaussians it tends to E|XY| = 2/pi, not 0
    a, b = rng.normal(size=(2, 200_000))
    assert m.correlation_eq4(a, b) == pytest.approx(2 / np.pi, abs=0.01)
    assert abs(m.pearson_r(a, b)) < 0.01
    with pytest.raises(ValueError, match="constant"):
        m.pearson_r([1, 1, 1], [1, 2, 3])
    with pytest.raises(ValueError, match="constant"):
        m.correlation_eq4([1, 2, 3], [5, 5, 5])


def test_mae_max_ae_aliases():
    d_gt = np.array([1.0, 2.0, 5.0])
    d_pred = np.array([1.5, 1.0, 5.25])
    assert m.mae(d_gt, d_pred) == pytest.approx((0.5 + 1.0 + 0.25) / 3)
    assert m.mean_absolute_error(d_gt, d_pred) == pytest.approx(
        skm.mean_absolute_error(d_gt, d_pred)
    )
    assert m.max_ae(d_gt, d_pred) == pytest.approx(1.0)
    assert m.max_absolute_error(d_gt, d_pred) == pytest.approx(skm.max_error(d_gt, d_pred))


def test_linear_fit_stats_matches_scipy_linregress():
    rng = np.random.default_rng(1)
    y = rng.uniform(0.5, 8, size=300)
    y_hat = 0.93 * y + 0.25 + rng.normal(scale=0.4, size=300)
    ours = m.linear_fit_stats(y, y_hat)
    ref = stats.linregress(y, y_hat)
    assert ours["slope"] == pytest.approx(ref.slope)
    assert ours["offset"] == pytest.approx(ref.intercept)
    assert ours["r2"] == pytest.approx(ref.rvalue**2)
    exact = m.linear_fit_stats([0, 1, 2], [1, 3, 5])
    assert exact == pytest.approx({"slope": 2.0, "offset": 1.0, "r2": 1.0})


def test_classification_metrics_vs_sklearn():
    rng = np.random.default_rng(2)
    y = rng.choice(3, size=400, p=[0.7, 0.2, 0.1])
    y_hat = np.where(rng.random(400) < 0.6, y, rng.integers(0, 3, size=400))
    assert m.accuracy(y, y_hat) == pytest.approx(skm.accuracy_score(y, y_hat))
    assert m.balanced_accuracy(y, y_hat) == pytest.approx(skm.balanced_accuracy_score(y, y_hat))
    np.testing.assert_array_equal(
        m.confusion_matrix(y, y_hat, 3), skm.confusion_matrix(y, y_hat, labels=[0, 1, 2])
    )
    yb, yb_hat = (y == 1).astype(int), (y_hat == 1).astype(int)
    assert m.f1_score(yb, yb_hat) == pytest.approx(skm.f1_score(yb, yb_hat))
    assert m.f1_score(yb, yb_hat, positive=0) == pytest.approx(
        skm.f1_score(yb, yb_hat, pos_label=0)
    )
    assert m.f1_score([0, 0], [0, 0]) == 0.0
    # labels restricts the classes averaged over
    assert m.balanced_accuracy([0, 0, 1, 1], [0, 0, 0, 1], labels=[1]) == pytest.approx(0.5)
    with pytest.raises(ValueError, match="outside"):
        m.confusion_matrix([0, 3], [0, 1], 3)


def test_within_k_accuracy():
    t = [0, 1, 2, 3, 4]
    p = [0, 2, 4, 3, 1]
    assert m.within_k_accuracy(t, p, k=0) == pytest.approx(m.accuracy(t, p)) == 0.4
    assert m.within_k_accuracy(t, p, k=1) == pytest.approx(0.6)
    assert m.within_k_accuracy(t, p, k=3) == pytest.approx(1.0)
    with pytest.raises(ValueError, match="k must be"):
        m.within_k_accuracy(t, p, k=-1)


def test_angular_error_wraps():
    np.testing.assert_allclose(
        m.angular_error_deg([359, 10, 0, 90, -170], [1, 350, 180, 90, 170]), [2, 20, 180, 0, 20]
    )
    rng = np.random.default_rng(3)
    a, b = rng.uniform(-720, 720, size=(2, 1000))
    e = m.angular_error_deg(a, b)
    assert np.all((e >= 0) & (e <= 180))
    np.testing.assert_allclose(e, m.angular_error_deg(b, a))  # symmetric
    np.testing.assert_allclose(e, m.angular_error_deg(a + 360, b - 720), atol=1e-9)
    assert m.angular_mae_deg([0, 350], [10, 10]) == pytest.approx(15.0)


def test_translation_and_rotation_error():
    np.testing.assert_allclose(
        m.translation_error([[0, 0, 0], [1, 1, 1]], [[3, 4, 0], [1, 1, 1]]), [5, 0]
    )
    R1 = Rotation.random(50, random_state=4)
    R2 = Rotation.random(50, random_state=5)
    q1, q2 = R1.as_quat(), R2.as_quat()
    expected = np.degrees((R1.inv() * R2).magnitude())
    np.testing.assert_allclose(m.rotation_error_deg(q1, q2), expected, atol=1e-6)
    # sign and scale of the quaternion do not matter; identical -> 0 (no NaN from rounding)
    np.testing.assert_allclose(m.rotation_error_deg(q1, -3 * q1), 0, atol=1e-5)
    assert not np.any(np.isnan(m.rotation_error_deg(q1, q1 * (1 + 1e-16))))
    assert m.rotation_error_deg([1, 0, 0, 0], [0, 1, 0, 0]) == pytest.approx(180.0)
    with pytest.raises(ValueError, match="zero norm"):
        m.rotation_error_deg([0, 0, 0, 0], [1, 0, 0, 0])


def test_pose_rmse_eq1_is_mean_of_rotation_and_translation_rmse():
    r = np.zeros((2, 4))
    r_hat = np.full((2, 4), 0.5)
    t = np.zeros((2, 3))
    t_hat = np.array([[1.0, 1, 1], [1, 1, 1]])
    out = m.pose_rmse_eq1(r, r_hat, t, t_hat)
    assert out == pytest.approx(
        {"rotation_rmse": 0.5, "translation_rmse": 1.0, "average_rmse": 0.75}
    )
    with pytest.raises(ValueError, match="samples"):
        m.pose_rmse_eq1(r, r_hat, t[:1], t_hat[:1])


def test_iou_miou_recall_vs_sklearn():
    rng = np.random.default_rng(6)
    true = (rng.random((4, 16, 16)) < 0.6).astype(int)
    pred = np.where(rng.random(true.shape) < 0.8, true, 1 - true)
    for c in (0, 1):
        assert m.iou(pred, true, c) == pytest.approx(
            skm.jaccard_score(true.ravel(), pred.ravel(), pos_label=c)
        )
        assert m.recall(pred, true, c) == pytest.approx(
            skm.recall_score(true.ravel(), pred.ravel(), pos_label=c)
        )
    assert m.miou(pred, true) == pytest.approx(
        skm.jaccard_score(true.ravel(), pred.ravel(), average="macro")
    )
    assert m.obstacle_recall(pred, true) == m.recall(pred, true, 0)
    # known answer: 2 of 3 obstacle pixels found
    assert m.obstacle_recall([0, 0, 1, 1], [0, 0, 0, 1]) == pytest.approx(2 / 3)
    assert np.isnan(m.iou([0, 0], [0, 0], 1))
    assert m.miou([0, 0], [0, 0]) == 1.0  # class 1 absent from both is left out
    assert m.iou([[1, 1], [0, 0]], [[1, 0], [0, 0]], 1) == pytest.approx(0.5)


# Paper 001, Table 3 (mAE, mIoU, printed Delta_MTL) and the single-task networks:
# mAE 0.185 (Table 1, "Our model", all distances) and mIoU 0.859 (Table 2, YOLOv8-Seg).
TABLE3 = {
    "EW": (0.192, 0.836, -6.5),
    "DWA": (0.193, 0.833, -7.4),
    "GLS": (0.193, 0.843, -6.2),
    "RLW": (0.199, 0.794, -15.1),
    "UW": (0.187, 0.842, -3.1),
    "GradNorm": (0.191, 0.757, -15.1),
    "CAGrad": (0.189, 0.846, -3.7),
    "GradDrop": (0.197, 0.826, -10.3),
    "GradVac": (0.199, 0.799, -14.6),
    "PCGrad": (0.197, 0.826, -10.3),
}


@pytest.mark.parametrize("method", sorted(TABLE3))
def test_delta_mtl_reproduces_paper001_table3(method):
    # Every printed value agrees with Eq. 5 (sum form, percent) to the printed 0.1.
    mae_mtl, miou_mtl, printed = TABLE3[method]
    single = {"mAE": 0.185, "mIoU": 0.859}
    lower = {"mAE": True, "mIoU": False}
    got = m.delta_mtl({"mAE": mae_mtl, "mIoU": miou_mtl}, single, lower)
    assert got == pytest.approx(printed, abs=0.05 + 1e-9)
    avg = m.delta_mtl({"mAE": mae_mtl, "mIoU": miou_mtl}, single, lower, average=True)
    assert avg == pytest.approx(got / 2)


def test_delta_mtl_sign_and_keys():
    lower = {"err": True, "acc": False}
    assert m.delta_mtl({"err": 0.5, "acc": 0.5}, {"err": 1.0, "acc": 0.5}, lower) == 50.0
    assert m.delta_mtl({"err": 1.0, "acc": 0.25}, {"err": 1.0, "acc": 0.5}, lower) == -50.0
    with pytest.raises(ValueError, match="differ"):
        m.delta_mtl({"err": 1.0}, {"err": 1.0, "acc": 0.5}, lower)


def test_det_curve_known_answer_and_vs_sklearn_roc():
    scores = [0.9, 0.8, 0.8, 0.3, 0.1]
    labels = [1, 0, 1, 0, 1]
    fppf, miss = m.det_curve(scores, labels, n_frames=2)
    np.testing.assert_allclose(fppf, [0.0, 0.5, 1.0, 1.0])
    np.testing.assert_allclose(miss, [2 / 3, 1 / 3, 1 / 3, 0.0])
    # persons never proposed count as misses when n_positives is given
    _, miss6 = m.det_curve(scores, labels, n_frames=2, n_positives=6)
    assert miss6[-1] == pytest.approx(0.5)

    rng = np.random.default_rng(7)
    lab = rng.integers(0, 2, size=300)
    sc = np.round(lab * 0.5 + rng.random(300), 2)  # rounding creates ties
    fppf, miss = m.det_curve(sc, lab, n_frames=30)
    fpr, tpr, _ = skm.roc_curve(lab, sc, drop_intermediate=False)
    np.testing.assert_allclose(fppf, fpr[1:] * np.sum(lab == 0) / 30)
    np.testing.assert_allclose(miss, 1 - tpr[1:])
    assert np.all(np.diff(fppf) >= 0) and np.all(np.diff(miss) <= 0)
    with pytest.raises(ValueError, match="0 or 1"):
        m.det_curve([0.1, 0.2], [0, 2], n_frames=1)
