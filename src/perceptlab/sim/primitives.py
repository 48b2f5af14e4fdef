"""Ray-castable primitives, each with a class id and an instance id.

Every primitive answers two questions for camera-frame rays ``d`` (M, 3) with z = 1
(so the ray parameter is the depth): ``intersect`` -> depth of the first hit (inf on a
miss), and ``surface`` -> normals and colours at given hit points. ``obb`` gives eight
world-frame corners of a box that encloses it, used for screen-space culling.
All intersections are closed-form; a camera inside a closed primitive sees nothing of it.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from perceptlab.sim.textures import Texture, solid

_INF = np.inf


def _cam(T_cw: np.ndarray, p) -> np.ndarray:
    return T_cw[:3, :3] @ np.asarray(p, float) + T_cw[:3, 3]


def _grid_dot(a: np.ndarray, xs: np.ndarray, ys: np.ndarray) -> np.ndarray:
    """``d . a`` (h, w) for the grid rays d = (xs[j], ys[i], 1): a sum of a row and a column."""
    return (a[0] * xs)[None, :] + (a[1] * ys + a[2])[:, None]


def _first_positive_root(a, b, c, near):
    """Smallest root of a t^2 + 2 b t + c = 0 greater than ``near``; inf where none."""
    disc = b * b - a * c
    ok = disc >= 0
    s = np.sqrt(np.where(ok, disc, 0.0))
    with np.errstate(divide="ignore", invalid="ignore"):
        t0 = (-b - s) / a
        t1 = (-b + s) / a
    t = np.where(t0 > near, t0, np.where(t1 > near, t1, _INF))
    return np.where(ok, t, _INF)


def _box_corners(center, axes, half):
    signs = np.array([[i, j, k] for i in (-1, 1) for j in (-1, 1) for k in (-1, 1)], float)
    return center + (signs * half) @ axes.T


@dataclass(eq=False)
class Rectangle:
    """A textured rectangle: centre, unit in-plane axes ``u``, ``v``, ``size`` (along u, v) in m.

    Two-sided. Texture coordinates run from one corner in metres, so a texture's
    ``size_m`` is the physical size of one tile on the surface.
    """

    center: np.ndarray
    u: np.ndarray
    v: np.ndarray
    size: tuple[float, float]
    texture: Texture = field(default_factory=lambda: solid((200, 200, 200)))
    class_id: int = 1
    instance_id: int = 1

    def __post_init__(self):
        self.center = np.asarray(self.center, float)
        self.u = np.asarray(self.u, float) / np.linalg.norm(self.u)
        v = np.asarray(self.v, float)
        v = v - (v @ self.u) * self.u  # keep the frame orthonormal
        self.v = v / np.linalg.norm(v)
        self.half = np.array(self.size, float) / 2
        self._normal = np.cross(self.u, self.v)  # once: np.cross costs more than the ray test

    @property
    def normal(self) -> np.ndarray:
        """World-frame unit normal ``u x v`` (3,); the rectangle is seen from both sides."""
        return self._normal

    def obb(self) -> np.ndarray:
        """(8, 3) world-frame corners in m of a box that encloses the primitive."""
        axes = np.stack([self.u, self.v, self.normal], 1)
        return _box_corners(self.center, axes, np.array([*self.half, 1e-6]))

    def intersect(self, T_cw, d, near):
        """Depth (M,) in m of the first hit beyond ``near`` of camera-frame rays ``d`` (M, 3).

        ``d`` has z = 1 and ``T_cw`` (4, 4) maps world to camera; inf where a ray misses.
        """
        c, n = _cam(T_cw, self.center), T_cw[:3, :3] @ self.normal
        u, v = T_cw[:3, :3] @ self.u, T_cw[:3, :3] @ self.v
        dn = d @ n
        with np.errstate(divide="ignore", invalid="ignore"):
            t = (c @ n) / dn
        p = d * t[:, None] - c
        ok = (np.abs(p @ u) <= self.half[0]) & (np.abs(p @ v) <= self.half[1]) & (t > near)
        return np.where(ok, t, _INF)

    def intersect_grid(self, T_cw, xs, ys, near):
        """:meth:`intersect` for the pixel grid of rays (xs[j], ys[i], 1): depth (h, w) in m.

        The same arithmetic as :meth:`intersect`, written as row-plus-column sums because
        every dot product with a grid ray is separable; no (M, 3) array is formed.
        """
        R = T_cw[:3, :3]
        c, n = _cam(T_cw, self.center), R @ self.normal
        u, v = R @ self.u, R @ self.v
        with np.errstate(divide="ignore", invalid="ignore"):
            t = (c @ n) / _grid_dot(n, xs, ys)
            ok = np.abs(t * _grid_dot(u, xs, ys) - c @ u) <= self.half[0]
            ok &= np.abs(t * _grid_dot(v, xs, ys) - c @ v) <= self.half[1]
        ok &= t > near
        return np.where(ok, t, _INF)

    def surface(self, T_cw, p):
        """Camera-frame unit normals (M, 3) and colours (M, 3) uint8 at hit points ``p`` (M, 3).

        ``p`` are camera-frame points in m on this primitive, ``T_cw`` (4, 4) world to camera.
        """
        R = T_cw[:3, :3]
        q = p - _cam(T_cw, self.center)
        colors = self.texture.sample(
            q @ (R @ self.u) + self.half[0], q @ (R @ self.v) + self.half[1]
        )
        return np.broadcast_to(R @ self.normal, p.shape), colors


@dataclass(eq=False)
class Box:
    """An oriented box: centre, full ``size`` (3,) in metres, rotation ``R`` (columns: box axes)."""

    center: np.ndarray
    size: np.ndarray
    R: np.ndarray = field(default_factory=lambda: np.eye(3))
    texture: Texture = field(default_factory=lambda: solid((160, 120, 80)))
    class_id: int = 1
    instance_id: int = 1

    def __post_init__(self):
        self.center = np.asarray(self.center, float)
        self.half = np.asarray(self.size, float) / 2
        self.R = np.asarray(self.R, float)

    def obb(self) -> np.ndarray:
        """(8, 3) world-frame corners in m of a box that encloses the primitive."""
        return _box_corners(self.center, self.R, self.half)

    def intersect(self, T_cw, d, near):
        """Depth (M,) in m of the first hit beyond ``near`` of camera-frame rays ``d`` (M, 3).

        ``d`` has z = 1 and ``T_cw`` (4, 4) maps world to camera; inf where a ray misses.
        """
        axes = T_cw[:3, :3] @ self.R
        o = -(_cam(T_cw, self.center) @ axes)  # camera centre in box coordinates
        dl = d @ axes
        dl = np.where(np.abs(dl) < 1e-12, 1e-12, dl)
        with np.errstate(divide="ignore", invalid="ignore", over="ignore"):
            t1 = (-self.half - o) / dl
            t2 = (self.half - o) / dl
        tn = np.minimum(t1, t2).max(1)
        tf = np.maximum(t1, t2).min(1)
        return np.where((tn <= tf) & (tn > near), tn, _INF)

    def intersect_grid(self, T_cw, xs, ys, near):
        """:meth:`intersect` for the pixel grid of rays (xs[j], ys[i], 1): depth (h, w) in m.

        The slab test one box axis at a time on (h, w) arrays, with the same arithmetic as
        :meth:`intersect`.
        """
        axes = T_cw[:3, :3] @ self.R
        o = -(_cam(T_cw, self.center) @ axes)
        tn = tf = None
        for k in range(3):
            dl = _grid_dot(axes[:, k], xs, ys)
            dl[np.abs(dl) < 1e-12] = 1e-12
            with np.errstate(divide="ignore", invalid="ignore", over="ignore"):
                t1 = (-self.half[k] - o[k]) / dl
                t2 = (self.half[k] - o[k]) / dl
            lo, hi = np.minimum(t1, t2), np.maximum(t1, t2, out=t1)
            tn = lo if tn is None else np.maximum(tn, lo, out=tn)
            tf = hi if tf is None else np.minimum(tf, hi, out=tf)
        return np.where((tn <= tf) & (tn > near), tn, _INF)

    def surface(self, T_cw, p):
        """Camera-frame unit normals (M, 3) and colours (M, 3) uint8 at hit points ``p`` (M, 3).

        ``p`` are camera-frame points in m on this primitive, ``T_cw`` (4, 4) world to camera.
        """
        axes = T_cw[:3, :3] @ self.R
        pl = (p - _cam(T_cw, self.center)) @ axes
        k = np.argmax(np.abs(pl) / self.half, axis=1)
        normal = axes.T[k] * np.sign(pl[np.arange(len(k)), k])[:, None]
        # Texture coordinates: the two box axes other than the face normal.
        a = np.where(k == 0, pl[:, 1] + self.half[1], pl[:, 0] + self.half[0])
        b = np.where(k == 2, pl[:, 1] + self.half[1], pl[:, 2] + self.half[2])
        return normal, self.texture.sample(a, b)


@dataclass(eq=False)
class Ellipsoid:
    """An ellipsoid with semi-axes ``radii`` (3,) m along the columns of ``R``; one solid colour."""

    center: np.ndarray
    radii: np.ndarray
    R: np.ndarray = field(default_factory=lambda: np.eye(3))
    color: tuple = (200, 170, 140)
    class_id: int = 1
    instance_id: int = 1

    def __post_init__(self):
        self.center = np.asarray(self.center, float)
        self.radii = np.broadcast_to(np.asarray(self.radii, float), (3,)).copy()
        self.R = np.asarray(self.R, float)

    def obb(self) -> np.ndarray:
        """(8, 3) world-frame corners in m of a box that encloses the primitive."""
        return _box_corners(self.center, self.R, self.radii)

    def intersect(self, T_cw, d, near):
        """Depth (M,) in m of the first hit beyond ``near`` of camera-frame rays ``d`` (M, 3).

        ``d`` has z = 1 and ``T_cw`` (4, 4) maps world to camera; inf where a ray misses.
        """
        axes = T_cw[:3, :3] @ self.R
        o = -(_cam(T_cw, self.center) @ axes) / self.radii
        dl = (d @ axes) / self.radii
        return _first_positive_root((dl * dl).sum(1), dl @ o, o @ o - 1.0, near)

    def surface(self, T_cw, p):
        """Camera-frame unit normals (M, 3) and colours (M, 3) uint8 at hit points ``p`` (M, 3).

        ``p`` are camera-frame points in m on this primitive, ``T_cw`` (4, 4) world to camera.
        """
        axes = T_cw[:3, :3] @ self.R
        pl = (p - _cam(T_cw, self.center)) @ axes
        n = (pl / self.radii**2) @ axes.T
        n /= np.linalg.norm(n, axis=1, keepdims=True)
        return n, np.broadcast_to(np.asarray(self.color, np.uint8), p.shape)


def Sphere(center, radius, color=(200, 170, 140), class_id=1, instance_id=1) -> Ellipsoid:
    """A sphere is an ellipsoid with equal radii."""
    return Ellipsoid(
        center, np.full(3, float(radius)), color=color, class_id=class_id, instance_id=instance_id
    )


@dataclass(eq=False)
class Capsule:
    """All points within ``radius`` of the segment ``a``-``b``: a limb. One solid colour.

    Ray cast as the union of the finite cylinder and the two end spheres, so the first
    hit is simply the nearest of the three hits.
    """

    a: np.ndarray
    b: np.ndarray
    radius: float
    color: tuple = (200, 170, 140)
    class_id: int = 1
    instance_id: int = 1

    def __post_init__(self):
        self.a = np.asarray(self.a, float)
        self.b = np.asarray(self.b, float)
        self.radius = float(self.radius)

    def obb(self) -> np.ndarray:
        """(8, 3) world-frame corners in m of a box that encloses the primitive."""
        lo = np.minimum(self.a, self.b) - self.radius
        hi = np.maximum(self.a, self.b) + self.radius
        return _box_corners((lo + hi) / 2, np.eye(3), (hi - lo) / 2)

    def intersect(self, T_cw, d, near):
        """Depth (M,) in m of the first hit beyond ``near`` of camera-frame rays ``d`` (M, 3).

        ``d`` has z = 1 and ``T_cw`` (4, 4) maps world to camera; inf where a ray misses.
        """
        a, b, r = _cam(T_cw, self.a), _cam(T_cw, self.b), self.radius
        dd = (d * d).sum(1)
        best = np.minimum(
            _first_positive_root(dd, -(d @ a), a @ a - r * r, near),
            _first_positive_root(dd, -(d @ b), b @ b - r * r, near),
        )
        axis = b - a
        length = np.linalg.norm(axis)
        if length > 1e-9:
            w = axis / length
            dw = d @ w
            m = -a - (-a @ w) * w  # origin minus a, axial part removed
            dp = d - dw[:, None] * w
            t = _first_positive_root((dp * dp).sum(1), dp @ m, m @ m - r * r, near)
            s = dw * t - a @ w  # axial coordinate of the hit, 0 at a
            best = np.minimum(best, np.where((s >= 0) & (s <= length), t, _INF))
        return best

    def surface(self, T_cw, p):
        """Camera-frame unit normals (M, 3) and colours (M, 3) uint8 at hit points ``p`` (M, 3).

        ``p`` are camera-frame points in m on this primitive, ``T_cw`` (4, 4) world to camera.
        """
        a, b = _cam(T_cw, self.a), _cam(T_cw, self.b)
        axis = b - a
        L2 = max(axis @ axis, 1e-18)
        s = np.clip(((p - a) @ axis) / L2, 0.0, 1.0)
        n = p - (a + s[:, None] * axis)
        n /= np.maximum(np.linalg.norm(n, axis=1, keepdims=True), 1e-12)
        return n, np.broadcast_to(np.asarray(self.color, np.uint8), p.shape)
