"""Articulated people built from capsules, shared by the person, warehouse and pedestrian twins.

A :class:`BodyShape` fixes segment lengths as fractions of the standing height
(rounded anthropometric proportions after Winter, *Biomechanics and Motor Control of
Human Movement*), a :class:`BodyPose` holds joint angles in radians, and
:func:`body_joints` runs the forward kinematics to named 3D joints in the world frame
(z up, metres). :func:`body_primitives` dresses the joints in capsules and a head sphere.
The keypoint layouts of the datasets (COCO-17, OpenPose-18) are lists of joint names.

Body frame: x forward (the way the pelvis faces), y to the body's left, z up.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from perceptlab.sim.primitives import Capsule, Sphere

JOINTS = (
    "pelvis",
    "neck",
    "head",
    "nose",
    "left_eye",
    "right_eye",
    "left_ear",
    "right_ear",
    "left_shoulder",
    "right_shoulder",
    "left_elbow",
    "right_elbow",
    "left_wrist",
    "right_wrist",
    "left_hip",
    "right_hip",
    "left_knee",
    "right_knee",
    "left_ankle",
    "right_ankle",
    "left_toe",
    "right_toe",
)

COCO17 = (
    "nose",
    "left_eye",
    "right_eye",
    "left_ear",
    "right_ear",
    "left_shoulder",
    "right_shoulder",
    "left_elbow",
    "right_elbow",
    "left_wrist",
    "right_wrist",
    "left_hip",
    "right_hip",
    "left_knee",
    "right_knee",
    "left_ankle",
    "right_ankle",
)

OPENPOSE18 = (
    "nose",
    "neck",
    "right_shoulder",
    "right_elbow",
    "right_wrist",
    "left_shoulder",
    "left_elbow",
    "left_wrist",
    "right_hip",
    "right_knee",
    "right_ankle",
    "left_hip",
    "left_knee",
    "left_ankle",
    "right_eye",
    "left_eye",
    "right_ear",
    "left_ear",
)


@dataclass(frozen=True)
class BodyShape:
    """Standing ``height`` (m) and ``build`` (girth multiplier, 1 = average)."""

    height: float = 1.75
    build: float = 1.0

    def length(self, name: str) -> float:
        """Length in m of the segment ``name`` (e.g. ``"thigh"``, ``"forearm"``, ``"head_r"``).

        A fixed fraction of the standing height; ``head_r`` is the head's radius and
        ``shoulder_w``/``hip_w`` are full widths. An unknown name raises ``KeyError``.
        """
        fractions = {
            "hip": 0.53,
            "thigh": 0.245,
            "shank": 0.246,
            "ankle": 0.039,
            "torso": 0.29,
            "neck": 0.05,
            "head_r": 0.065,
            "upper_arm": 0.186,
            "forearm": 0.146,
            "shoulder_w": 0.24,
            "hip_w": 0.17,
            "foot": 0.1,
        }
        return fractions[name] * self.height


@dataclass
class BodyPose:
    """Where the body is and how its joints are bent (radians; 0 = standing, arms down).

    ``yaw`` turns the whole body about world z (0 faces +x). ``torso_yaw`` turns the
    upper body against the pelvis, ``torso_pitch`` leans it forward. Leg and arm angles
    are (left, right) pairs: flexion moves the limb forward, abduction sideways away from
    the midline, knee and elbow flexion bend the lower segment. ``pelvis_height`` None puts
    the lower foot on the floor; a number (m) places the pelvis there (sitting on a seat).
    """

    position: tuple[float, float] = (0.0, 0.0)
    yaw: float = 0.0
    torso_yaw: float = 0.0
    torso_pitch: float = 0.0
    head_yaw: float = 0.0
    head_pitch: float = 0.0
    hip_flex: tuple[float, float] = (0.0, 0.0)
    hip_abd: tuple[float, float] = (0.0, 0.0)
    knee_flex: tuple[float, float] = (0.0, 0.0)
    shoulder_flex: tuple[float, float] = (0.0, 0.0)
    shoulder_abd: tuple[float, float] = (0.1, 0.1)
    elbow_flex: tuple[float, float] = (0.1, 0.1)
    pelvis_height: float | None = None
    ground_z: float = 0.0
    extra: dict = field(default_factory=dict)


def _rz(a):
    c, s = np.cos(a), np.sin(a)
    return np.array([[c, -s, 0], [s, c, 0], [0, 0, 1]])


def _ry(a):  # positive angle tips +z towards +x (forward lean / forward swing of a hanging limb)
    c, s = np.cos(a), np.sin(a)
    return np.array([[c, 0, s], [0, 1, 0], [-s, 0, c]])


def _rx(a):  # positive angle tips -z towards +y
    c, s = np.cos(a), np.sin(a)
    return np.array([[1, 0, 0], [0, c, -s], [0, s, c]])


def body_joints(shape: BodyShape, pose: BodyPose) -> dict[str, np.ndarray]:
    """Forward kinematics: named joint positions (3,) in the world frame, metres.

    ``head`` is the centre of the head sphere; the face keypoints (nose, eyes, ears)
    sit on its surface and turn with ``head_yaw`` on top of ``torso_yaw``.
    """
    L = shape.length
    j: dict[str, np.ndarray] = {"pelvis": np.zeros(3)}
    down = np.array([0.0, 0.0, -1.0])
    for i, side in enumerate(("left", "right")):
        sgn = 1.0 if side == "left" else -1.0
        hip = np.array([0.0, sgn * L("hip_w") / 2, 0.0])
        R_thigh = _ry(-pose.hip_flex[i]) @ _rx(sgn * pose.hip_abd[i])
        knee = hip + R_thigh @ down * L("thigh")
        R_shank = R_thigh @ _ry(pose.knee_flex[i])
        ankle = knee + R_shank @ down * L("shank")
        toe = ankle + R_shank @ np.array([L("foot"), 0.0, -L("ankle")])
        j[f"{side}_hip"], j[f"{side}_knee"], j[f"{side}_ankle"], j[f"{side}_toe"] = (
            hip,
            knee,
            ankle,
            toe,
        )
    R_torso = _rz(pose.torso_yaw) @ _ry(pose.torso_pitch)
    up = R_torso @ np.array([0.0, 0.0, 1.0])
    j["neck"] = up * L("torso")
    for i, side in enumerate(("left", "right")):
        sgn = 1.0 if side == "left" else -1.0
        sh = j["neck"] + R_torso @ np.array([0.0, sgn * L("shoulder_w") / 2, -0.03 * shape.height])
        R_up = R_torso @ _ry(-pose.shoulder_flex[i]) @ _rx(sgn * pose.shoulder_abd[i])
        el = sh + R_up @ down * L("upper_arm")
        wr = el + R_up @ _ry(-pose.elbow_flex[i]) @ down * L("forearm")
        j[f"{side}_shoulder"], j[f"{side}_elbow"], j[f"{side}_wrist"] = sh, el, wr
    R_head = R_torso @ _rz(pose.head_yaw) @ _ry(pose.head_pitch)
    r = L("head_r")
    head = j["neck"] + up * (L("neck") + r)
    j["head"] = head
    j["nose"] = head + R_head @ np.array([r, 0.0, 0.0])
    for side, sgn in (("left", 1.0), ("right", -1.0)):
        j[f"{side}_eye"] = head + R_head @ (np.array([0.85, sgn * 0.35, 0.3]) * r)
        j[f"{side}_ear"] = head + R_head @ np.array([0.0, sgn * r, 0.1 * r])

    R_world = _rz(pose.yaw)
    pts = {k: R_world @ v for k, v in j.items()}
    if pose.pelvis_height is None:
        lowest = min(
            min(pts["left_toe"][2], pts["right_toe"][2]),
            min(pts["left_ankle"][2], pts["right_ankle"][2]) - L("ankle"),
        )
        lift = pose.ground_z - lowest
    else:
        lift = pose.ground_z + pose.pelvis_height
    offset = np.array([pose.position[0], pose.position[1], lift])
    return {k: v + offset for k, v in pts.items()}


_BONES = (  # (joint a, joint b, radius as a fraction of height)
    ("left_hip", "right_hip", 0.055),
    ("pelvis", "neck", 0.075),
    ("left_shoulder", "right_shoulder", 0.05),
    ("neck", "head", 0.03),
    ("left_shoulder", "left_elbow", 0.03),
    ("right_shoulder", "right_elbow", 0.03),
    ("left_elbow", "left_wrist", 0.025),
    ("right_elbow", "right_wrist", 0.025),
    ("left_hip", "left_knee", 0.045),
    ("right_hip", "right_knee", 0.045),
    ("left_knee", "left_ankle", 0.035),
    ("right_knee", "right_ankle", 0.035),
    ("left_ankle", "left_toe", 0.025),
    ("right_ankle", "right_toe", 0.025),
)


def body_primitives(
    joints: dict[str, np.ndarray],
    shape: BodyShape,
    class_id: int,
    instance_id: int,
    color=(180, 140, 120),
) -> list:
    """Capsules for the torso and limbs and a sphere for the head, all with one id pair."""
    prims = [
        Capsule(
            joints[a],
            joints[b],
            f * shape.height * (shape.build if f > 0.03 else 1.0),
            color,
            class_id,
            instance_id,
        )
        for a, b, f in _BONES
    ]
    prims.append(Sphere(joints["head"], shape.length("head_r"), color, class_id, instance_id))
    return prims


def keypoints(joints: dict[str, np.ndarray], layout=COCO17) -> np.ndarray:
    """Joint positions (len(layout), 3) in the order of a keypoint layout."""
    return np.stack([joints[name] for name in layout])
