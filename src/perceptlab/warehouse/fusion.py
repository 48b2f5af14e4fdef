"""Fusion (paper 001 section 4.4, Figure 11): a top-down map of the free space with the
localized people marked. Independent of whether the tasks ran in one network or two.

Robot frame of the map: x to the right, y forward, metres, the camera at the origin.
"""

from __future__ import annotations

import numpy as np

from perceptlab.warehouse.scene import camera_pose


def ground_points(
    mask: np.ndarray, camera, height: float, pitch_deg: float, max_range: float = 15.0
) -> np.ndarray:
    """Floor points (M, 2) robot x, y of the free-space pixels of ``mask`` (H, W), found by
    intersecting each pixel ray with the floor plane (camera ``height`` m, ``pitch_deg``)."""
    T_cw = camera_pose(height, pitch_deg)
    R_wc, o = T_cw[:3, :3].T, -T_cw[:3, :3].T @ T_cw[:3, 3]
    v, u = np.nonzero(mask)
    rays = (
        np.stack([(u - camera.cx) / camera.fx, (v - camera.cy) / camera.fy, np.ones(len(u))], 1)
        @ R_wc.T
    )
    down = rays[:, 2] < -1e-6
    t = -o[2] / rays[down, 2]
    p = o + rays[down] * t[:, None]
    keep = np.hypot(p[:, 0], p[:, 1]) <= max_range
    return p[keep, :2]


def people_on_map(points_cam: np.ndarray, height: float, pitch_deg: float) -> np.ndarray:
    """Camera-frame person points (N, 3) (:func:`.localization.person_points`) -> robot-frame
    map positions (N, 2) x, y."""
    T_cw = camera_pose(height, pitch_deg)
    R_wc, o = T_cw[:3, :3].T, -T_cw[:3, :3].T @ T_cw[:3, 3]
    p = np.asarray(points_cam, float).reshape(-1, 3) @ R_wc.T + o
    return p[:, :2]


def occupancy_image(
    points: np.ndarray, extent=(-6.0, 6.0, 0.0, 14.0), cell: float = 0.1
) -> np.ndarray:
    """Boolean top-down grid (rows = y from far to near, cols = x) marking cells that hold
    at least one free-space floor point."""
    x0, x1, y0, y1 = extent
    nx, ny = int(round((x1 - x0) / cell)), int(round((y1 - y0) / cell))
    grid = np.zeros((ny, nx), bool)
    ix = np.floor((points[:, 0] - x0) / cell).astype(int)
    iy = np.floor((points[:, 1] - y0) / cell).astype(int)
    ok = (ix >= 0) & (ix < nx) & (iy >= 0) & (iy < ny)
    grid[ny - 1 - iy[ok], ix[ok]] = True
    return grid
