"""Sensor models that turn an ideal rendering into what a real camera returns.

Depth: axial noise that grows with distance, dropouts, holes at depth edges, range
limits, quantisation. RGB: Gaussian read noise and motion blur. Every function takes the
``numpy.random.Generator`` it draws from, so a seeded twin renders identically.
"""

from __future__ import annotations

import numpy as np
from scipy import ndimage


def depth_noise_sigma(z: np.ndarray, a: float = 0.0012, b: float = 0.0019, z0: float = 0.4):
    """Axial standard deviation (m) at depth ``z`` (m): ``a + b (z - z0)^2``.

    The quadratic form and default constants follow Nguyen et al., "Modeling Kinect
    sensor noise for improved 3D reconstruction and tracking" (3DIMPVT 2012).
    """
    return a + b * (np.asarray(z) - z0) ** 2


def add_depth_noise(
    depth: np.ndarray, rng: np.random.Generator, a: float = 0.0012, b: float = 0.0019
) -> np.ndarray:
    """Gaussian axial noise with :func:`depth_noise_sigma`; pixels with no return stay 0."""
    depth = np.asarray(depth, np.float32)
    valid = depth > 0
    noisy = depth + rng.standard_normal(depth.shape).astype(np.float32) * depth_noise_sigma(
        depth, a, b
    )
    return np.where(valid, np.maximum(noisy, 1e-3), 0).astype(np.float32)


def add_depth_holes(
    depth: np.ndarray,
    rng: np.random.Generator,
    dropout: float = 0.005,
    edge_threshold: float = 0.1,
    edge_dropout: float = 0.5,
    n_blobs: int = 2,
    blob_radius: tuple[int, int] = (2, 8),
) -> np.ndarray:
    """Missing returns as real depth cameras have them, set to 0.

    - isolated pixel dropouts with probability ``dropout``;
    - at depth discontinuities larger than ``edge_threshold`` m (mixed pixels, shadows of
      the projector) each edge pixel is lost with probability ``edge_dropout``;
    - ``n_blobs`` round holes (specular or dark surfaces) of random radius in pixels.
    """
    out = np.array(depth, np.float32, copy=True)
    h, w = out.shape
    lost = rng.random(out.shape) < dropout
    if edge_dropout > 0:
        gy = np.abs(np.diff(out, axis=0, prepend=out[:1]))
        gx = np.abs(np.diff(out, axis=1, prepend=out[:, :1]))
        edges = np.maximum(gx, gy) > edge_threshold
        lost |= edges & (rng.random(out.shape) < edge_dropout)
    yy, xx = np.ogrid[:h, :w]
    for _ in range(n_blobs):
        r = rng.integers(blob_radius[0], blob_radius[1] + 1)
        cy, cx = rng.integers(0, h), rng.integers(0, w)
        lost |= (yy - cy) ** 2 + (xx - cx) ** 2 <= r * r
    out[lost] = 0
    return out


def limit_range(depth: np.ndarray, min_m: float = 0.0, max_m: float = np.inf) -> np.ndarray:
    """Zero out returns nearer than ``min_m`` or farther than ``max_m`` metres."""
    depth = np.asarray(depth, np.float32)
    return np.where((depth >= min_m) & (depth <= max_m), depth, 0).astype(np.float32)


def quantize_depth(depth: np.ndarray, factor: float = 5000.0) -> np.ndarray:
    """Metres -> uint16 as stored in a depth PNG (TUM RGB-D uses factor 5000: 1 unit = 0.2 mm)."""
    d = np.round(np.asarray(depth, np.float64) * factor)
    return np.clip(d, 0, 65535).astype(np.uint16)


def add_rgb_noise(rgb: np.ndarray, rng: np.random.Generator, sigma: float = 2.0) -> np.ndarray:
    """Additive Gaussian read noise with standard deviation ``sigma`` grey levels."""
    noisy = rgb.astype(np.float32) + rng.standard_normal(rgb.shape).astype(np.float32) * sigma
    return np.clip(np.round(noisy), 0, 255).astype(np.uint8)


def motion_blur(rgb: np.ndarray, length_px: float, angle_deg: float = 0.0) -> np.ndarray:
    """Linear motion blur: the average along a ``length_px`` segment at ``angle_deg``.

    ``length_px`` is the image motion during the exposure (camera speed times exposure
    over depth, times focal length); below one pixel the image is returned unchanged.
    """
    if length_px < 1:
        return rgb
    n = int(np.ceil(length_px)) | 1
    k = np.zeros((n, n), np.float32)
    c = n // 2
    t = np.linspace(-length_px / 2, length_px / 2, 4 * n)
    a = np.deg2rad(angle_deg)
    xs = np.clip(np.round(c + t * np.cos(a)).astype(int), 0, n - 1)
    ys = np.clip(np.round(c + t * np.sin(a)).astype(int), 0, n - 1)
    np.add.at(k, (ys, xs), 1.0)
    k /= k.sum()
    out = np.stack(
        [ndimage.convolve(rgb[..., ch].astype(np.float32), k, mode="nearest") for ch in range(3)],
        -1,
    )
    return np.clip(np.round(out), 0, 255).astype(np.uint8)
