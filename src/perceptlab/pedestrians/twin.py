"""The skeleton twin (paper 002, section 4.1): people doing the six actions, seen by a camera.

No pixels are rendered: the twin runs the body kinematics of :mod:`perceptlab.sim.body`,
projects the OpenPose-18 joints (Figure 3.8) with a pinhole camera and then behaves like a
2D pose detector: pixel noise that grows with the person's size in the image, a confidence
that drops with that noise, and missing joints (score 0, coordinates 0, as OpenPose writes
them) when a joint leaves the image, when a face point turns away from the camera (the far
ear of a profile view) or at random (occlusion, detector misses). It also keeps the ground
truth the notebook scores against: each head's facing direction in the camera frame and
each body centroid in the world.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from perceptlab.geometry import look_at, se3_inverse
from perceptlab.pedestrians.motion import ACTIONS, ActionStyle, action_pose, travel_speed
from perceptlab.pedestrians.tracking import COCO_SIGMAS
from perceptlab.sim.body import OPENPOSE18, body_joints, keypoints
from perceptlab.sim.camera import PinholeCamera

IMAGE_SIZE = (640, 480)
HFOV_DEG = 70.0
FPS = 10.0
_FACE = {
    name: OPENPOSE18.index(name)
    for name in ("nose", "right_eye", "left_eye", "right_ear", "left_ear")
}
# a face point is seen when its outward normal is turned at least this far towards the camera
_FACE_VISIBLE_DOT = {
    "nose": 0.3,
    "right_eye": 0.1,
    "left_eye": 0.1,
    "right_ear": 0.2,
    "left_ear": 0.2,
}


# the detector errs like COCO's annotators: face points about three times more precisely
# than hips (per-keypoint spreads of the keypoint similarity, Lin et al. 2014)
_COCO_SIGMAS = COCO_SIGMAS


@dataclass(frozen=True)
class DetectorNoise:
    """How the keypoint source errs: pixel noise of joint j is ``scale * sigma_j * h`` with
    h the person's height in the image and sigma_j COCO's per-keypoint constant; the
    chance a joint is missed; whether turned-away face points are dropped."""

    scale: float = 0.15
    drop_prob: float = 0.04
    self_occlusion: bool = True


@dataclass
class Capture:
    """P people over T frames, as a pose detector would report them, plus the truth.

    keypoints         (T, P, 18, 3) pixel x, y and confidence (OpenPose-18 order; 0 = missing)
    actions           P action names
    person_ids        P integer ids (stable over the clip, like a tracker's)
    K, image_size     intrinsics (3, 3) and (width, height) in pixels
    T_cw              (4, 4) world-to-camera pose (OpenCV axes)
    head_forward_cam  (T, P, 3) unit facing direction of each head in the camera frame
    centroid_world    (T, P, 3) mean of neck and hips (the thesis's centroid, section 4.5), m
    heights           P standing heights (m)
    """

    keypoints: np.ndarray
    actions: list[str]
    person_ids: list[int]
    K: np.ndarray
    image_size: tuple[int, int]
    T_cw: np.ndarray
    head_forward_cam: np.ndarray
    centroid_world: np.ndarray
    heights: list[float] = field(default_factory=list)
    fps: float = FPS


def _camera_pose(rng, distance: float, target=(0.0, 0.0, 0.9)) -> np.ndarray:
    az = rng.uniform(0, 2 * np.pi)
    h = rng.uniform(0.8, 2.5)
    eye = np.array([distance * np.cos(az), distance * np.sin(az), h])
    tgt = np.asarray(target, float) + [0.0, 0.0, rng.uniform(-0.2, 0.2)]
    return se3_inverse(look_at(eye, tgt))


def _face_visibility(j: dict, eye_w: np.ndarray) -> dict[str, bool]:
    head = j["head"]
    out = {}
    for name, thr in _FACE_VISIBLE_DOT.items():
        n = j[name] - head
        n = n / np.linalg.norm(n)
        ray = j[name] - eye_w
        ray = ray / np.linalg.norm(ray)
        out[name] = float(n @ ray) < thr
    return out


def observe(
    joints_seq: list[list[dict]],
    camera: PinholeCamera,
    T_cw: np.ndarray,
    rng: np.random.Generator,
    noise: DetectorNoise = DetectorNoise(),
) -> np.ndarray:
    """Detector-like 2D keypoints (T, P, 18, 3) from 3D joints ``joints_seq[t][p]``."""
    T, P = len(joints_seq), len(joints_seq[0]) if joints_seq else 0
    out = np.zeros((T, P, 18, 3))
    eye_w = se3_inverse(T_cw)[:3, 3]
    for t in range(T):
        for p in range(P):
            j = joints_seq[t][p]
            uv, z = camera.project(T_cw, keypoints(j, OPENPOSE18))
            ok = (z > 0.1) & np.all(np.isfinite(uv), axis=1)
            top, bottom = camera.project(T_cw, np.stack([j["head"], j["left_ankle"]]))[0][:, 1]
            h_px = abs(bottom - top) if np.isfinite(top + bottom) else 100.0
            sig = noise.scale * _COCO_SIGMAS[:, None] * max(h_px, 10.0)
            err = rng.normal(0.0, 1.0, size=(18, 2)) * sig
            xy = uv + err
            conf = 0.9 - 0.2 * np.linalg.norm(err / np.maximum(sig, 1e-9), axis=1)
            conf = np.clip(conf + rng.normal(0, 0.04, 18), 0.05, 1.0)
            ok &= (xy[:, 0] >= 0) & (xy[:, 0] < camera.width)
            ok &= (xy[:, 1] >= 0) & (xy[:, 1] < camera.height)
            ok &= rng.random(18) >= noise.drop_prob
            if noise.self_occlusion:
                for name, seen in _face_visibility(j, eye_w).items():
                    ok[_FACE[name]] &= seen
            out[t, p, ok, :2] = xy[ok]
            out[t, p, ok, 2] = conf[ok]
    return out


def simulate(
    actions: list[str],
    rng: np.random.Generator,
    n_frames: int,
    *,
    fps: float = FPS,
    spread: float = 0.0,
    distance: tuple[float, float] = (4.0, 12.0),
    noise: DetectorNoise = DetectorNoise(),
    image_size=IMAGE_SIZE,
    hfov_deg: float = HFOV_DEG,
    fixed_headings=None,
    fixed_centres=None,
) -> Capture:
    """One clip of ``len(actions)`` people (one action each) seen by one camera.

    People start within ``spread`` metres of the origin (a single person: near it) with
    random headings; moving people's paths are centred on their start so they cross the
    view. The camera stands ``distance`` m away (drawn uniformly, widened so the longest
    path fits), at 0.8-2.5 m height, from any azimuth, looking at the group.
    ``fixed_headings`` (rad) and ``fixed_centres`` ((x, y) m, the middle of each path)
    fix those per person instead of drawing them (:func:`crossing_scene` uses it).
    """
    for a in actions:
        if a not in ACTIONS:
            raise ValueError(f"action must be one of {ACTIONS}, got {a!r}")
    if n_frames < 1:
        raise ValueError(f"n_frames must be >= 1, got {n_frames}")
    cam = PinholeCamera.from_fov(image_size[0], image_size[1], hfov_deg)
    duration = n_frames / fps
    styles, starts, headings = [], [], []
    for i, a in enumerate(actions):
        st = ActionStyle.sample(a, rng)
        heading = rng.uniform(0, 2 * np.pi)
        r, th = spread * np.sqrt(rng.random()), rng.uniform(0, 2 * np.pi)
        centre = np.array([r * np.cos(th), r * np.sin(th)]) + rng.normal(0, 0.3, 2)
        if fixed_headings is not None:
            heading = float(fixed_headings[i])
        if fixed_centres is not None:
            centre = np.asarray(fixed_centres[i], float)
        half = 0.5 * travel_speed(st) * duration
        starts.append(centre - half * np.array([np.cos(heading), np.sin(heading)]))
        styles.append(st)
        headings.append(heading)
    longest = max(travel_speed(s) * duration for s in styles)
    d = rng.uniform(*distance) + spread + 0.6 * longest
    T_cw = _camera_pose(rng, d)
    joints_seq = [
        [
            body_joints(s.shape, action_pose(s, t / fps, h, p0))
            for s, h, p0 in zip(styles, headings, starts)
        ]
        for t in range(n_frames)
    ]
    kp = observe(joints_seq, cam, T_cw, rng, noise)
    R = T_cw[:3, :3]
    fwd = np.array([[(j["nose"] - j["head"]) @ R.T for j in row] for row in joints_seq])
    fwd /= np.linalg.norm(fwd, axis=-1, keepdims=True)
    cen = np.array(
        [[(j["neck"] + j["left_hip"] + j["right_hip"]) / 3 for j in row] for row in joints_seq]
    )
    return Capture(
        kp,
        list(actions),
        list(range(len(actions))),
        cam.K,
        tuple(image_size),
        T_cw,
        fwd,
        cen,
        [s.shape.height for s in styles],
        fps,
    )


def crossing_scene(
    rng: np.random.Generator,
    n_frames: int,
    n_people: int = 2,
    gait: str = "walking",
    noise: DetectorNoise = DetectorNoise(),
) -> Capture:
    """People whose paths cross in the middle of the clip: ``n_people`` doing ``gait``
    along headings spread evenly over a half turn (two people: head-on), each path
    centred within 0.4 m of the origin, so in the image they meet and pass each other
    (the hard case of a tracker)."""
    if n_people < 2:
        raise ValueError(f"a crossing needs at least 2 people, got {n_people}")
    base = rng.uniform(0, 2 * np.pi)
    step = np.pi if n_people == 2 else np.pi / n_people
    headings = [base + k * step for k in range(n_people)]
    centres = rng.uniform(-0.4, 0.4, size=(n_people, 2))
    return simulate(
        [gait] * n_people,
        rng,
        n_frames,
        spread=1.0,
        distance=(3.0, 6.0),
        noise=noise,
        fixed_headings=headings,
        fixed_centres=centres,
    )
