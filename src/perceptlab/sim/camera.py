"""Pinhole camera with OpenCV axes: x right, y down, z forward (metres, pixels).

Poses are 4x4 world-to-camera transforms ``T_cw`` (a world point ``p`` lands at
``T_cw @ [p, 1]`` in the camera frame). Pixel centres sit at integer coordinates, so
the ray of pixel (u, v) is ``K^-1 [u, v, 1]``, scaled to z = 1: along such a ray the ray
parameter *is* the depth, which is what a depth camera reports.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from functools import cached_property

import numpy as np


@dataclass(frozen=True, eq=False)
class PinholeCamera:
    """Intrinsics ``K`` (3, 3) and image size (``width``, ``height``) in pixels."""

    K: np.ndarray
    width: int
    height: int
    _cache: dict = field(default_factory=dict, repr=False, compare=False)

    def __post_init__(self):
        K = np.asarray(self.K, dtype=np.float64)
        if K.shape != (3, 3):
            raise ValueError(f"K must be 3x3, got shape {K.shape}")
        if self.width <= 0 or self.height <= 0:
            raise ValueError(f"image size must be positive, got {self.width}x{self.height}")
        object.__setattr__(self, "K", K)

    @classmethod
    def from_intrinsics(cls, fx, fy, cx, cy, width, height) -> PinholeCamera:
        """From focal lengths ``fx``, ``fy`` and principal point ``cx``, ``cy`` in pixels."""
        return cls(np.array([[fx, 0, cx], [0, fy, cy], [0, 0, 1]], float), int(width), int(height))

    @classmethod
    def from_fov(cls, width: int, height: int, hfov_deg: float) -> PinholeCamera:
        """Square pixels, principal point at the image centre, horizontal field of view."""
        f = 0.5 * width / np.tan(np.deg2rad(hfov_deg) / 2)
        return cls.from_intrinsics(f, f, (width - 1) / 2, (height - 1) / 2, width, height)

    def scaled(self, factor: float) -> PinholeCamera:
        """The same optics at ``factor`` times the resolution (pixel centres kept consistent)."""
        w, h = round(self.width * factor), round(self.height * factor)
        sx, sy = w / self.width, h / self.height
        K = self.K.copy()
        K[0, 0] *= sx
        K[1, 1] *= sy
        K[0, 2] = (K[0, 2] + 0.5) * sx - 0.5
        K[1, 2] = (K[1, 2] + 0.5) * sy - 0.5
        return PinholeCamera(K, w, h)

    @property
    def fx(self) -> float:
        """Focal length along x in pixels, ``K[0, 0]``."""
        return float(self.K[0, 0])

    @property
    def fy(self) -> float:
        """Focal length along y in pixels, ``K[1, 1]``."""
        return float(self.K[1, 1])

    @property
    def cx(self) -> float:
        """Principal point x in pixels, ``K[0, 2]``."""
        return float(self.K[0, 2])

    @property
    def cy(self) -> float:
        """Principal point y in pixels, ``K[1, 2]``."""
        return float(self.K[1, 2])

    @cached_property
    def rays(self) -> np.ndarray:
        """(H, W, 3) camera-frame ray directions with z = 1, one per pixel centre."""
        u = (np.arange(self.width) - self.cx) / self.fx
        v = (np.arange(self.height) - self.cy) / self.fy
        r = np.empty((self.height, self.width, 3))
        r[..., 0] = u[None, :]
        r[..., 1] = v[:, None]
        r[..., 2] = 1.0
        return r

    def project(self, T_cw: np.ndarray, points: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """World points (N, 3) -> pixel coordinates (N, 2) and camera depth z (N,) in metres.

        Points behind the camera (z <= 0) get NaN pixel coordinates.
        """
        p = np.asarray(points, float).reshape(-1, 3)
        pc = p @ T_cw[:3, :3].T + T_cw[:3, 3]
        z = pc[:, 2]
        with np.errstate(divide="ignore", invalid="ignore"):
            uv = (pc[:, :2] / z[:, None]) * [self.fx, self.fy] + [self.cx, self.cy]
        uv[z <= 0] = np.nan
        return uv, z

    def unproject(self, depth: np.ndarray) -> np.ndarray:
        """Depth image (H, W) in metres -> camera-frame points (H, W, 3); zero depth -> zeros."""
        depth = np.asarray(depth, float)
        if depth.shape != (self.height, self.width):
            raise ValueError(
                f"depth shape {depth.shape} != camera size {(self.height, self.width)}"
            )
        return self.rays * depth[..., None]
