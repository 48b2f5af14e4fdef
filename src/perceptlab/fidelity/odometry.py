"""A small RGB-D visual odometry: the black box whose fidelity paper 003 estimates.

The Tango is closed; this stand-in fails for the reason a feature-based tracker fails:
it needs corners. Per frame: ORB keypoints and descriptors (OpenCV), brute-force Hamming
matching with Lowe's ratio test against a previous frame (the current keyframe: the last
frame at which tracking was re-anchored, so a hover does not integrate per-frame noise),
the matched keypoints lifted to 3D with that frame's depth, and the current camera pose
solved by PnP inside RANSAC (EPnP hypotheses, Levenberg-Marquardt refinement on the
inliers). When too few inliers remain (a blank white sheet fills the view) or the step is
implausible, a fallback propagates the pose: constant velocity (the last good inter-frame
motion), optionally with the rotation from the gyroscope, and the next frame becomes the
keyframe. Poses are reported in the odometry's own start frame (the first camera),
unaligned, as Tango's are.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import cv2
import numpy as np

from perceptlab.fidelity.formats import Trajectory
from perceptlab.geometry import rotation_angle_deg, rotmat_to_quat, se3_inverse, so3_exp
from perceptlab.notebook import check_choice, check_range


def _rigid(T: np.ndarray) -> np.ndarray:
    """T with its rotation block projected back onto SO(3) (nearest rotation, by SVD):
    long chains of products drift off it, and the closed-form inverse assumes R^T R = I."""
    U, _, Vt = np.linalg.svd(T[:3, :3])
    out = T.copy()
    out[:3, :3] = U @ np.diag([1.0, 1.0, np.linalg.det(U @ Vt)]) @ Vt
    return out


@dataclass
class TrackInfo:
    """What happened at one frame: keypoints, ratio-test matches, PnP inliers, and whether
    the pose came from PnP (``tracked``) or from the fallback."""

    n_keypoints: int
    n_matches: int
    n_inliers: int
    tracked: bool


@dataclass
class RGBDOdometry:
    """Frame-to-frame RGB-D odometry (ORB + PnP/RANSAC on the previous depth).

    K: (3, 3) intrinsics in pixels. n_features: ORB budget per frame. ratio: Lowe ratio.
    ransac_px: RANSAC reprojection threshold (px). min_inliers: fewer -> fallback.
    depth_range: (near, far) m of usable depth. max_flow: matches moving farther than this
    many image widths per second are dropped (a search window, as trackers use).
    max_speed (m/s) / max_turn_rate_deg (deg/s): a PnP step faster than these (twice a
    quadcopter's fastest motion here) is rejected as a bad fit. Rates use the frame
    timestamps (1/30 s between frames when none are given).
    keyframe_ratio: new keyframe when the inliers fall below this share of those of the
    first frame tracked against it.
    fallback: "constant_velocity" | "gyro" (rotation from integrated gyroscope, translation
    at constant velocity) | "hold" (stay put). seed: OpenCV's RANSAC random state.
    """

    K: np.ndarray
    n_features: int = 500
    ratio: float = 0.8
    ransac_px: float = 2.0
    min_inliers: int = 15
    depth_range: tuple[float, float] = (0.2, 6.0)
    max_flow: float = 4.0
    max_speed: float = 2.4
    max_turn_rate_deg: float = 180.0
    keyframe_ratio: float = 0.6
    fallback: str = "constant_velocity"
    seed: int = 0
    _state: dict = field(default_factory=dict, repr=False)

    def __post_init__(self):
        self.K = np.asarray(self.K, np.float64)
        if self.K.shape != (3, 3):
            raise ValueError(f"RGBDOdometry: K must be (3, 3), got {self.K.shape}")
        check_choice("fallback", self.fallback, ("constant_velocity", "gyro", "hold"))
        check_range("n_features", self.n_features, 10, 100000, integer=True)
        check_range("ratio", self.ratio, 0.1, 1.0)
        check_range("min_inliers", self.min_inliers, 4, 100000, integer=True)
        self._orb = None  # built on the first frame: its border depends on the image size
        self._matcher = cv2.BFMatcher(cv2.NORM_HAMMING)
        self.reset()

    def reset(self) -> None:
        """Forget the previous frame; the next frame defines the start frame."""
        self._state = {"T_0c": np.eye(4), "prev": None, "vel": np.eye(4), "t": None}

    def _lift(self, kp_xy: np.ndarray, depth: np.ndarray):
        """3D points (camera frame) of keypoints with a valid depth; (M, 3), mask (N,)."""
        h, w = depth.shape
        u = np.clip(np.round(kp_xy[:, 0]).astype(int), 0, w - 1)
        v = np.clip(np.round(kp_xy[:, 1]).astype(int), 0, h - 1)
        z = depth[v, u].astype(np.float64)
        ok = (z > self.depth_range[0]) & (z < self.depth_range[1])
        x = (kp_xy[ok, 0] - self.K[0, 2]) / self.K[0, 0] * z[ok]
        y = (kp_xy[ok, 1] - self.K[1, 2]) / self.K[1, 1] * z[ok]
        return np.stack([x, y, z[ok]], 1), ok

    def _pnp(self, prev, kp, des, max_disp):
        """T_cur_prev (4, 4) from matches, or None; and (n_matches, n_inliers)."""
        if des is None or prev["des"] is None or len(kp) < 4 or len(prev["kp"]) < 4:
            return None, 0, 0
        pairs = self._matcher.knnMatch(prev["des"], des, k=2)
        good = [m[0] for m in pairs if len(m) == 2 and m[0].distance < self.ratio * m[1].distance]
        if len(good) < self.min_inliers:
            return None, len(good), 0
        qi = np.array([m.queryIdx for m in good])
        ti = np.array([m.trainIdx for m in good])
        ok = prev["valid"][qi] & (np.linalg.norm(kp[ti] - prev["kp"][qi], axis=1) <= max_disp)
        if ok.sum() < self.min_inliers:
            return None, len(good), 0
        obj = prev["xyz"][prev["row"][qi[ok]]]
        img = kp[ti[ok]]
        cv2.setRNGSeed(self.seed)
        found, rvec, tvec, inl = cv2.solvePnPRansac(
            obj,
            img,
            self.K,
            None,
            iterationsCount=100,
            reprojectionError=self.ransac_px,
            confidence=0.99,
            flags=cv2.SOLVEPNP_EPNP,
        )
        n_in = 0 if inl is None else len(inl)
        if not found or n_in < self.min_inliers:
            return None, len(good), n_in
        inl = inl[:, 0]
        rvec, tvec = cv2.solvePnPRefineLM(obj[inl], img[inl], self.K, None, rvec, tvec)
        T = np.eye(4)
        T[:3, :3] = cv2.Rodrigues(rvec)[0]
        T[:3, 3] = tvec[:, 0]
        return T, len(good), n_in

    def track(
        self,
        gray: np.ndarray,
        depth: np.ndarray,
        t: float | None = None,
        gyro: np.ndarray | None = None,
    ) -> tuple[np.ndarray, TrackInfo]:
        """Process one frame: gray (H, W) uint8, depth (H, W) float m (0 = none).

        Matches against the current keyframe (not the previous frame, so that a hover
        does not accumulate per-frame noise); a new keyframe is taken when fewer than
        ``keyframe_ratio`` of the keyframe's inliers survive, or after a fallback.
        ``gyro`` (M, 4) rows ``t wx wy wz`` in the *camera* frame since the last frame
        (used by the "gyro" fallback). Returns the camera-to-start pose T_0c (4, 4).
        """
        if gray.ndim != 2 or gray.dtype != np.uint8:
            raise ValueError(f"track: gray must be (H, W) uint8, got {gray.dtype} {gray.shape}")
        if depth.shape != gray.shape:
            raise ValueError(f"track: depth {depth.shape} and gray {gray.shape} differ in shape")
        if self._orb is None:
            # ORB's 31-px patch and border suit 320+ px images; small ones get a smaller
            # patch so the border does not eat the view.
            patch = int(np.clip(round(31 * gray.shape[1] / 320), 11, 31))
            self._orb = cv2.ORB_create(
                nfeatures=self.n_features, edgeThreshold=patch, patchSize=patch
            )
        kps, des = self._orb.detectAndCompute(gray, None)
        kp = np.array([k.pt for k in kps], np.float64).reshape(-1, 2)
        st = self._state
        info = TrackInfo(len(kp), 0, 0, False)
        new_kf = st["prev"] is None
        if new_kf:
            info.tracked = True
        else:
            kf = st["prev"]
            dt = 1 / 30 if t is None or st["t"] is None else max(t - st["t"], 1e-3)
            dt_kf = 1 / 30 if t is None or kf["t"] is None else max(t - kf["t"], 1e-3)
            T_ck, info.n_matches, info.n_inliers = self._pnp(
                kf, kp, des, self.max_flow * gray.shape[1] * dt_kf
            )
            T = None if T_ck is None else _rigid(kf["T_0k"] @ se3_inverse(T_ck))
            if T is not None:
                step = _rigid(se3_inverse(st["T_0c"]) @ T)
                if (
                    np.linalg.norm(step[:3, 3]) > self.max_speed * dt
                    or rotation_angle_deg(step[:3, :3]) > self.max_turn_rate_deg * dt
                ):
                    T = None  # implausible jump: a degenerate fit on a few clustered points
            if T is not None:
                info.tracked = True
                st["vel"] = step
                if kf["n_ref"] is None:
                    kf["n_ref"] = info.n_inliers  # the keyframe's reference count
                new_kf = info.n_inliers < self.keyframe_ratio * kf["n_ref"]
            else:
                T = _rigid(st["T_0c"] @ self._fallback_step(gyro))
                new_kf = True
            st["T_0c"] = T
        if new_kf:
            xyz, valid = self._lift(kp, depth)
            st["prev"] = {
                "kp": kp,
                "des": des,
                "xyz": xyz,
                "valid": valid,
                "row": np.cumsum(valid) - 1,
                "T_0k": st["T_0c"].copy(),
                "n_ref": None,
                "t": t,
            }
        st["t"] = t
        return st["T_0c"].copy(), info

    def _fallback_step(self, gyro) -> np.ndarray:
        if self.fallback == "hold":
            return np.eye(4)
        step = self._state["vel"].copy()
        if self.fallback == "gyro" and gyro is not None and len(gyro) >= 2:
            dt = np.diff(gyro[:, 0])
            w = 0.5 * (gyro[1:, 1:] + gyro[:-1, 1:])
            R = np.eye(3)
            for wi, dti in zip(w, dt):
                R = R @ so3_exp(wi * dti)
            step[:3, :3] = R
        return step

    def run(self, frames, progress: bool = False) -> tuple[Trajectory, list[TrackInfo]]:
        """Track an iterable of ``(t, gray, depth)``; the estimate as a Trajectory."""
        self.reset()
        ts, poses, infos = [], [], []
        it = frames
        if progress:
            from tqdm.auto import tqdm

            it = tqdm(frames, desc="odometry")
        for t, gray, depth in it:
            T, info = self.track(gray, depth, t)
            ts.append(t), poses.append(T), infos.append(info)
        P = np.array(poses).reshape(-1, 4, 4)
        return Trajectory(
            np.array(ts, float), P[:, :3, 3], rotmat_to_quat(P[:, :3, :3]).reshape(-1, 4)
        ), infos


def run_on_sequence(seq, progress: bool = False, **kw) -> tuple[Trajectory, list[TrackInfo]]:
    """Run :class:`RGBDOdometry` on a loaded :class:`~perceptlab.fidelity.formats.Sequence`."""
    vo = RGBDOdometry(seq.intrinsics.K, **kw)
    frames = ((seq.frame_t[i], seq.gray(i), seq.depth(i)) for i in range(len(seq)))
    return vo.run(frames, progress=progress)
