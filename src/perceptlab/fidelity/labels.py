"""Error-rate labels (paper 003, section 2.2) and an alignment-free variant.

The paper's label: the estimate (Tango; here our odometry) is put in the ground-truth
(VICON) frame by one least-squares rigid fit over the whole sequence; the per-timestamp
error vector, its norm, and the finite difference of the norm over time give one label per
image: the rate of change of the error magnitude, in m/s. Its sign during a blank stretch
depends on where the whole-sequence fit put the error, not on what the camera sees.

The alignment-free label of the same meaning (:func:`rpe_rate`): the translational relative
pose error (RPE, as defined by the TUM benchmark and evo) over a short window centred on
each image, divided by the window's length: how fast the estimate drifts from the truth
around that image, in m/s, never negative and independent of any global alignment.
"""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path

import numpy as np

from perceptlab.fidelity.formats import Trajectory, TumFormatError, associate
from perceptlab.geometry import apply_alignment, umeyama_alignment


@dataclass(frozen=True)
class ErrorRateLabels:
    """Labels of one sequence; every array has one row per associated estimate pose.

    t (N,) s; est_index, gt_index (N,) rows of the two trajectories; gt_xyz, est_xyz
    (unaligned), aligned_xyz (N, 3) m; error_xyz = aligned - gt (N, 3) m; error_norm (N,)
    m; rate (N,) m/s = d|e|/dt (the paper's label); rate_xyz (N, 3) m/s = d|e_axis|/dt;
    rate_mean_axes (N,) their mean over x, y, z (the label the paper's SVR used,
    section 3.2); rpe_rate (N,) m/s the alignment-free drift rate of :func:`rpe_rate`;
    R (3, 3), t_align (3,), scale: the alignment est -> gt.
    """

    t: np.ndarray
    est_index: np.ndarray
    gt_index: np.ndarray
    gt_xyz: np.ndarray
    est_xyz: np.ndarray
    aligned_xyz: np.ndarray
    error_xyz: np.ndarray
    error_norm: np.ndarray
    rate: np.ndarray
    rate_xyz: np.ndarray
    rate_mean_axes: np.ndarray
    rpe_rate: np.ndarray
    R: np.ndarray
    t_align: np.ndarray
    scale: float

    def __len__(self) -> int:
        return len(self.t)

    @property
    def ate_rmse(self) -> float:
        """Absolute trajectory error after alignment, RMSE over poses (m)."""
        return float(np.sqrt(np.mean(np.sum(self.error_xyz**2, axis=1))))


def finite_difference(t, x) -> np.ndarray:
    """d x / d t at every sample: central differences inside, one-sided at the two ends.

    ``t`` (N,) strictly increasing s, ``x`` (N,) or (N, k); returns the same shape as x.
    Non-uniform spacing is handled (second-order accurate, as numpy.gradient).
    """
    t = np.asarray(t, float)
    if len(t) < 2:
        raise ValueError(f"finite_difference: need at least 2 samples, got {len(t)}")
    return np.gradient(np.asarray(x, float), t, axis=0)


def rpe_rate(t, est_T: np.ndarray, gt_T: np.ndarray, window_s: float = 1.0) -> np.ndarray:
    """Translational RPE growth (N,) m/s over a window of ``window_s`` s centred on each pose.

    ``t`` (N,) s, ``est_T`` and ``gt_T`` (N, 4, 4) associated camera poses (each in its own
    world frame). For pose k with i, j the poses half a window before and after (clipped
    to the sequence), E = (G_i^-1 G_j)^-1 (P_i^-1 P_j) and the label is |trans(E)| / (t_j -
    t_i): evo's RPE with delta = the window, per unit time. No alignment is involved.
    """
    t = np.asarray(t, float)
    n = len(t)
    if n < 2 or est_T.shape != (n, 4, 4) or gt_T.shape != (n, 4, 4):
        raise ValueError(
            f"rpe_rate: need N >= 2 times and (N, 4, 4) poses, got {n}, "
            f"{np.shape(est_T)}, {np.shape(gt_T)}"
        )
    if not window_s > 0:
        raise ValueError(f"parameter 'window_s' must be > 0, got {window_s}")
    i = np.clip(np.searchsorted(t, t - window_s / 2, side="left"), 0, n - 1)
    j = np.clip(np.searchsorted(t, t + window_s / 2, side="right") - 1, 0, n - 1)
    same = i == j
    j = np.where(same, np.minimum(i + 1, n - 1), j)
    i = np.where(same & (j == i), np.maximum(j - 1, 0), i)
    rel_est = _inv(est_T[i]) @ est_T[j]
    rel_gt = _inv(gt_T[i]) @ gt_T[j]
    E = _inv(rel_gt) @ rel_est
    return np.linalg.norm(E[:, :3, 3], axis=1) / (t[j] - t[i])


def _inv(T: np.ndarray) -> np.ndarray:
    """Inverses (N, 4, 4) of rigid transforms (N, 4, 4), in closed form."""
    Rt = np.transpose(T[:, :3, :3], (0, 2, 1))
    out = np.zeros_like(T)
    out[:, :3, :3] = Rt
    out[:, :3, 3] = -np.einsum("nij,nj->ni", Rt, T[:, :3, 3])
    out[:, 3, 3] = 1.0
    return out


def error_rate_labels(
    estimate: Trajectory,
    groundtruth: Trajectory,
    max_dt: float = 0.02,
    with_scale: bool = False,
    min_pairs: int = 10,
    rpe_window_s: float = 1.0,
) -> ErrorRateLabels:
    """Associate, align (Umeyama, whole sequence), and differentiate the error (section 2.2).

    ``max_dt`` (s): nearest-timestamp association tolerance. ``with_scale``: a similarity
    instead of a rigid fit (for monocular estimates; the Tango, like an RGB-D odometry,
    is metric, so the paper's fit is rigid). A degenerate estimate (all poses on a point or
    a line) is aligned by its centroid alone. Raises :class:`TumFormatError` naming both
    files when fewer than ``min_pairs`` timestamps associate. ``rpe_window_s``: the
    window of the alignment-free label (:func:`rpe_rate`).
    """
    ie, ig = associate(estimate.t, groundtruth.t, max_dt)
    if len(ie) < max(min_pairs, 3):
        raise TumFormatError(
            estimate.source or "estimate",
            None,
            f"only {len(ie)} timestamps associate with "
            f"{groundtruth.source or 'ground truth'} within {max_dt} s; "
            f"need at least {max(min_pairs, 3)} to align",
        )
    est, gt, t = estimate.xyz[ie], groundtruth.xyz[ig], estimate.t[ie]
    try:
        R, ta, s = umeyama_alignment(est, gt, with_scale=with_scale)
    except ValueError as exc:
        if "degenerate" not in str(exc):
            raise
        # An estimate that never moved (or moved on a line) fixes no rotation: align the
        # centroids only, so a stuck odometry still gets labels (its error is the motion).
        R, s = np.eye(3), 1.0
        ta = gt.mean(0) - est.mean(0)
    aligned = apply_alignment(R, ta, s, est)
    err = aligned - gt
    norm = np.linalg.norm(err, axis=1)
    rate = finite_difference(t, norm)
    rate_xyz = finite_difference(t, np.abs(err))
    rpe = rpe_rate(t, estimate.poses()[ie], groundtruth.poses()[ig], rpe_window_s)
    return ErrorRateLabels(
        t,
        ie,
        ig,
        gt,
        est,
        aligned,
        err,
        norm,
        rate,
        rate_xyz,
        rate_xyz.mean(axis=1),
        rpe,
        R,
        ta,
        float(s),
    )


def labels_from_files(estimate_path, groundtruth_path, **kw) -> ErrorRateLabels:
    """:func:`error_rate_labels` of two TUM trajectory files."""
    from perceptlab.fidelity.formats import read_trajectory

    return error_rate_labels(
        read_trajectory(Path(estimate_path)), read_trajectory(Path(groundtruth_path)), **kw
    )
