"""Warehouse aisles for the paper-001 twin (section 3.2): floor, markings, racks, pallets,
boxes, forklifts and workers, seen by a robot-mounted RGB-D camera.

World frame: z up, metres; the robot stands at the origin and looks along +y. The camera
sits ``CAMERA_HEIGHT`` m above the floor, pitched slightly down (an L515 on a MiR100).
"""

from __future__ import annotations

from dataclasses import dataclass, replace

import numpy as np

from perceptlab.geometry import look_at, se3_inverse
from perceptlab.sim import Box, Rectangle
from perceptlab.sim import textures as tx
from perceptlab.sim.body import COCO17, BodyPose, BodyShape, body_joints, body_primitives
from perceptlab.sim.body import keypoints as layout_keypoints

# class ids of the twin (0 = background / no hit)
WALL, FLOOR, REFLECTIVE, MARKING, RACK, PALLET, BOX, FORKLIFT, PERSON = 1, 2, 3, 4, 5, 6, 7, 8, 9
FREE_SPACE_CLASSES = (FLOOR, REFLECTIVE, MARKING)  # the visible floor is free space
CAMERA_HEIGHT = 1.0  # m
CAMERA_PITCH_DEG = 6.0  # downwards
PERSON_INSTANCE0 = 1000  # persons get instance ids 1000, 1001, ...
MIN_CLEARANCE = 0.55  # m: no joint of a worker comes closer to the camera centre than this


def camera_pose(height: float = CAMERA_HEIGHT, pitch_deg: float = CAMERA_PITCH_DEG):
    """World-to-camera ``T_cw`` (4, 4) of the robot camera at the origin looking along +y."""
    eye = np.array([0.0, 0.0, height])
    target = eye + np.array([0.0, 10.0, -10.0 * np.tan(np.deg2rad(pitch_deg))])
    return se3_inverse(look_at(eye, target))


@dataclass
class Worker:
    """One person of the scene: shape, pose, 3D joints and the COCO-17 keypoints (17, 3)."""

    instance_id: int
    shape: BodyShape
    pose: BodyPose
    joints: dict
    keypoints3d: np.ndarray


def _box(center, size, color, cls, inst, yaw=0.0, texture=None):
    c, s = np.cos(yaw), np.sin(yaw)
    R = np.array([[c, -s, 0], [s, c, 0], [0, 0, 1]])
    return Box(
        np.asarray(center, float),
        np.asarray(size, float),
        R,
        texture if texture is not None else tx.solid(color),
        cls,
        inst,
    )


def _floor(rng, half_width: float, length: float, inst: int) -> list:
    """Floor of varied texture, painted lane markings and reflective (no-return) patches."""
    kind = rng.integers(3)
    base = rng.integers(90, 170)
    tint = np.clip(base + rng.integers(-25, 25, 3), 30, 230)
    if kind == 0:
        tex = tx.value_noise(rng, colors=(tint * 0.7, tint), size_m=(2.0, 2.0))
    elif kind == 1:
        tex = tx.checker(4, tint * 0.8, tint, px=16, size_m=(2.4, 2.4))  # tiles
    else:
        tex = tx.solid(tint)  # polished concrete
    prims = [
        Rectangle(
            (0, length / 2 - 1, 0), (1, 0, 0), (0, 1, 0), (2 * half_width, length), tex, FLOOR, inst
        )
    ]
    yellow = tx.solid((225, 190, 40))
    for k, x in enumerate((-1, 1)):  # lane lines along the aisle
        lane = x * rng.uniform(1.0, 1.6)
        for y0 in np.arange(-1.0, length - 1, 4.0):  # short pieces keep screen bounds tight
            prims.append(
                Rectangle(
                    (lane, y0 + 2.0, 0.002),
                    (1, 0, 0),
                    (0, 1, 0),
                    (0.1, 4.0),
                    yellow,
                    MARKING,
                    inst + 1 + k,
                )
            )
    for k in range(rng.integers(0, 3)):  # crossing markings
        y = rng.uniform(2, 15)
        prims.append(
            Rectangle(
                (0, y, 0.002),
                (1, 0, 0),
                (0, 1, 0),
                (2.6, 0.12),
                tx.solid((235, 235, 235)),
                MARKING,
                inst + 3 + k,
            )
        )
    for k in range(rng.integers(1, 4)):  # glossy patches: the depth camera gets no return
        size = rng.uniform(0.5, 2.0, 2)
        c = (rng.uniform(-1.5, 1.5), rng.uniform(1.0, 10.0), 0.001)
        shine = int(rng.integers(200, 245))
        prims.append(
            Rectangle(
                c,
                (1, 0, 0),
                (0, 1, 0),
                tuple(size),
                tx.solid((shine, shine, shine - 5)),
                REFLECTIVE,
                inst + 6 + k,
            )
        )
    return prims


def _rack_row(rng, x_face: float, side: int, inst: int) -> list:
    """A row of pallet racks along y whose aisle-side face is at ``x = x_face``."""
    depth = 1.1
    xc = x_face + side * depth / 2
    orange, blue = (210, 100, 30), (40, 70, 150)
    prims, y = [], rng.uniform(-0.5, 1.5)
    for z in (1.3, 2.6):  # long shelf beams over the whole row
        prims.append(_box((xc, 11.0, z), (depth, 24.0, 0.12), orange, RACK, inst))
    while y < 22:
        bay = rng.uniform(2.4, 3.0)
        prims.append(_box((x_face + side * 0.05, y, 1.6), (0.1, 0.1, 3.2), blue, RACK, inst))
        for z in (0.0, 1.36):  # pallets with a load, some bays left empty
            if rng.random() < 0.6:
                px = (xc, y + bay / 2 + rng.uniform(-0.3, 0.3), z + 0.075)
                h = rng.uniform(0.5, 1.0)
                prims.append(
                    _box(
                        (px[0], px[1], z + 0.075 + h / 2),
                        (0.8, 1.2, h + 0.15),
                        None,
                        BOX,
                        inst + 2,
                        texture=tx.random_texture(rng, (0.6, 0.6)),
                    )
                )
        y += bay
    return prims


def _forklift(rng, x: float, y: float, yaw: float, inst: int) -> list:
    """A forklift-like obstacle: body, mast and two tines close to the floor."""
    c, s = np.cos(yaw), np.sin(yaw)
    fwd, left = np.array([c, s, 0.0]), np.array([-s, c, 0.0])
    base = np.array([x, y, 0.0])
    col = (230, 170, 20) if rng.random() < 0.5 else (200, 40, 30)
    prims = [
        _box(base + [0, 0, 0.7], (1.8, 1.1, 1.2), col, FORKLIFT, inst, yaw),
        _box(base + [0, 0, 1.6] - 0.3 * fwd, (0.6, 0.9, 0.6), (40, 40, 40), FORKLIFT, inst, yaw),
    ]
    for sgn in (-1, 1):
        prims.append(
            _box(
                base + 1.0 * fwd + sgn * 0.3 * left + [0, 0, 1.1],
                (0.08, 0.08, 2.2),
                (60, 60, 60),
                FORKLIFT,
                inst,
                yaw,
            )
        )
        prims.append(
            _box(
                base + 1.6 * fwd + sgn * 0.3 * left + [0, 0, 0.05],
                (1.1, 0.1, 0.05),
                (70, 70, 70),
                FORKLIFT,
                inst,
                yaw,
            )
        )
    return prims


def random_worker(rng, position, instance_id: int) -> Worker:
    """A worker standing or walking at ``position`` (x, y), random size, pose and heading."""
    shape = BodyShape(float(rng.uniform(1.55, 1.95)), float(rng.uniform(0.85, 1.2)))
    swing = rng.uniform(0, 0.5)
    pose = BodyPose(
        position=(float(position[0]), float(position[1])),
        yaw=float(rng.uniform(-np.pi, np.pi)),
        torso_pitch=float(rng.uniform(0, 0.25)),
        head_yaw=float(rng.uniform(-0.5, 0.5)),
        hip_flex=(swing, -swing),
        knee_flex=(rng.uniform(0, 0.4), rng.uniform(0, 0.4)),
        shoulder_flex=(-swing, swing),
        shoulder_abd=(rng.uniform(0.05, 0.5), rng.uniform(0.05, 0.5)),
        elbow_flex=(rng.uniform(0, 1.2), rng.uniform(0, 1.2)),
    )
    joints = body_joints(shape, pose)
    return Worker(instance_id, shape, pose, joints, layout_keypoints(joints, COCO17))


def keep_clear(worker: Worker, eye, min_clearance: float = MIN_CLEARANCE) -> Worker:
    """Move ``worker`` straight away from the robot until no joint is within
    ``min_clearance`` m of the camera centre ``eye`` (3,).

    A worker placed 0.5 m away can otherwise swing an arm into the lens: a frame filled
    by one limb, no depth return at all (the L515 sees nothing under 0.25 m) and a
    "distance" of a few centimetres, outside the paper's 0.5-12 m. No random numbers are
    drawn, so the rest of the scene is unchanged.
    """
    eye = np.asarray(eye, float)
    pos = np.asarray(worker.pose.position, float)
    direction = pos / max(np.linalg.norm(pos), 1e-9)
    for _ in range(20):
        joints = np.array(list(worker.joints.values()))
        gap = min_clearance - np.linalg.norm(joints - eye, axis=1).min()
        if gap <= 0:
            break
        pos = pos + direction * (gap + 0.02)
        pose = replace(worker.pose, position=(float(pos[0]), float(pos[1])))
        joints_d = body_joints(worker.shape, pose)
        worker = Worker(
            worker.instance_id, worker.shape, pose, joints_d, layout_keypoints(joints_d, COCO17)
        )
    return worker


def warehouse_scene(
    rng: np.random.Generator, n_workers: int | None = None, hfov_deg: float = 56.0
) -> tuple[list, list[Worker]]:
    """Primitives of one aisle scene and its workers.

    Workers are placed at distances 0.5-12 m and at bearings up to a few degrees beyond
    the half field of view ``hfov_deg / 2``, so some are very close, at the image edge or
    partly out of frame; some stand between racks, where the uprights and loads hide them.
    No joint comes within ``MIN_CLEARANCE`` of the camera (:func:`keep_clear`).
    """
    half_aisle = rng.uniform(1.6, 2.6)
    prims = _floor(rng, half_aisle + 6, 26.0, 10)
    for side in (-1, 1):
        prims += _rack_row(rng, side * half_aisle, side, 100 + 50 * (side > 0))
    wall = tx.random_texture(rng, (3.0, 3.0))
    prims.append(Rectangle((0, 24.5, 4), (1, 0, 0), (0, 0, 1), (20, 8), wall, WALL, 5))
    n_fork = rng.integers(0, 2)
    for k in range(n_fork):
        prims += _forklift(
            rng,
            rng.uniform(-1, 1) * half_aisle * 0.5,
            rng.uniform(4, 14),
            rng.uniform(-np.pi, np.pi),
            300 + k,
        )
    for k in range(rng.integers(0, 4)):  # loose boxes and pallets in the aisle
        x, y = rng.uniform(-half_aisle + 0.4, half_aisle - 0.4), rng.uniform(2, 16)
        if rng.random() < 0.5:
            prims.append(
                _box(
                    (x, y, 0.075),
                    (1.2, 0.8, 0.15),
                    (150, 115, 70),
                    PALLET,
                    400 + k,
                    rng.uniform(0, np.pi),
                )
            )
        else:
            s = rng.uniform(0.3, 0.7, 3)
            prims.append(
                _box(
                    (x, y, s[2] / 2),
                    s,
                    None,
                    BOX,
                    400 + k,
                    rng.uniform(0, np.pi),
                    tx.random_texture(rng, (0.5, 0.5)),
                )
            )
    workers = []
    n = int(rng.integers(1, 5)) if n_workers is None else n_workers
    for k in range(n):
        dist = rng.uniform(0.5, 12.0)
        bearing = np.deg2rad(rng.uniform(-1, 1) * (hfov_deg / 2 + 6))
        x, y = dist * np.sin(bearing), dist * np.cos(bearing)
        if rng.random() < 0.2:  # between the racks, partly hidden
            x = np.sign(x + 1e-9) * (half_aisle + rng.uniform(0.0, 0.5))
        w = keep_clear(random_worker(rng, (x, y), PERSON_INSTANCE0 + k), (0.0, 0.0, CAMERA_HEIGHT))
        color = tuple(
            int(c)
            for c in rng.choice(
                [(230, 200, 40), (240, 120, 30), (60, 90, 160), (90, 90, 90), (40, 120, 60)]
            )
        )
        prims += body_primitives(w.joints, w.shape, PERSON, w.instance_id, color)
        workers.append(w)
    return prims, workers
