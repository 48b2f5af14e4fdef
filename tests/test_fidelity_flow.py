"""Farneback flow, the flow picture, preprocessing options and the per-sequence cache."""

from __future__ import annotations

import cv2
import numpy as np
import pytest

from perceptlab.fidelity.deep import flow as F


def _texture(h=120, w=160, seed=0):
    rng = np.random.default_rng(seed)
    img = cv2.GaussianBlur(rng.uniform(0, 255, (h, w)).astype(np.float32), (0, 0), 2.0)
    return cv2.normalize(img, None, 0, 255, cv2.NORM_MINMAX).astype(np.uint8)


def _shift(img, dx, dy):
    M = np.float32([[1, 0, dx], [0, 1, dy]])
    return cv2.warpAffine(img, M, img.shape[::-1], borderMode=cv2.BORDER_REFLECT)


def test_farneback_recovers_a_known_translation():
    a = _texture()
    b = _shift(a, 3.0, -2.0)
    flow = F.farneback_flow(a, b)
    assert flow.shape == a.shape + (2,) and flow.dtype == np.float32
    inner = flow[20:-20, 20:-20].reshape(-1, 2)
    np.testing.assert_allclose(np.median(inner, axis=0), [3.0, -2.0], atol=0.15)


def test_farneback_defaults_are_matlabs_and_unknown_parameters_fail():
    d = F.FARNEBACK_MATLAB_DEFAULTS
    assert (
        d["pyr_scale"],
        d["levels"],
        d["winsize"],
        d["iterations"],
        d["poly_n"],
        d["poly_sigma"],
    ) == (0.5, 3, 15, 3, 5, 1.5)
    assert d["flags"] == cv2.OPTFLOW_FARNEBACK_GAUSSIAN
    a = _texture()
    with pytest.raises(ValueError, match="windowsize"):
        F.farneback_flow(a, a, windowsize=9)
    with pytest.raises(ValueError, match="differ in size"):
        F.farneback_flow(a, a[:-1])
    # an RGB frame and its grey version give the same flow
    rgb = np.repeat(a[..., None], 3, axis=2)
    np.testing.assert_array_equal(F.farneback_flow(rgb, rgb), F.farneback_flow(a, a))


def test_flow_to_hsv_colours_encode_direction_and_speed():
    flow = np.zeros((4, 4, 2), np.float32)
    flow[0, 0] = (2, 0)  # right -> hue 0 (red)
    flow[1, 1] = (-2, 0)  # left -> hue 180 deg (cyan)
    flow[2, 2] = (1, 0)  # right, half speed -> half brightness
    pic = F.flow_to_hsv(flow)
    assert pic.shape == (4, 4, 3) and pic.dtype == np.uint8
    assert tuple(pic[0, 0]) == (255, 0, 0)
    assert pic[1, 1, 0] == 0 and pic[1, 1, 1] == 255 and pic[1, 1, 2] == 255
    assert abs(int(pic[2, 2, 0]) - 127) <= 1
    assert tuple(pic[3, 3]) == (0, 0, 0)  # no motion is black
    with pytest.raises(ValueError, match="H, W, 2"):
        F.flow_to_hsv(np.zeros((4, 4)))


def test_frobenius_norm():
    flow = np.zeros((2, 3, 2), np.float32)
    flow[..., 0], flow[0, 0, 1] = 1.0, 2.0
    assert F.flow_frobenius_norm(flow) == pytest.approx(np.sqrt(6 + 4))


def test_reduce_to_input_downsample_and_centre_crop():
    const = np.full((480, 640, 2), (1.5, -0.5), np.float32)
    down = F.reduce_to_input(const, "downsample")
    assert down.shape == (48, 64, 2)
    np.testing.assert_allclose(down[..., 0], 1.5, rtol=1e-6)
    yy, xx = np.mgrid[0:480, 0:640]
    img = (yy * 1000 + xx).astype(np.float32)
    crop = F.reduce_to_input(img, "crop")
    assert crop.shape == (48, 64, 1)
    assert crop[0, 0, 0] == (480 - 48) // 2 * 1000 + (640 - 64) // 2
    # area averaging: each output pixel is the mean of its 10x10 block
    assert F.reduce_to_input(img, "downsample")[0, 0, 0] == pytest.approx(img[:10, :10].mean())
    with pytest.raises(ValueError, match="'reduction'"):
        F.reduce_to_input(img, "resize")
    with pytest.raises(ValueError, match="centre-crop"):
        F.reduce_to_input(img[:40, :40], "crop")


def test_input_normalizer_uses_training_statistics():
    rng = np.random.default_rng(1)
    x = rng.normal([[[[3.0]], [[-1.0]]]], [[[[2.0]], [[0.5]]]], size=(50, 2, 6, 8))
    norm = F.InputNormalizer().fit(x)
    z = norm.transform(x)
    np.testing.assert_allclose(z.mean(axis=(0, 2, 3)), 0, atol=1e-5)
    np.testing.assert_allclose(z.std(axis=(0, 2, 3)), 1, atol=1e-4)
    with pytest.raises(RuntimeError):
        F.InputNormalizer().transform(x)


def _write_frames(folder, n=4, dx=2.0):
    folder.mkdir(parents=True, exist_ok=True)
    base = _texture(96, 128)
    paths = []
    for i in range(n):
        p = folder / f"{i:03d}.png"
        cv2.imwrite(str(p), np.repeat(_shift(base, dx * i, 0)[..., None], 3, axis=2))
        paths.append(p)
    return paths


def test_sequence_inputs_shapes_alignment_and_cache(tmp_path, monkeypatch):
    paths = _write_frames(tmp_path / "rgb")
    out = F.sequence_inputs(paths, tmp_path / "cache", size=(32, 24))
    for k in ("flow_downsample", "flow_crop", "image_downsample", "image_crop"):
        assert out[k].shape == (4, 2, 24, 32), k
    assert out["flow_norm"].shape == (4,)
    assert out["flow_norm"][0] == 0 and np.all(out["flow_norm"][1:] > 0)
    # frame i's flow is frame i-1 -> i: about +2 px horizontally in the centre crop
    assert np.median(out["flow_crop"][2, 0]) == pytest.approx(2.0, abs=0.2)
    # the image pair: channel 0 previous frame, channel 1 this frame
    np.testing.assert_array_equal(out["image_crop"][2, 0], out["image_crop"][1, 1])

    def boom(*a, **k):
        raise AssertionError("flow recomputed despite a valid cache")

    monkeypatch.setattr(F, "farneback_flow", boom)
    again = F.sequence_inputs(paths, tmp_path / "cache", size=(32, 24))
    np.testing.assert_array_equal(again["flow_crop"], out["flow_crop"])
    # other parameters or other frames invalidate the cache
    with pytest.raises(AssertionError, match="recomputed"):
        F.sequence_inputs(paths, tmp_path / "cache", size=(32, 24), winsize=9)
    with pytest.raises(AssertionError, match="recomputed"):
        F.sequence_inputs(paths[:3], tmp_path / "cache", size=(32, 24))


def test_sequence_inputs_names_an_unreadable_frame(tmp_path):
    paths = _write_frames(tmp_path / "rgb", n=3)
    paths[1].write_bytes(b"not a png")
    with pytest.raises(ValueError, match="001.png"):
        F.sequence_inputs(paths, tmp_path / "cache")
    with pytest.raises(ValueError, match="at least 2"):
        F.sequence_inputs(paths[:1], tmp_path / "cache")
