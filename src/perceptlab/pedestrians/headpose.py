"""Head pose by Perspective-n-Point from five facial keypoints (paper 002, section 4.4).

The five OpenPose face points (nose, eyes, ears; Figure 4.11) are matched to a generic
3D face and ``cv2.solvePnP`` with ``SOLVEPNP_SQPNP`` (the thesis's choice, section 4.4.2)
finds the rotation R and translation t from the face frame to the camera. The camera
matrix is built from the image size as the thesis (after Mallick) does: focal length =
image width, principal point = image centre, no distortion.

Missing keypoints (the rule): a face point is used when its confidence is at least
``min_confidence`` (0.1). With at least ``min_points`` (4) points PnP runs on those; with
fewer there is no estimate (None): two points do not fix a rotation, and three (a profile:
nose, one eye, one ear) admit up to four poses, so SQPNP's pick is often the wrong one
(notebook 07 shows the error by number of points). A solution that puts the head
behind the camera, or points that nearly coincide (SQPNP refuses them), give None too.
Nothing is tuned to a particular image.

Face frame of the generic model: x forward (out of the face), y to the person's left,
z up, origin at the head centre, metres (rounded adult averages: eyes 6.4 cm apart, ears
15 cm apart, nose tip 10 cm ahead of the ear line).
"""

from __future__ import annotations

import cv2
import numpy as np

FACE_KEYPOINTS = {"nose": 0, "right_eye": 14, "left_eye": 15, "right_ear": 16, "left_ear": 17}
GENERIC_FACE_3D = {
    "nose": (0.100, 0.0, -0.005),
    "right_eye": (0.080, -0.032, 0.030),
    "left_eye": (0.080, 0.032, 0.030),
    "right_ear": (-0.005, -0.075, 0.0),
    "left_ear": (-0.005, 0.075, 0.0),
}
# face frame of a head looking straight into the camera, expressed in camera axes
_FRONTAL = np.array([[0.0, 0.0, -1.0], [1.0, 0.0, 0.0], [0.0, -1.0, 0.0]]).T


def camera_matrix(image_size) -> np.ndarray:
    """Thesis camera matrix (3, 3) from (width, height): f = width, centre of the image."""
    w, h = image_size
    return np.array([[w, 0.0, w / 2], [0.0, w, h / 2], [0.0, 0.0, 1.0]])


def _euler_zyx(R: np.ndarray) -> tuple[float, float, float]:
    """(yaw about z, pitch about y, roll about x) in degrees with R = Rz Ry Rx."""
    pitch = np.arcsin(np.clip(-R[2, 0], -1, 1))
    yaw = np.arctan2(R[1, 0], R[0, 0])
    roll = np.arctan2(R[2, 1], R[2, 2])
    return tuple(float(np.degrees(a)) for a in (yaw, pitch, roll))


def estimate_head_pose(
    kp: np.ndarray,
    K: np.ndarray,
    min_confidence: float = 0.1,
    min_points: int = 4,
    model=GENERIC_FACE_3D,
) -> dict | None:
    """Head pose of one person from OpenPose-18 keypoints (18, 3) and intrinsics K (3, 3).

    Returns None (see the module's missing-keypoint rule) or a dict: ``forward_cam`` (3,)
    unit facing direction in the camera frame, ``R`` (3, 3) face-to-camera rotation,
    ``t`` (3,) head centre in the camera frame (m, as far as the generic size is right),
    ``yaw_deg``/``pitch_deg``/``roll_deg`` against a head facing the camera (yaw > 0:
    turned to its left; pitch > 0: looking down), and ``points_used``.
    """
    kp = np.asarray(kp, float)
    names = [n for n, i in FACE_KEYPOINTS.items() if kp[i, 2] >= min_confidence]
    if len(names) < max(min_points, 3):
        return None
    obj = np.array([model[n] for n in names], np.float64)
    img = np.array([kp[FACE_KEYPOINTS[n], :2] for n in names], np.float64)
    try:
        ok, rvec, tvec = cv2.solvePnP(
            obj, img, np.asarray(K, np.float64), None, flags=cv2.SOLVEPNP_SQPNP
        )
    except cv2.error:  # SQPNP refuses points that (nearly) coincide: a face a pixel wide
        return None
    if not ok or tvec[2, 0] <= 0:
        return None
    R = cv2.Rodrigues(rvec)[0]
    yaw, pitch, roll = _euler_zyx(_FRONTAL.T @ R)
    return {
        "forward_cam": R[:, 0].copy(),
        "R": R,
        "t": tvec[:, 0].copy(),
        "yaw_deg": yaw,
        "pitch_deg": pitch,
        "roll_deg": roll,
        "points_used": len(names),
    }


def gaze_segment(pose: dict, K: np.ndarray, length_m: float = 0.4) -> np.ndarray:
    """Image segment (2, 2) from the head centre along the facing direction, for drawing."""
    pts = np.stack([pose["t"], pose["t"] + length_m * pose["forward_cam"]])
    uv = pts @ np.asarray(K).T
    return uv[:, :2] / uv[:, 2:3]


def direction_error_deg(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """Angle (deg) between direction vectors (..., 3)."""
    a = a / np.linalg.norm(a, axis=-1, keepdims=True)
    b = b / np.linalg.norm(b, axis=-1, keepdims=True)
    return np.degrees(np.arccos(np.clip((a * b).sum(-1), -1.0, 1.0)))


def yaw_in_camera_deg(forward_cam: np.ndarray) -> np.ndarray:
    """Facing direction's heading in the camera's x-z plane (deg; 0 = towards the camera)."""
    f = np.asarray(forward_cam)
    return np.degrees(np.arctan2(f[..., 0], -f[..., 2]))


def evaluate_head_pose(
    clips, K=None, min_confidence: float = 0.1, min_points: int = 4, stride: int = 2
) -> dict:
    """Estimate every ``stride``-th frame's head poses in clips with truth; compare with the
    twin's true facing direction. -> dict of per-estimate errors and coverage."""
    err3d, erryaw, npts, n_total = [], [], [], 0
    for c in clips:
        if c.truth is None:
            continue
        Kc = camera_matrix(c.image_size) if K is None else K
        true = c.truth["head_forward_cam"]
        for t in range(0, c.keypoints.shape[0], stride):
            for p in range(c.keypoints.shape[1]):
                n_total += 1
                est = estimate_head_pose(c.keypoints[t, p], Kc, min_confidence, min_points)
                if est is None:
                    continue
                err3d.append(float(direction_error_deg(est["forward_cam"], true[t, p])))
                d = yaw_in_camera_deg(est["forward_cam"]) - yaw_in_camera_deg(true[t, p])
                erryaw.append(float(abs((d + 180) % 360 - 180)))
                npts.append(est["points_used"])
    return {
        "direction_error_deg": np.asarray(err3d),
        "yaw_error_deg": np.asarray(erryaw),
        "points_used": np.asarray(npts),
        "n_people": n_total,
        "coverage": len(err3d) / max(n_total, 1),
    }
