"""Scene builders shared by the twins: a textured room, clutter boxes, sheets on walls.

World frame: z up, metres; the room spans [0, width] x [0, depth] x [0, height].
"""

from __future__ import annotations

import numpy as np

from perceptlab.sim import textures as tx
from perceptlab.sim.primitives import Box, Rectangle

WALL, FLOOR, CEILING, CLUTTER, SHEET = 1, 2, 3, 4, 5  # class ids used by room scenes


def room(
    width: float,
    depth: float,
    height: float,
    rng: np.random.Generator,
    wall_textures=None,
    first_instance: int = 1,
) -> list[Rectangle]:
    """Floor, ceiling and four walls facing inwards, each with a feature-rich texture."""
    W, D, H = width, depth, height
    walls = [  # (centre, u, v, size): u along the wall, v up, u x v points into the room
        ((W / 2, 0, H / 2), (-1, 0, 0), (0, 0, 1), (W, H)),
        ((W / 2, D, H / 2), (1, 0, 0), (0, 0, 1), (W, H)),
        ((0, D / 2, H / 2), (0, 1, 0), (0, 0, 1), (D, H)),
        ((W, D / 2, H / 2), (0, -1, 0), (0, 0, 1), (D, H)),
    ]
    prims = []
    for i, (c, u, v, size) in enumerate(walls):
        tex = wall_textures[i] if wall_textures is not None else tx.random_texture(rng, (1.5, 1.5))
        prims.append(Rectangle(c, u, v, size, tex, WALL, first_instance + i))
    prims.append(
        Rectangle(
            (W / 2, D / 2, 0),
            (1, 0, 0),
            (0, 1, 0),
            (W, D),
            tx.value_noise(rng, size_m=(2.0, 2.0)),
            FLOOR,
            first_instance + 4,
        )
    )
    prims.append(
        Rectangle(
            (W / 2, D / 2, H),
            (1, 0, 0),
            (0, -1, 0),
            (W, D),
            tx.checker(6, (90, 90, 90), (200, 200, 200), size_m=(3.0, 3.0)),
            CEILING,
            first_instance + 5,
        )
    )
    return prims


def wall_panel(
    wall: Rectangle,
    along: float,
    up: float,
    size,
    texture: tx.Texture,
    class_id: int,
    instance_id: int,
    offset: float = 0.01,
) -> Rectangle:
    """A flat panel (poster, white sheet) hung on ``wall``, ``offset`` m in front of it.

    ``along`` and ``up`` place the panel centre in metres from the wall's own centre.
    The panel faces the same side as the wall's normal, which points into the room.
    """
    c = wall.center + along * wall.u + up * wall.v + offset * wall.normal
    return Rectangle(c, wall.u, wall.v, size, texture, class_id, instance_id)


def clutter_boxes(
    n: int,
    rng: np.random.Generator,
    bounds,
    first_instance: int,
    size_range=(0.2, 0.8),
    class_id: int = CLUTTER,
) -> list[Box]:
    """``n`` textured boxes resting on the floor at random positions and yaw inside ``bounds``.

    ``bounds`` = (xmin, xmax, ymin, ymax) in metres.
    """
    boxes = []
    for i in range(n):
        size = rng.uniform(*size_range, 3)
        yaw = rng.uniform(0, np.pi)
        c, s = np.cos(yaw), np.sin(yaw)
        R = np.array([[c, -s, 0], [s, c, 0], [0, 0, 1]])
        x, y = rng.uniform(bounds[0], bounds[1]), rng.uniform(bounds[2], bounds[3])
        boxes.append(
            Box(
                (x, y, size[2] / 2),
                size,
                R,
                tx.random_texture(rng, (0.5, 0.5)),
                class_id,
                first_instance + i,
            )
        )
    return boxes


def benchmark_room(seed: int = 0):
    """The renderer's benchmark scene: 12 textured planes and 10 boxes.

    A 6 x 6 x 3 m room (6 planes), six posters/sheets on its walls, ten clutter boxes.
    Returns (primitives, T_cw) with the camera in a corner looking across the room.
    """
    from perceptlab.geometry import look_at, se3_inverse

    rng = np.random.default_rng(seed)
    prims = room(6.0, 6.0, 3.0, rng)
    for k in range(6):
        wall = prims[k % 4]
        tex = tx.white_sheet() if k % 3 == 2 else tx.poster(rng)
        prims.append(
            wall_panel(
                wall,
                rng.uniform(-1.5, 1.5),
                rng.uniform(-0.5, 0.5),
                (1.2, 1.0),
                tex,
                SHEET,
                100 + k,
            )
        )
    prims += clutter_boxes(10, rng, (1.0, 5.0, 1.0, 5.0), 200)
    return prims, se3_inverse(look_at((0.6, 0.8, 1.5), (4.0, 4.5, 1.0)))
