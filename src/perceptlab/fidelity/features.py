"""Classical image features of the baseline (paper 003, section 3.2.1), with MATLAB semantics.

The paper used MATLAB's Computer Vision Toolbox defaults; each function below says which
default it reproduces and how:

- :func:`lbp_histogram`: ``extractLBPFeatures`` -- 8 neighbours on a circle of radius 1,
  upright (not rotation-invariant) uniform patterns, 59 bins (58 uniform + 1 for all
  non-uniform), one cell covering the image, the 1-pixel border skipped (its circle leaves
  the image), L2-normalised. Engine: scikit-image ``local_binary_pattern(..., "nri_uniform")``,
  whose 59 codes are the same patterns as MATLAB's in another order (a histogram
  permutation, irrelevant to a regressor). skimage interpolates the diagonal neighbours
  bilinearly, as MATLAB's default ``Interpolation="Linear"`` does.
- :func:`brisk_keypoints`: ``detectBRISKFeatures`` -- OpenCV BRISK with threshold 51 (MATLAB's
  MinContrast 0.2 of 255) and 4 octaves (NumOctaves 4), then only keypoints whose response
  is at least 0.1 of the strongest (MinQuality 0.1).
- :func:`harris_corners`: ``detectHarrisFeatures`` -- Harris-Stephens response
  det(M) - k tr(M)^2 with k = 0.04, M the structure tensor of central-difference gradients
  weighted by a 5x5 Gaussian (FilterSize 5, sigma = 5/3 as MATLAB's fspecial default for
  it), local maxima over 3x3 above 0.01 of the strongest response (MinQuality 0.01).
- :func:`image_features`: one fixed-length vector per image (layout in ``FEATURE_NAMES``).
"""

from __future__ import annotations

import cv2
import numpy as np
from skimage.feature import local_binary_pattern

GRID = 4  # coarse occupancy grid of keypoints, GRID x GRID cells


def _gray(img: np.ndarray) -> np.ndarray:
    img = np.asarray(img)
    if img.ndim == 3 and img.shape[2] == 3:
        img = cv2.cvtColor(img.astype(np.uint8), cv2.COLOR_RGB2GRAY)
    if img.ndim != 2 or img.dtype != np.uint8:
        raise ValueError(
            f"expected an (H, W) uint8 grey or (H, W, 3) RGB image, got {img.dtype} {img.shape}"
        )
    if min(img.shape) < 8:
        raise ValueError(f"image too small for the features: {img.shape}")
    return img


def lbp_histogram(img: np.ndarray) -> np.ndarray:
    """(59,) L2-normalised histogram of upright uniform LBP(8, 1) codes over the interior."""
    g = _gray(img)
    codes = local_binary_pattern(g, P=8, R=1, method="nri_uniform")[1:-1, 1:-1]
    h = np.bincount(codes.astype(np.int64).ravel(), minlength=59)[:59].astype(np.float64)
    n = np.linalg.norm(h)
    return h / n if n > 0 else h


_BRISK = None


def brisk_keypoints(img: np.ndarray, min_quality: float = 0.1):
    """BRISK keypoints (list of cv2.KeyPoint) with MATLAB's detectBRISKFeatures defaults."""
    global _BRISK
    if _BRISK is None:
        _BRISK = cv2.BRISK_create(thresh=51, octaves=4)
    kps = _BRISK.detect(_gray(img), None)
    if not kps:
        return []
    top = max(k.response for k in kps)
    return [k for k in kps if k.response >= min_quality * top]


def harris_response(img: np.ndarray, k: float = 0.04, filter_size: int = 5) -> np.ndarray:
    """Harris-Stephens corner response (H, W) float64 of an image scaled to [0, 1]."""
    g = _gray(img).astype(np.float64) / 255.0
    Ix = cv2.filter2D(g, -1, np.array([[-1.0, 0.0, 1.0]]), borderType=cv2.BORDER_REPLICATE)
    Iy = cv2.filter2D(g, -1, np.array([[-1.0], [0.0], [1.0]]), borderType=cv2.BORDER_REPLICATE)
    sigma = filter_size / 3.0

    def w(a):
        return cv2.GaussianBlur(
            a, (filter_size, filter_size), sigma, borderType=cv2.BORDER_REPLICATE
        )

    A, B, C = w(Ix * Ix), w(Iy * Iy), w(Ix * Iy)
    return A * B - C * C - k * (A + B) ** 2


def harris_corners(
    img: np.ndarray, min_quality: float = 0.01, k: float = 0.04, filter_size: int = 5
):
    """Corner locations (N, 2) as (x, y) px and their responses (N,), strongest first.

    A corner is a 3x3 local maximum of the response, at least ``min_quality`` of the
    image's strongest (positive) response, and not on the outermost pixel ring.
    """
    R = harris_response(img, k, filter_size)
    top = R.max()
    if top <= 0:
        return np.zeros((0, 2)), np.zeros(0)
    peak = (R == cv2.dilate(R, np.ones((3, 3), np.uint8))) & (R >= min_quality * top)
    peak[[0, -1], :] = False
    peak[:, [0, -1]] = False
    ys, xs = np.nonzero(peak)
    r = R[ys, xs]
    order = np.argsort(-r, kind="stable")
    return np.stack([xs, ys], 1)[order].astype(np.float64), r[order]


def occupancy_grid(xy: np.ndarray, shape, grid: int = GRID) -> np.ndarray:
    """(grid*grid,) share of the points falling in each cell of a grid x grid tiling."""
    h, w = shape[:2]
    out = np.zeros((grid, grid))
    if len(xy):
        cx = np.clip((np.asarray(xy)[:, 0] * grid / w).astype(int), 0, grid - 1)
        cy = np.clip((np.asarray(xy)[:, 1] * grid / h).astype(int), 0, grid - 1)
        np.add.at(out, (cy, cx), 1.0)
        out /= len(xy)
    return out.ravel()


def _stats(prefix: str):
    return [f"{prefix}_log_count", f"{prefix}_log_mean_response", f"{prefix}_log_max_response"] + [
        f"{prefix}_grid_{i}{j}" for i in range(GRID) for j in range(GRID)
    ]


FEATURE_NAMES = (
    [f"lbp_{i}" for i in range(59)] + _stats("brisk") + _stats("harris") + ["gray_mean", "gray_std"]
)


def image_features(img: np.ndarray) -> np.ndarray:
    """One image -> (len(FEATURE_NAMES),) = (99,) vector (section 3.2.1, our layout).

    59 LBP bins; for BRISK and for Harris each: log(1 + count), log(1 + mean response),
    log(1 + max response) and the 4 x 4 occupancy grid (where in the view the corners are:
    a blank sheet empties cells); then mean and standard deviation of the grey level / 255.
    Counts and responses are logged because they span orders of magnitude.
    """
    g = _gray(img)
    kps = brisk_keypoints(g)
    b_xy = np.array([k.pt for k in kps]).reshape(-1, 2)
    b_r = np.array([k.response for k in kps])
    h_xy, h_r = harris_corners(g)
    h_r = h_r * 1e4  # responses of [0, 1] images are tiny; rescale before the log

    def block(xy, r):
        if len(r) == 0:
            return np.r_[0.0, 0.0, 0.0, occupancy_grid(xy, g.shape)]
        return np.r_[
            np.log1p(len(r)), np.log1p(r.mean()), np.log1p(r.max()), occupancy_grid(xy, g.shape)
        ]

    return np.r_[
        lbp_histogram(g), block(b_xy, b_r), block(h_xy, h_r), g.mean() / 255.0, g.std() / 255.0
    ]


def blank_fraction_from_image(img: np.ndarray, window: int = 9, threshold: float = 2.0) -> float:
    """Share of pixels in textureless areas: local grey-level std over ``window`` px below
    ``threshold`` grey levels. An image-only proxy for the twin's sheet mask, usable on
    real sequences (a white sheet under read noise of ~1-2 levels passes, texture does not)."""
    g = cv2.GaussianBlur(_gray(img).astype(np.float32), (3, 3), 0)
    m = cv2.blur(g, (window, window))
    v = cv2.blur(g * g, (window, window)) - m * m
    return float((np.sqrt(np.maximum(v, 0)) < threshold).mean())
