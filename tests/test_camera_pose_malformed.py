"""Malformed Cambridge pose lists, Panoptic calibrations, fc7 caches, weight checkpoints and
twin caches of paper 004: each hostile case names its file (and line), each benign one reads."""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pytest
import torch
from malformed import assert_names, needs_real

from perceptlab.camera_pose import features, twin
from perceptlab.camera_pose.formats import (
    FormatError,
    PanopticCamera,
    read_cambridge,
    read_panoptic_calibration,
    write_panoptic_calibration,
)
from perceptlab.geometry import so3_exp
from perceptlab.io import CacheWarning, DataError, MissingFileError

HEADER = "Visual Landmark Dataset V1\nImageFile, Camera Position [X Y Z W P Q R]\n\n"
ROW = "seq1/a.png 1 2 3 1 0 0 0"


def _list(tmp_path, body: bytes | str, images=("seq1/a.png",)) -> Path:
    for name in images:
        (tmp_path / name).parent.mkdir(parents=True, exist_ok=True)
        (tmp_path / name).write_bytes(b"x")
    p = tmp_path / "dataset_train.txt"
    p.write_bytes(body if isinstance(body, bytes) else body.encode())
    return p


# (id, file bytes, line or None, words in the message)
CAMBRIDGE_BAD = [
    ("binary", b"\x89PNG\r\n\x1a\n\0\0\0\rIHDR", None, "binary file"),
    (
        "latin1",
        (HEADER + ROW + "\nseq1/a.png 1 2 3 1 0 0 0 \xe9t\xe9\n").encode("latin-1"),
        5,
        "not UTF-8",
    ),
    ("inf", HEADER + "seq1/a.png 1 2 inf 1 0 0 0\n", 4, "non-finite"),
    ("nan-quat", HEADER + "seq1/a.png 1 2 3 nan 0 0 0\n", 4, "non-finite"),
    ("absolute", HEADER + "/etc/passwd 1 2 3 1 0 0 0\n", 4, "inside"),
    ("dotdot", HEADER + "../outside.png 1 2 3 1 0 0 0\n", 4, "no '..'"),
    ("no-rows", HEADER, 3, "no pose rows"),
    ("empty", "", 1, "bad header"),
    ("extra-number", HEADER + "seq1/a.png 9 1 2 3 1 0 0 0\n", 4, "8 columns"),
    ("seven", HEADER + "seq1/a.png 1 2 3 1 0 0\n", 4, "8 columns"),
]


@pytest.mark.parametrize(
    "case, body, line, words", CAMBRIDGE_BAD, ids=[c[0] for c in CAMBRIDGE_BAD]
)
def test_cambridge_malformed(tmp_path, case, body, line, words):
    p = _list(tmp_path, body)
    with pytest.raises(DataError) as exc:
        read_cambridge(p, check_images=case != "absolute")
    assert isinstance(exc.value, FormatError | DataError)
    assert_names(exc.value, p, line, words)


def test_cambridge_missing_file(tmp_path):
    with pytest.raises(MissingFileError) as exc:
        read_cambridge(tmp_path / "dataset_test.txt")
    assert isinstance(exc.value, FileNotFoundError)
    assert_names(exc.value, tmp_path / "dataset_test.txt", None, "not found")


CAMBRIDGE_BENIGN = [
    ("crlf", (HEADER + ROW + "\n").replace("\n", "\r\n"), ("seq1/a.png",)),
    ("bom", "\ufeff" + HEADER + ROW + "\n", ("seq1/a.png",)),
    ("space-in-path", HEADER + "seq 1/frame 001.png 1 2 3 1 0 0 0\n", ("seq 1/frame 001.png",)),
    ("tabs", HEADER + ROW.replace(" ", "\t") + "\n", ("seq1/a.png",)),
    ("trailing-blank-lines", HEADER + ROW + "\n\n  \n", ("seq1/a.png",)),
]


@pytest.mark.parametrize(
    "case, body, images", CAMBRIDGE_BENIGN, ids=[c[0] for c in CAMBRIDGE_BENIGN]
)
def test_cambridge_benign_variants_read(tmp_path, case, body, images):
    s = read_cambridge(_list(tmp_path, body, images))
    assert s.images == list(images)
    np.testing.assert_allclose(s.xyz, [[1, 2, 3]])
    np.testing.assert_allclose(s.wpqr, [[1, 0, 0, 0]])


def test_cambridge_real_lists_read():
    root = needs_real("cambridge_shopfacade")
    assert len(read_cambridge(root / "dataset_train.txt", check_images=False)) == 231


# --------------------------------------------------------------------------- Panoptic


def _cam(name="01_01", R=None):
    R = np.eye(3) if R is None else R
    K = np.array([[500.0, 0, 32], [0, 500, 32], [0, 0, 1]])
    return PanopticCamera(name, 1, int(name[3:]), K, np.zeros(5), R, np.array([0.0, 0, 100]))


def _calib(tmp_path, edit=None) -> tuple[Path, int]:
    """A two-camera calibration with ``edit(cameras[1])`` applied; -> path, line of camera 1."""
    p = write_panoptic_calibration(tmp_path / "calibration_x.json", [_cam(), _cam("01_02")], 64, 64)
    data = json.loads(p.read_text())
    if edit is not None:
        edit(data["cameras"][1])
    p.write_text(json.dumps(data, indent=1))
    lines = p.read_text().splitlines()
    name = data["cameras"][1].get("name")
    hits = [i for i, ln in enumerate(lines, 1) if f'"name": {json.dumps(name)}' in ln]
    return p, hits[-1]


def _set(field, value):
    def edit(c):
        c[field] = value

    return edit


SHEAR = [[1, 0.5, 0], [0, 1, 0], [0, 0, 1]]  # determinant 1, not orthonormal
PANOPTIC_BAD = [
    ("R-nan", _set("R", [[float("nan"), 0, 0], [0, 1, 0], [0, 0, 1]]), "non-finite"),
    ("R-shear-det-1", _set("R", SHEAR), "not a rotation"),
    ("R-reflection", _set("R", [[1, 0, 0], [0, 1, 0], [0, 0, -1]]), "reflection"),
    ("R-scaled", _set("R", (2 * np.eye(3)).tolist()), "not a rotation"),
    (
        "R-off-by-1e-5",
        _set("R", (np.eye(3) + 1e-5 * np.triu(np.ones((3, 3)), 1)).tolist()),
        "not a rotation",
    ),
    ("K-zeros", _set("K", np.zeros((3, 3)).tolist()), "positive focal"),
    ("K-negative-fx", _set("K", [[-500, 0, 32], [0, 500, 32], [0, 0, 1]]), "positive focal"),
    ("K-bottom-row", _set("K", [[500, 0, 32], [0, 500, 32], [0, 0, 0]]), "last row"),
    ("K-inf", _set("K", [[float("inf"), 0, 32], [0, 500, 32], [0, 0, 1]]), "non-finite"),
    ("t-inf", _set("t", [[float("inf")], [0], [100]]), "non-finite"),
    ("t-short", _set("t", [[0], [0]]), "t 3x1"),
    ("distCoef-nan", _set("distCoef", [float("nan"), 0, 0, 0, 0]), "non-finite"),
    ("K-text", _set("K", "identity"), "non-numeric"),
    ("panel-text", _set("panel", "a"), "panel must be an integer"),
    ("node-fraction", _set("node", 1.5), "node must be an integer"),
    ("distCoef-3", _set("distCoef", [0.1, 0, 0]), "distCoef must hold"),
    ("resolution-text", _set("resolution", "vga"), "resolution must be"),
    ("resolution-zero", _set("resolution", [0, 64]), "resolution must be"),
    ("principal-point-outside", _set("resolution", [16, 16]), "outside the 16x16 image"),
    ("name-duplicate", _set("name", "01_01"), "duplicate camera name (first at line"),
    ("name-empty", _set("name", ""), "name must be"),
    ("name-null", _set("name", None), "name must be"),
]


@pytest.mark.parametrize("case, edit, words", PANOPTIC_BAD, ids=[c[0] for c in PANOPTIC_BAD])
def test_panoptic_malformed_names_file_and_line(tmp_path, case, edit, words):
    p, line = _calib(tmp_path, edit)
    with pytest.raises(FormatError) as exc:
        read_panoptic_calibration(p)
    msg = assert_names(exc.value, p, line, words)
    assert "camera 1" in msg or "01_0" in msg


PANOPTIC_BAD_FILES = [
    ("binary", b"\0\x01\x02", None, "binary file"),
    ("not-object", b"[1, 2]", 1, "'cameras' list"),
    ("cameras-dict", b'{"cameras": {"a": 1}}', 1, "'cameras' list"),
    ("cameras-empty", b'{\n "cameras": []}', 2, "empty"),
    ("camera-not-object", b'{"cameras": [3]}', 1, "expected an object"),
    ("truncated", b'{"cameras": [\n {"name": "01_01",', 2, "invalid JSON"),
]


@pytest.mark.parametrize(
    "case, body, line, words", PANOPTIC_BAD_FILES, ids=[c[0] for c in PANOPTIC_BAD_FILES]
)
def test_panoptic_malformed_files(tmp_path, case, body, line, words):
    p = tmp_path / "calibration_y.json"
    p.write_bytes(body)
    with pytest.raises(DataError) as exc:
        read_panoptic_calibration(p)
    assert_names(exc.value, p, line, words)


def test_panoptic_missing_file(tmp_path):
    with pytest.raises(FileNotFoundError, match="calibration_z.json: Panoptic calibration"):
        read_panoptic_calibration(tmp_path / "calibration_z.json")


def test_panoptic_benign_bom_crlf_and_rounded_rotation(tmp_path):
    R = np.round(so3_exp([0.3, -0.2, 0.1]), 7)  # 7 printed digits: within the 1e-6 tolerance
    p = write_panoptic_calibration(tmp_path / "c.json", [_cam("01_01", R), _cam("01_02")], 64, 64)
    p.write_bytes(b"\xef\xbb\xbf" + p.read_bytes().replace(b"\n", b"\r\n"))
    cams = read_panoptic_calibration(p)
    assert [c.name for c in cams] == ["01_01", "01_02"]


def test_panoptic_real_calibration_reads_all_cameras():
    p = needs_real("panoptic", "calibration_160906_band2.json")
    assert len({c.name for c in read_panoptic_calibration(p)}) == 520


# --------------------------------------------------------------------------- fc7 cache


class _FakeFC7(torch.nn.Module):
    built = 0

    def __init__(self, weights_path=None, seed=0):
        super().__init__()
        type(self).built += 1

    def forward(self, x):
        return x.mean(dim=(1, 2, 3))[:, None].repeat(1, 4096)


def _images(tmp_path, n=2):
    import cv2

    paths = []
    for i in range(n):
        paths.append(tmp_path / f"im {i}.png")
        cv2.imwrite(str(paths[-1]), np.full((8, 8, 3), 40 * i, np.uint8))
    return paths


def _corrupt_truncate(f: Path):
    f.write_bytes(f.read_bytes()[:40])


def _corrupt_shape(f: Path):
    np.save(f, np.zeros((3, 7), np.float32))


def _corrupt_nan(f: Path):
    np.save(f, np.full((2, 4096), np.nan, np.float32))


def _corrupt_pickle(f: Path):
    np.save(f, np.array([{"a": 1}], dtype=object), allow_pickle=True)


@pytest.mark.parametrize(
    "corrupt", [_corrupt_truncate, _corrupt_shape, _corrupt_nan, _corrupt_pickle]
)
def test_fc7_cache_unreadable_is_deleted_rebuilt_and_named(tmp_path, monkeypatch, corrupt):
    monkeypatch.setattr(features, "VGG19FC7", _FakeFC7)
    paths, cache = _images(tmp_path), tmp_path / "cache"
    first, info = features.extract_fc7(paths, size=8, cache_dir=cache)
    assert not info["cached"]
    (f,) = cache.glob("vgg19_fc7_*.npy")
    corrupt(f)
    with pytest.warns(CacheWarning, match=rf"{f.name}: unreadable cache"):
        again, info = features.extract_fc7(paths, size=8, cache_dir=cache)
    assert not info["cached"]
    np.testing.assert_array_equal(again, first)
    _, info = features.extract_fc7(paths, size=8, cache_dir=cache)
    assert info["cached"]


# --------------------------------------------------------------------------- checkpoints


def _net():
    torch.manual_seed(0)
    return torch.nn.Sequential(torch.nn.Linear(3, 4), torch.nn.ReLU(), torch.nn.Linear(4, 2))


def _half_keys(p):
    sd = _net().state_dict()
    torch.save({k: v for k, v in list(sd.items())[:2]}, p)


def _wrong_shape(p):
    sd = _net().state_dict()
    sd["2.weight"] = torch.zeros(5, 4)
    torch.save(sd, p)


def _extra_key(p):
    torch.save({**_net().state_dict(), "3.weight": torch.zeros(1)}, p)


def _truncated(p):
    torch.save(_net().state_dict(), p)
    p.write_bytes(p.read_bytes()[:100])


def _not_torch(p):
    p.write_text("hello")


CHECKPOINT_BAD = [
    ("half-keys", _half_keys, "Missing key"),
    ("wrong-shape", _wrong_shape, "size mismatch"),
    ("extra-key", _extra_key, "Unexpected key"),
    ("truncated", _truncated, "cannot read checkpoint"),
    ("not-torch", _not_torch, "cannot read checkpoint"),
]


@pytest.mark.parametrize("case, make, words", CHECKPOINT_BAD, ids=[c[0] for c in CHECKPOINT_BAD])
def test_weight_checkpoints_load_strictly_and_name_the_file(tmp_path, case, make, words):
    p = tmp_path / "vgg19 weights.pth"
    make(p)
    with pytest.raises(ValueError) as exc:
        features.load_weights(_net(), p)
    msg = str(exc.value)
    assert str(p) in msg and words.lower() in msg.lower(), msg


def test_weight_checkpoint_of_train_fit_layout_loads(tmp_path):
    p = tmp_path / "last.pt"
    torch.save({"model": _net().state_dict(), "epoch": 3}, p)
    net = torch.nn.Sequential(torch.nn.Linear(3, 4), torch.nn.ReLU(), torch.nn.Linear(4, 2))
    features.load_weights(net, p)
    torch.testing.assert_close(net[0].weight, _net()[0].weight)


# --------------------------------------------------------------------------- twin cache


def test_twin_cache_rebuilds_on_a_corrupt_stamp_and_a_key_change(tmp_path, monkeypatch):
    built = []

    def fake_write_twins(out, progress=True, **cfg):
        built.append(cfg)
        (Path(out) / "Dome").mkdir()

    monkeypatch.setattr(twin, "write_twins", fake_write_twins)
    d = tmp_path / "camera_pose"
    assert twin.ensure_twins(d, {"seed": 0}) is True
    assert twin.ensure_twins(d, {"seed": 0}) is False
    (d / "twin_config.json").write_text('{"seed": ')
    with pytest.warns(CacheWarning, match="twin_config.json: unreadable cache key"):
        assert twin.ensure_twins(d, {"seed": 0}) is True
    assert twin.ensure_twins(d, {"seed": 1}) is True
    assert built == [{"seed": 0}, {"seed": 0}, {"seed": 1}]
    assert sorted(p.name for p in tmp_path.iterdir()) == ["camera_pose"]
