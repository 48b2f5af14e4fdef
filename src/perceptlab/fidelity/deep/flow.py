"""Dense optical flow inputs for the deep models of paper 003 (section 2.2).

The paper computed Farneback dense flow between consecutive Tango frames (its Figure 3
lists the input options) and fed low-resolution flows to SqueezeNet. This module holds:

* :func:`farneback_flow`: OpenCV's Farneback with MATLAB ``opticalFlowFarneback``'s
  defaults (:data:`FARNEBACK_MATLAB_DEFAULTS`), so "the paper's flow" has one meaning;
* :func:`flow_to_hsv`: the usual picture (hue = direction, brightness = speed);
* :func:`reduce_to_input`: the paper's preprocessing options (downsample to 64x48 or
  centre-crop 64x48; flow or raw image; optional mean subtraction and normalisation);
* :func:`sequence_inputs`: flows of a whole sequence, computed once and cached on disk.

Units: flow is in pixels per frame of the image it was computed on, (H, W, 2) float32
with channel 0 = horizontal (u, to the right) and channel 1 = vertical (v, downwards).
"""

from __future__ import annotations

import hashlib
import json
from collections.abc import Sequence
from pathlib import Path

import cv2
import numpy as np

from perceptlab.io import CACHE_READ_ERRORS, atomic_path, discard_cache, read_text, write_json

__all__ = [
    "FARNEBACK_MATLAB_DEFAULTS",
    "INPUT_SIZE",
    "SOURCES",
    "REDUCTIONS",
    "farneback_flow",
    "to_gray",
    "flow_to_hsv",
    "flow_frobenius_norm",
    "reduce_to_input",
    "InputNormalizer",
    "sequence_inputs",
    "cached_sequence_inputs",
]

# MATLAB R2017 ``opticalFlowFarneback`` defaults, mapped onto cv2.calcOpticalFlowFarneback:
#   NumPyramidLevels 3 -> levels=3; PyramidScale 0.5 -> pyr_scale=0.5;
#   NumIterations 3 -> iterations=3; NeighborhoodSize 5 -> poly_n=5;
#   FilterSize 15 -> winsize=15. MATLAB averages with a Gaussian window, hence the
#   Gaussian flag. MATLAB does not expose the polynomial-expansion sigma; 1.5 is the
#   value the issue fixes (OpenCV suggests 1.1 for poly_n=5, 1.5 for poly_n=7).
FARNEBACK_MATLAB_DEFAULTS = {
    "pyr_scale": 0.5,
    "levels": 3,
    "winsize": 15,
    "iterations": 3,
    "poly_n": 5,
    "poly_sigma": 1.5,
    "flags": cv2.OPTFLOW_FARNEBACK_GAUSSIAN,
}
INPUT_SIZE = (64, 48)  # (width, height) the paper fed to SqueezeNet
SOURCES = ("flow", "image")
REDUCTIONS = ("downsample", "crop")


def to_gray(image: np.ndarray) -> np.ndarray:
    """(H, W) uint8 luminance of an (H, W, 3) RGB or (H, W) grey uint8 image."""
    image = np.asarray(image)
    if image.dtype != np.uint8:
        raise ValueError(f"image must be uint8, got {image.dtype}")
    if image.ndim == 2:
        return image
    if image.ndim == 3 and image.shape[2] == 3:
        return cv2.cvtColor(image, cv2.COLOR_RGB2GRAY)
    raise ValueError(f"image must be (H, W) or (H, W, 3), got shape {image.shape}")


def farneback_flow(prev: np.ndarray, nxt: np.ndarray, **params) -> np.ndarray:
    """Dense flow (H, W, 2) float32 in pixels/frame from ``prev`` to ``nxt`` (section 2.2).

    Both images (H, W) grey or (H, W, 3) RGB uint8 of the same size. ``params`` override
    :data:`FARNEBACK_MATLAB_DEFAULTS` (unknown names raise). ``prev[y, x]`` moves to
    ``nxt[y + v, x + u]`` with ``(u, v) = flow[y, x]``.
    """
    unknown = set(params) - set(FARNEBACK_MATLAB_DEFAULTS)
    if unknown:
        raise ValueError(
            f"unknown Farneback parameter(s) {sorted(unknown)}; "
            f"allowed: {sorted(FARNEBACK_MATLAB_DEFAULTS)}"
        )
    p = {**FARNEBACK_MATLAB_DEFAULTS, **params}
    a, b = to_gray(prev), to_gray(nxt)
    if a.shape != b.shape:
        raise ValueError(f"frames differ in size: {a.shape} vs {b.shape}")
    return cv2.calcOpticalFlowFarneback(
        a,
        b,
        None,
        p["pyr_scale"],
        p["levels"],
        p["winsize"],
        p["iterations"],
        p["poly_n"],
        p["poly_sigma"],
        p["flags"],
    )


def flow_to_hsv(flow: np.ndarray, max_magnitude: float | None = None) -> np.ndarray:
    """The usual flow picture, (H, W, 3) RGB uint8: hue = direction, value = speed.

    ``max_magnitude`` (pixels/frame) maps to full brightness; None uses the frame's
    maximum. Saturation is full, so zero flow is black.
    """
    flow = np.asarray(flow, dtype=np.float32)
    if flow.ndim != 3 or flow.shape[2] != 2:
        raise ValueError(f"flow must be (H, W, 2), got shape {flow.shape}")
    mag, ang = cv2.cartToPolar(flow[..., 0], flow[..., 1])  # ang in radians, [0, 2 pi)
    top = float(mag.max()) if max_magnitude is None else float(max_magnitude)
    hsv = np.empty(flow.shape[:2] + (3,), np.uint8)
    hsv[..., 0] = (ang * (90.0 / np.pi)).astype(np.uint8) % 180  # OpenCV hue is 0..179
    hsv[..., 1] = 255
    hsv[..., 2] = np.clip(mag / top * 255.0, 0, 255).astype(np.uint8) if top > 0 else 0
    return cv2.cvtColor(hsv, cv2.COLOR_HSV2RGB)


def flow_frobenius_norm(flow: np.ndarray) -> float:
    """``||F||_F = sqrt(sum u^2 + v^2)`` of one (H, W, 2) flow: the image input of the
    recurrent baseline (section 3.3), in pixels/frame."""
    return float(np.sqrt(np.sum(np.square(flow, dtype=np.float64))))


def _centre_crop(a: np.ndarray, size: tuple[int, int]) -> np.ndarray:
    w, h = size
    H, W = a.shape[:2]
    if H < h or W < w:
        raise ValueError(f"cannot centre-crop {W}x{H} to {w}x{h}")
    y0, x0 = (H - h) // 2, (W - w) // 2
    return a[y0 : y0 + h, x0 : x0 + w]


def reduce_to_input(
    a: np.ndarray, reduction: str = "downsample", size: tuple[int, int] = INPUT_SIZE
) -> np.ndarray:
    """Shrink a flow (H, W, 2) or grey image (H, W) to ``size`` = (w, h), section 2.2.

    ``"downsample"`` averages over areas (cv2.INTER_AREA, so a 640x480 flow becomes the
    mean flow of each 10x10 block; values stay in full-resolution pixels/frame);
    ``"crop"`` keeps the centre ``w x h`` window at full resolution. Returns float32
    (h, w, C).
    """
    if reduction not in REDUCTIONS:
        raise ValueError(f"parameter 'reduction' must be one of {REDUCTIONS}, got {reduction!r}")
    a = np.asarray(a, dtype=np.float32)
    a = a[..., None] if a.ndim == 2 else a
    if reduction == "crop":
        out = _centre_crop(a, size)
    else:
        out = cv2.resize(a, size, interpolation=cv2.INTER_AREA)
        out = out[..., None] if out.ndim == 2 else out
    return np.ascontiguousarray(out, dtype=np.float32)


class InputNormalizer:
    """Mean subtraction and normalisation (section 2.2) with training-split statistics.

    ``fit(x)`` on (N, C, h, w) stores the per-channel mean and standard deviation;
    ``transform`` returns ``(x - mean) / std``. Statistics come from the training split
    only, so nothing about validation or test leaks into the inputs.
    """

    def fit(self, x: np.ndarray) -> InputNormalizer:
        x = np.asarray(x, dtype=np.float64)
        if x.ndim != 4 or len(x) == 0:
            raise ValueError(f"inputs must be (N, C, h, w) with N > 0, got {x.shape}")
        self.mean_ = x.mean(axis=(0, 2, 3)).astype(np.float32)
        self.std_ = np.maximum(x.std(axis=(0, 2, 3)), 1e-6).astype(np.float32)
        return self

    def transform(self, x: np.ndarray) -> np.ndarray:
        if not hasattr(self, "mean_"):
            raise RuntimeError("InputNormalizer.transform before fit")
        m, s = self.mean_[None, :, None, None], self.std_[None, :, None, None]
        return ((np.asarray(x, dtype=np.float32) - m) / s).astype(np.float32)


INPUT_ARRAYS = ("flow_downsample", "flow_crop", "image_downsample", "image_crop", "flow_norm")


def _cache_key(image_paths: Sequence[Path], params: dict, size: tuple[int, int]) -> dict:
    h = hashlib.sha1()
    for p in image_paths:
        st = Path(p).stat()
        h.update(f"{Path(p).name}:{st.st_size}:{st.st_mtime_ns}\n".encode())
    return {
        "version": 1,
        "farneback": {k: float(v) for k, v in params.items()},
        "size": list(size),
        "n_frames": len(image_paths),
        "images_sha1": h.hexdigest(),
    }


def cached_sequence_inputs(
    image_paths: Sequence[str | Path],
    cache_dir: str | Path,
    *,
    size: tuple[int, int] = INPUT_SIZE,
    **farneback,
) -> dict[str, np.ndarray] | None:
    """The arrays of :func:`sequence_inputs` if its cache in ``cache_dir`` is valid for
    these frames and parameters, else None (nothing is computed or written)."""
    paths = [Path(p) for p in image_paths]
    if len(paths) < 2:
        raise ValueError(f"need at least 2 frames for flow, got {len(paths)}")
    key = _cache_key(paths, {**FARNEBACK_MATLAB_DEFAULTS, **farneback}, size)
    npz, cfg = Path(cache_dir) / "inputs.npz", Path(cache_dir) / "config.json"
    if npz.exists() and cfg.exists():
        try:
            if json.loads(read_text(cfg)) != key:
                return None  # another config: rebuilt and overwritten, nothing is wrong
            with np.load(npz, allow_pickle=False) as z:
                arrays = {k: z[k] for k in z.files}
            missing = {*INPUT_ARRAYS} - set(arrays)
            if missing:
                raise KeyError(f"missing arrays {sorted(missing)}")
            bad = [k for k in INPUT_ARRAYS if len(arrays[k]) != len(paths)]
            if bad:
                raise ValueError(f"{bad} do not hold {len(paths)} frames")
            return arrays
        except CACHE_READ_ERRORS as exc:  # unreadable cache: delete it, it is rebuilt
            discard_cache(npz, exc)
            cfg.unlink(missing_ok=True)
    return None


def sequence_inputs(
    image_paths: Sequence[str | Path],
    cache_dir: str | Path,
    *,
    size: tuple[int, int] = INPUT_SIZE,
    progress: bool = False,
    **farneback,
) -> dict[str, np.ndarray]:
    """Every input option of one sequence, computed once and cached on disk (section 2.2).

    ``image_paths`` lists the sequence's RGB frames in time order. Frame i's flow is the
    Farneback flow from frame i-1 to frame i; frame 0 has no predecessor and gets a zero
    flow, so there is one input per image, aligned with the one label per image.
    Returns arrays with N = len(image_paths):

    ``flow_downsample``, ``flow_crop``   (N, 2, h, w) float32, pixels/frame
    ``image_downsample``, ``image_crop`` (N, 2, h, w) float32 in [0, 1]: the grey
                                         previous and current frame as two channels, so
                                         the same 2-channel network takes raw images
    ``flow_norm``                        (N,) float64, Frobenius norm of the full flow

    The cache is ``cache_dir/inputs.npz`` plus ``cache_dir/config.json``; it is reused
    when the config (Farneback parameters, size, frame names, sizes and times) matches,
    else rebuilt. Both are written atomically.
    """
    paths = [Path(p) for p in image_paths]
    cached = cached_sequence_inputs(paths, cache_dir, size=size, **farneback)
    if cached is not None:
        return cached
    params = {**FARNEBACK_MATLAB_DEFAULTS, **farneback}
    key = _cache_key(paths, params, size)
    cache_dir = Path(cache_dir)
    npz, cfg = cache_dir / "inputs.npz", cache_dir / "config.json"
    from tqdm.auto import tqdm

    out: dict[str, list] = {k: [] for k in INPUT_ARRAYS}
    prev = None
    for p in tqdm(paths, desc=f"flow {cache_dir.name}", disable=not progress, leave=False):
        img = cv2.imread(str(p), cv2.IMREAD_GRAYSCALE)
        if img is None:
            raise ValueError(f"cannot read image {p}")
        flow = (
            np.zeros(img.shape + (2,), np.float32)
            if prev is None
            else farneback_flow(prev, img, **farneback)
        )
        pair = np.stack([prev if prev is not None else img, img], axis=-1) / np.float32(255)
        for red in REDUCTIONS:
            out[f"flow_{red}"].append(reduce_to_input(flow, red, size).transpose(2, 0, 1))
            out[f"image_{red}"].append(reduce_to_input(pair, red, size).transpose(2, 0, 1))
        out["flow_norm"].append(flow_frobenius_norm(flow))
        prev = img
    arrays = {
        k: np.asarray(v, dtype=np.float64 if k == "flow_norm" else np.float32)
        for k, v in out.items()
    }
    with atomic_path(npz) as tmp:
        np.savez(tmp, **arrays)
    write_json(cfg, key)
    return arrays
