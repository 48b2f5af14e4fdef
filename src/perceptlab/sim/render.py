"""Z-buffer ray casting of a list of primitives into RGB, depth and masks.

Two passes keep the work proportional to what is visible: the first pass intersects
each primitive only with the pixels inside its screen-space bounds and keeps the
nearest depth and the owning primitive per pixel; the second shades each pixel once,
with its owner's texture and a simple Lambert term.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from perceptlab.sim.camera import PinholeCamera

# The 12 edges of the 8 corners produced by primitives._box_corners (bit i flips axis i).
_EDGES = np.array([(i, i ^ bit) for i in range(8) for bit in (1, 2, 4) if i < i ^ bit])


@dataclass
class Frame:
    """One rendered view: ``rgb`` (H, W, 3) uint8, ``depth`` (H, W) float32 metres (0 = no
    return), ``instance`` and ``class_id`` (H, W) int32 (0 = background)."""

    rgb: np.ndarray
    depth: np.ndarray
    instance: np.ndarray
    class_id: np.ndarray


def screen_bounds(
    corners_world: np.ndarray,
    T_cw: np.ndarray,
    camera: PinholeCamera,
    near: float,
    far: float = np.inf,
):
    """Half-open pixel bounds (y0, y1, x0, x1) of a convex body's 8 corners; None if unseen.

    Corners behind the near plane are replaced by the points where the box edges cross
    it, so a wall that passes behind the camera still gets tight bounds.
    """
    pc = corners_world @ T_cw[:3, :3].T + T_cw[:3, 3]
    z = pc[:, 2]
    front = z > near
    if not front.any() or z.min() > far:
        return None
    pts = pc[front]
    if not front.all():
        i, j = _EDGES[front[_EDGES[:, 0]] != front[_EDGES[:, 1]]].T
        f = (near - z[i]) / (z[j] - z[i])
        pts = np.vstack([pts, pc[i] + f[:, None] * (pc[j] - pc[i])])
    u = pts[:, 0] / pts[:, 2] * camera.fx + camera.cx
    v = pts[:, 1] / pts[:, 2] * camera.fy + camera.cy
    x0, x1 = max(int(np.floor(u.min())), 0), min(int(np.ceil(u.max())) + 1, camera.width)
    y0, y1 = max(int(np.floor(v.min())), 0), min(int(np.ceil(v.max())) + 1, camera.height)
    if x0 >= x1 or y0 >= y1:
        return None
    return y0, y1, x0, x1


def render(
    primitives,
    camera: PinholeCamera,
    T_cw: np.ndarray,
    *,
    near: float = 0.05,
    max_range: float | None = None,
    background=(0, 0, 0),
    light_dir=(0.3, 0.2, 1.0),
    ambient: float = 0.45,
) -> Frame:
    """Render ``primitives`` seen from world-to-camera pose ``T_cw`` (4, 4).

    ``max_range`` (m) zeroes depth beyond it (the colour image still sees far things).
    ``light_dir`` is a world-frame direction towards the light; shading is
    ``ambient + (1 - ambient) * |n . l|`` so both sides of a surface are lit.
    Deterministic: the same inputs give the same pixels.
    """
    T_cw = np.asarray(T_cw, float)
    H, W = camera.height, camera.width
    rays = camera.rays
    zbuf = np.full((H, W), np.inf)
    owner = np.full((H, W), -1, np.int32)
    xs, ys = rays[0, :, 0], rays[:, 0, 1]  # the grid rays are (xs[j], ys[i], 1)
    for idx, prim in enumerate(primitives):
        box = screen_bounds(prim.obb(), T_cw, camera, near)
        if box is None:
            continue
        y0, y1, x0, x1 = box
        if hasattr(prim, "intersect_grid"):  # separable dot products: no (M, 3) rays
            t = prim.intersect_grid(T_cw, xs[x0:x1], ys[y0:y1], near)
        else:
            d = rays[y0:y1, x0:x1].reshape(-1, 3)
            t = prim.intersect(T_cw, d, near).reshape(y1 - y0, x1 - x0)
        zview, oview = zbuf[y0:y1, x0:x1], owner[y0:y1, x0:x1]
        win = t < zview
        np.copyto(zview, t, where=win)  # copyto-where beats boolean indexing here
        np.copyto(oview, idx, where=win)

    rgb = np.empty((H * W, 3), np.uint8)
    rgb[:] = background
    light = T_cw[:3, :3] @ (np.asarray(light_dir, float) / np.linalg.norm(light_dir))
    flat_owner, flat_z, flat_rays = owner.reshape(-1), zbuf.reshape(-1), rays.reshape(-1, 3)
    hit = flat_owner >= 0
    # One stable sort groups the pixels by owner (a radix sort on int16 keys), instead of
    # one full-image comparison per visible primitive.
    key = flat_owner.astype(np.int16 if len(primitives) < 2**15 - 1 else np.int32)
    order = np.argsort(key, kind="stable")
    counts = np.bincount(flat_owner + 1, minlength=len(primitives) + 1)
    ends = np.cumsum(counts)
    for idx in np.flatnonzero(counts[1:]):
        pix = order[ends[idx] : ends[idx + 1]]
        prim = primitives[idx]
        p = flat_rays[pix] * flat_z[pix, None]
        normals, colors = prim.surface(T_cw, p)
        if normals.strides[0] == 0:  # a flat face: one shade for all its pixels
            shade = ambient + (1 - ambient) * np.abs(normals[0] @ light)
            if colors.strides[0] == 0:  # and one colour: a single RGB value
                colors = colors[:1]
        else:
            shade = (ambient + (1 - ambient) * np.abs(normals @ light))[:, None]
        rgb[pix] = np.clip(colors * shade, 0, 255).astype(np.uint8)
    # Per-pixel ids through a lookup table indexed by owner + 1 (slot 0: background).
    ids = np.array([(0, 0)] + [(q.instance_id, q.class_id) for q in primitives], np.int32)
    slot = owner + 1
    instance, class_id = ids[slot, 0], ids[slot, 1]
    rgb = rgb.reshape(H, W, 3)
    hit = hit.reshape(H, W)
    depth = np.where(hit, zbuf, 0.0).astype(np.float32)
    if max_range is not None:
        depth[depth > max_range] = 0.0
    return Frame(rgb, depth, instance, class_id)
