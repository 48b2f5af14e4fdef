"""Procedural textures: images that tile a surface every ``size_m`` metres.

They exist so that feature detectors find corners where a real wall would have them
(posters, bricks, noise) and none on a blank white sheet, which is the cause of visual
odometry drift in paper 003. All generators are pure functions of their arguments and a
``numpy.random.Generator``.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np


@dataclass(frozen=True, eq=False)
class Texture:
    """An RGB image (h, w, 3) uint8 tiled over a surface, one tile per ``size_m`` = (u, v) m."""

    image: np.ndarray
    size_m: tuple[float, float] = (1.0, 1.0)
    blank: bool = False  # True for surfaces meant to have no features (white sheets)

    def __post_init__(self):
        img = np.ascontiguousarray(self.image, dtype=np.uint8)
        if img.ndim != 3 or img.shape[2] != 3:
            raise ValueError(f"texture image must be (h, w, 3), got {img.shape}")
        object.__setattr__(self, "image", img)

    @property
    def is_solid(self) -> bool:
        """True for a one-texel (1, 1, 3) image: the whole surface has a single colour."""
        return self.image.shape[:2] == (1, 1)

    def sample(self, u: np.ndarray, v: np.ndarray) -> np.ndarray:
        """Nearest-texel colours (N, 3) uint8 at surface coordinates ``u``, ``v`` in metres."""
        h, w = self.image.shape[:2]
        if h == 1 and w == 1:
            return np.broadcast_to(self.image[0, 0], (np.size(u), 3))
        iu = np.floor(u * (w / self.size_m[0])).astype(np.intp)
        iv = np.floor(v * (h / self.size_m[1])).astype(np.intp)
        iu %= w
        iv %= h
        iv *= w
        iv += iu  # flat texel index: one row gather is cheaper than 2-D fancy indexing
        return self.image.reshape(-1, 3).take(iv, axis=0)


def solid(color) -> Texture:
    """A single colour (0-255 RGB): no features anywhere."""
    return Texture(np.array(color, np.uint8).reshape(1, 1, 3))


def white_sheet(shade: int = 235) -> Texture:
    """The paper's blank sheet: one uniform near-white colour, no corners, no texture."""
    return Texture(np.full((1, 1, 3), shade, np.uint8), blank=True)


def _colorize(gray: np.ndarray, c0, c1) -> np.ndarray:
    c0, c1 = np.asarray(c0, float), np.asarray(c1, float)
    return np.clip(c0 + gray[..., None] * (c1 - c0), 0, 255).astype(np.uint8)


def value_noise(
    rng: np.random.Generator,
    size: int = 128,
    octaves: int = 4,
    colors=((40, 40, 50), (220, 210, 190)),
    size_m=(1.0, 1.0),
) -> Texture:
    """Fractal value noise: bilinearly upsampled random grids, amplitude halved per octave."""
    total = np.zeros((size, size))
    amp, norm = 1.0, 0.0
    for o in range(octaves):
        cells = 4 * 2**o
        grid = rng.random((cells + 1, cells + 1))
        grid[-1, :], grid[:, -1] = grid[0, :], grid[:, 0]  # seamless tiling
        x = np.linspace(0, cells, size, endpoint=False)
        i0 = np.floor(x).astype(int)
        f = x - i0
        rows = grid[i0] * (1 - f)[:, None] + grid[i0 + 1] * f[:, None]
        total += amp * (rows[:, i0] * (1 - f)[None, :] + rows[:, i0 + 1] * f[None, :])
        norm += amp
        amp *= 0.5
    total /= norm
    total = (total - total.min()) / max(np.ptp(total), 1e-9)
    return Texture(_colorize(total, *colors), size_m)


def checker(
    n: int = 8, c0=(30, 30, 30), c1=(230, 230, 230), px: int = 8, size_m=(1.0, 1.0)
) -> Texture:
    """An ``n`` x ``n`` checkerboard per tile."""
    idx = np.arange(n * px) // px
    board = ((idx[:, None] + idx[None, :]) % 2).astype(float)
    return Texture(_colorize(board, c0, c1), size_m)


def stripes(
    n: int = 6, c0=(60, 70, 140), c1=(230, 220, 200), px: int = 16, vertical=True, size_m=(1.0, 1.0)
) -> Texture:
    """``n`` stripe pairs per tile; edges but few corners (a hard case for corner detectors)."""
    line = ((np.arange(2 * n * px) // px) % 2).astype(float)
    img = (
        np.tile(line[None, :], (2 * n * px, 1))
        if vertical
        else np.tile(line[:, None], (1, 2 * n * px))
    )
    return Texture(_colorize(img, c0, c1), size_m)


def bricks(
    rng: np.random.Generator,
    rows: int = 8,
    cols: int = 4,
    px: int = 128,
    mortar=(200, 200, 195),
    size_m=(1.0, 1.0),
) -> Texture:
    """Running-bond bricks of slightly varied red-brown with light mortar lines."""
    img = np.empty((px, px, 3), np.uint8)
    img[:] = mortar
    bh, bw = px // rows, px // cols
    for r in range(rows):
        off = (bw // 2) * (r % 2)
        for c in range(-1, cols + 1):
            x0, y0 = c * bw + off + 1, r * bh + 1
            color = np.array([150, 70, 50]) + rng.integers(-25, 26, 3)
            xs = np.clip([x0, x0 + bw - 2], 0, px)
            img[y0 : y0 + bh - 2, xs[0] : xs[1]] = np.clip(color, 0, 255)
    return Texture(img, size_m)


def poster(
    rng: np.random.Generator, px: int = 128, n_shapes: int = 24, size_m=(1.0, 1.0)
) -> Texture:
    """A busy poster: random filled rectangles and discs on a light ground (many corners)."""
    img = np.full((px, px, 3), rng.integers(180, 240), np.uint8)
    yy, xx = np.mgrid[:px, :px]
    for _ in range(n_shapes):
        color = rng.integers(0, 256, 3)
        cx, cy, r = rng.integers(0, px), rng.integers(0, px), rng.integers(px // 20, px // 5)
        if rng.random() < 0.5:
            img[max(cy - r, 0) : cy + r, max(cx - r, 0) : cx + r] = color
        else:
            img[(yy - cy) ** 2 + (xx - cx) ** 2 < r * r] = color
    return Texture(img, size_m)


def random_texture(rng: np.random.Generator, size_m=(1.0, 1.0)) -> Texture:
    """One of the feature-rich generators above, chosen by ``rng``."""
    kind = rng.integers(4)
    if kind == 0:
        return value_noise(
            rng,
            size_m=size_m,
            colors=(tuple(rng.integers(0, 90, 3)), tuple(rng.integers(160, 256, 3))),
        )
    if kind == 1:
        return bricks(rng, size_m=size_m)
    if kind == 2:
        return poster(rng, size_m=size_m)
    return checker(
        int(rng.integers(4, 10)),
        tuple(rng.integers(0, 90, 3)),
        tuple(rng.integers(160, 256, 3)),
        size_m=size_m,
    )
