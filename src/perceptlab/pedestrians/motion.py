"""Procedural motion of the thesis's six actions (paper 002, section 4.1.1).

Each action is a small parametric gait: a phase ``phi = 2 pi f t`` drives hip and knee
flexion, arm swing and elbow bend; a forward speed moves the body; a torso lean and a
vertical bounce separate walking, jogging and running the way the gait itself does
(cadence, amplitude, lean and speed grow together, and their ranges overlap between
neighbouring actions, so jogging and running are confusable as they are on video).
Skateboarding glides sideways on a board and pushes off with the back leg every few
seconds; sitting lowers the pelvis to a seat; standing sways and shifts weight.
Every person also looks around (slow head yaw and pitch), which the head pose part of
the notebook needs as ground truth. Angles in radians, lengths in metres, time in s.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from perceptlab.sim.body import BodyPose, BodyShape

ACTIONS = ("standing", "sitting", "walking", "jogging", "running", "skateboarding")

# Abduction in perceptlab.sim.body is positive outwards, away from the midline.
_OUT = 1.0
_ARMS_HANG = (_OUT * 0.1, _OUT * 0.1)

# (cadence Hz, speed in body heights per s, hip amp, knee amp, arm amp, elbow bend, lean, bounce m)
_GAITS = {
    "walking": (0.9, 0.75, 0.38, 1.0, 0.30, 0.25, 0.04, 0.0),
    "jogging": (1.25, 1.45, 0.52, 1.45, 0.50, 1.20, 0.12, 0.03),
    "running": (1.45, 2.3, 0.72, 1.85, 0.75, 1.45, 0.22, 0.06),
}


@dataclass(frozen=True)
class ActionStyle:
    """One person's way of doing an action: random scale factors drawn once per clip."""

    action: str
    shape: BodyShape
    tempo: float = 1.0  # cadence multiplier
    amplitude: float = 1.0  # joint amplitude multiplier
    speed: float = 1.0  # speed multiplier
    phase: float = 0.0  # gait phase at t = 0 (rad)
    look_freq: float = 0.15  # head scan frequency (Hz)
    look_amp: float = 0.6  # head yaw amplitude (rad)
    look_pitch: float = 0.15  # head pitch amplitude (rad)
    look_phase: float = 0.0

    @classmethod
    def sample(cls, action: str, rng: np.random.Generator) -> ActionStyle:
        """A random body (height 1.5-1.95 m) and a random style of ``action``."""
        if action not in ACTIONS:
            raise ValueError(f"action must be one of {ACTIONS}, got {action!r}")
        shape = BodyShape(height=float(rng.uniform(1.5, 1.95)), build=float(rng.uniform(0.85, 1.2)))
        return cls(
            action,
            shape,
            tempo=float(rng.uniform(0.85, 1.15)),
            amplitude=float(rng.uniform(0.8, 1.2)),
            speed=float(rng.uniform(0.8, 1.2)),
            phase=float(rng.uniform(0, 2 * np.pi)),
            look_freq=float(rng.uniform(0.05, 0.3)),
            look_amp=float(rng.uniform(0.1, 1.0)),
            look_pitch=float(rng.uniform(0.0, 0.35)),
            look_phase=float(rng.uniform(0, 2 * np.pi)),
        )


def _head(style: ActionStyle, t: float) -> tuple[float, float]:
    w = 2 * np.pi * style.look_freq * t + style.look_phase
    return style.look_amp * np.sin(w), style.look_pitch * np.sin(0.7 * w + 1.0)


def _gait_pose(style: ActionStyle, t: float, heading: float, start) -> BodyPose:
    f, v, hip, knee, arm, elbow, lean, bounce = _GAITS[style.action]
    f, a = f * style.tempo, style.amplitude
    phi = 2 * np.pi * f * t + style.phase
    hips = tuple(a * hip * np.sin(phi + k * np.pi) for k in (0, 1))
    # knee bends most in mid-swing, when the hip passes neutral on its way forward
    knees = tuple(0.05 + a * knee * max(0.0, np.cos(phi + k * np.pi)) ** 1.5 for k in (0, 1))
    arms = tuple(-a * arm * np.sin(phi + k * np.pi) for k in (0, 1))
    dist = v * style.speed * style.shape.height * t
    pos = (start[0] + dist * np.cos(heading), start[1] + dist * np.sin(heading))
    hy, hp = _head(style, t)
    return BodyPose(
        position=pos,
        yaw=heading,
        torso_pitch=lean * a,
        head_yaw=hy,
        head_pitch=hp,
        hip_flex=hips,
        knee_flex=knees,
        shoulder_flex=arms,
        shoulder_abd=_ARMS_HANG,
        elbow_flex=(elbow, elbow),
        ground_z=bounce * abs(np.sin(2 * phi)),
        torso_yaw=0.08 * a * np.sin(phi),
    )


def _skate_pose(style: ActionStyle, t: float, heading: float, start) -> BodyPose:
    period = 2.6 / style.tempo
    u = ((t + style.phase / (2 * np.pi) * period) % period) / period  # 0..1 through a cycle
    push = u < 0.35
    s = np.sin(np.pi * u / 0.35) if push else 0.0  # 0 -> 1 -> 0 over the push stroke
    a = style.amplitude
    # glide: sideways stance on the board, knees soft, arms a little out;
    # push: turn to face the way of travel, back leg strokes backwards, front knee bends
    turn = (np.pi / 2) * (1.0 - s)
    yaw = heading + turn
    hips = (0.15, 0.15) if not push else (0.25 * s, -0.6 * a * s)
    knees = (0.3, 0.3) if not push else (0.3 + 0.5 * s, 0.2 + 0.3 * s)
    speed = 3.0 * style.speed * (0.8 + 0.2 * np.cos(2 * np.pi * u))
    dist = speed * t
    pos = (start[0] + dist * np.cos(heading), start[1] + dist * np.sin(heading))
    hy, hp = _head(style, t)
    return BodyPose(
        position=pos,
        yaw=yaw,
        torso_yaw=-0.6 * (1.0 - s),
        torso_pitch=0.1 + 0.15 * s,
        head_yaw=hy + 0.5 * (1.0 - s),
        head_pitch=hp,
        hip_flex=hips,
        knee_flex=knees,
        shoulder_flex=(0.1 * s, -0.2 * s),
        shoulder_abd=(_OUT * 0.35, _OUT * 0.35),
        elbow_flex=(0.3, 0.3),
        ground_z=0.1,
    )


def action_pose(style: ActionStyle, t: float, heading: float = 0.0, start=(0.0, 0.0)) -> BodyPose:
    """The pose of a person doing ``style.action`` at time ``t`` (s).

    ``heading`` (rad, about world z) is the direction of travel for the moving actions and
    the facing direction for standing and sitting; ``start`` (x, y) is the position at t = 0.
    """
    act = style.action
    if act in _GAITS:
        return _gait_pose(style, t, heading, start)
    if act == "skateboarding":
        return _skate_pose(style, t, heading, start)
    hy, hp = _head(style, t)
    sway = 0.03 * np.sin(2 * np.pi * 0.3 * style.tempo * t + style.phase)
    if act == "standing":
        shift = 0.08 * style.amplitude * np.sin(2 * np.pi * 0.12 * t + style.phase)
        return BodyPose(
            position=tuple(start),
            yaw=heading,
            torso_pitch=sway,
            head_yaw=hy,
            head_pitch=hp,
            hip_abd=(_OUT * (0.05 + shift), _OUT * (0.05 - shift)),
            knee_flex=(0.05 + max(shift, 0), 0.05 + max(-shift, 0)),
            shoulder_flex=(0.05, 0.05),
            shoulder_abd=_ARMS_HANG,
            elbow_flex=(0.15, 0.15),
        )
    if act == "sitting":
        seat = 0.26 * style.shape.height * (0.95 + 0.1 * style.amplitude)
        fidget = 0.1 * np.sin(2 * np.pi * 0.2 * t + style.phase)
        return BodyPose(
            position=tuple(start),
            yaw=heading,
            torso_pitch=-0.1 + sway,
            head_yaw=hy,
            head_pitch=hp,
            hip_flex=(1.45 + fidget, 1.45 - fidget),
            knee_flex=(1.5, 1.5),
            shoulder_flex=(0.5, 0.5),
            shoulder_abd=_ARMS_HANG,
            elbow_flex=(0.9, 0.9),
            pelvis_height=seat,
        )
    raise ValueError(f"action must be one of {ACTIONS}, got {act!r}")


def travel_speed(style: ActionStyle) -> float:
    """Mean forward speed (m/s) of a style; 0 for the static actions."""
    if style.action in _GAITS:
        return _GAITS[style.action][1] * style.speed * style.shape.height
    if style.action == "skateboarding":
        return 3.0 * style.speed
    return 0.0
