"""Malformed TUM sequences of paper 003 (trajectories, image lists, IMU, intrinsics, images)
and its caches (twin, flow inputs, feature memo): each hostile case names its file and line
or key, each benign variant (BOM, CRLF, commas, spaces in names) reads."""

from __future__ import annotations

import json
import shutil
from pathlib import Path

import cv2
import numpy as np
import pytest
from malformed import assert_names

from perceptlab.fidelity import feature_memo, twin
from perceptlab.fidelity.deep import flow as F
from perceptlab.fidelity.formats import (
    TumFormatError,
    load_sequence,
    read_file_list,
    read_imu,
    read_intrinsics,
    read_trajectory,
)
from perceptlab.io import CacheWarning, DataError

STUB = Path(__file__).resolve().parents[1] / "data_stubs" / "fidelity" / "flight_00"
ROW = "1.0 0 0 0 0 0 0 1"


def _file(tmp_path, name, body) -> Path:
    p = tmp_path / name
    p.write_bytes(body if isinstance(body, bytes) else body.encode())
    return p


# (id, bytes, line or None, words)
TRAJECTORY_BAD = [
    ("binary", b"\x89PNG\r\n\x1a\n\0\0\0\rIHDR", None, "binary file"),
    ("latin1", "# h\n0.5 0 0 0 0 0 0 1\n1.0 0 0 0 0 0 0 1 \xe9\n".encode("latin-1"), 3, "UTF-8"),
    ("inf", "# h\n1.0 0 0 inf 0 0 0 1\n", 2, "infinite"),
    ("nan-time", "nan 0 0 0 0 0 0 1\n", 1, "NaN"),
    ("duplicate-time", f"{ROW}\n{ROW}\n", 2, "does not increase"),
    ("columns", "1.0 0 0 0 0 0 0 1 9\n", 1, "9 columns"),
    ("empty-field", "1.0 0 0  0 0 0 1\n", 1, "7 columns"),
]


@pytest.mark.parametrize(
    "case, body, line, words", TRAJECTORY_BAD, ids=[c[0] for c in TRAJECTORY_BAD]
)
def test_trajectory_malformed(tmp_path, case, body, line, words):
    p = _file(tmp_path, "groundtruth.txt", body)
    with pytest.raises(TumFormatError) as exc:
        read_trajectory(p)
    assert isinstance(exc.value, DataError) and exc.value.line == line
    assert_names(exc.value, p, line, words)


TRAJECTORY_BENIGN = [
    (
        "bom-before-comment",
        b"\xef\xbb\xbf# timestamp tx ty tz qx qy qz qw\n" + ROW.encode() + b"\n",
    ),
    ("crlf", f"# h\r\n{ROW}\r\n".encode()),
    ("commas", ROW.replace(" ", ",").encode() + b"\n"),
    ("tabs-and-blank-lines", f"\n\t{ROW.replace(' ', chr(9))}\n\n".encode()),
]


@pytest.mark.parametrize("case, body", TRAJECTORY_BENIGN, ids=[c[0] for c in TRAJECTORY_BENIGN])
def test_trajectory_benign_variants_read(tmp_path, case, body):
    tr = read_trajectory(_file(tmp_path, "groundtruth.txt", body))
    np.testing.assert_allclose(tr.t, [1.0])
    np.testing.assert_allclose(tr.q, [[1, 0, 0, 0]])


def test_missing_list_names_the_file(tmp_path):
    with pytest.raises(TumFormatError) as exc:
        read_trajectory(tmp_path / "estimate.txt")
    assert_names(exc.value, tmp_path / "estimate.txt", None, "not found")


LIST_BAD = [
    ("absolute", "1.0 /etc/passwd\n", 1, "inside"),
    ("dotdot", "1.0 ../x.png\n", 1, "no '..'"),
    ("nan-time", "nan rgb/a.png\n", 1, "NaN"),
    ("decreasing", "2.0 rgb/a.png\n1.0 rgb/b.png\n", 2, "does not increase"),
    ("text-time", "one rgb/a.png\n", 1, "non-numeric"),
    ("extra-word", "1.0 rgb/a.png extra\n", 1, "3 columns"),
    ("binary", b"\0\0\0\0", None, "binary"),
]


@pytest.mark.parametrize("case, body, line, words", LIST_BAD, ids=[c[0] for c in LIST_BAD])
def test_image_list_malformed(tmp_path, case, body, line, words):
    p = _file(tmp_path, "rgb.txt", body)
    with pytest.raises(TumFormatError) as exc:
        read_file_list(p)
    assert_names(exc.value, p, line, words)


def test_image_list_name_with_spaces_reads_when_the_file_exists(tmp_path):
    (tmp_path / "rgb dir").mkdir()
    (tmp_path / "rgb dir" / "frame 1.png").write_bytes(b"x")
    t, names, _ = read_file_list(
        _file(tmp_path, "rgb.txt", "\ufeff# c\r\n1.0 rgb dir/frame 1.png\r\n")
    )
    assert names == ["rgb dir/frame 1.png"] and t.tolist() == [1.0]


def test_imu_wrong_columns_named(tmp_path):
    _file(tmp_path, "imu.txt", "1.0 0 0 9.8\n")
    with pytest.raises(TumFormatError) as exc:
        read_imu(tmp_path)
    assert_names(exc.value, tmp_path / "imu.txt", 1, "4 columns, expected 10")


# --------------------------------------------------------------------------- intrinsics

GOOD = {
    "fx": 64.0,
    "fy": 64.0,
    "cx": 63.5,
    "cy": 47.5,
    "width": 128,
    "height": 96,
    "depth_factor": 5000.0,
}


def _intr(tmp_path, **change) -> Path:
    d = {**GOOD, **change}
    d = {k: v for k, v in d.items() if v is not _DROP}
    (tmp_path / "intrinsics.json").write_text(json.dumps(d, indent=2))  # NaN/Infinity literals
    return tmp_path / "intrinsics.json"


_DROP = object()
INTRINSICS_BAD = [
    ("fx-nan", {"fx": float("nan")}, "fx", "finite"),
    ("fx-inf", {"fx": float("inf")}, "fx", "finite"),
    ("fy-minus-inf", {"fy": float("-inf")}, "fy", "finite"),
    ("cx-nan", {"cx": float("nan")}, "cx", "finite"),
    ("fx-negative", {"fx": -64.0}, "fx", "> 0"),
    ("fy-zero", {"fy": 0}, "fy", "> 0"),
    ("width-fraction", {"width": 128.5}, "width", "integer"),
    ("width-text", {"width": "128"}, "width", "a number"),
    ("height-zero", {"height": 0}, "height", "> 0"),
    ("height-missing", {"height": _DROP}, "height", "missing"),
    ("depth-factor-zero", {"depth_factor": 0}, "depth_factor", "> 0"),
    ("depth-factor-nan", {"depth_factor": float("nan")}, "depth_factor", "finite"),
    ("cx-outside", {"cx": 500.0}, "cx", "outside"),
    ("cy-negative", {"cy": -3.0}, "cy", "outside"),
    ("fx-bool", {"fx": True}, "fx", "a number"),
]


@pytest.mark.parametrize(
    "case, change, key, words", INTRINSICS_BAD, ids=[c[0] for c in INTRINSICS_BAD]
)
def test_intrinsics_malformed_names_file_line_and_key(tmp_path, case, change, key, words):
    p = _intr(tmp_path, **change)
    with pytest.raises(TumFormatError) as exc:
        read_intrinsics(tmp_path)
    assert exc.value.key == key
    lines = p.read_text().splitlines()
    line = next((i for i, ln in enumerate(lines, 1) if f'"{key}"' in ln), None)
    msg = assert_names(exc.value, p, line, words)
    assert f"{key}:" in msg


INTRINSICS_BAD_FILES = [
    ("binary", b"\0\x01", None, "binary"),
    ("list", b"[64, 64]", 1, "expected an object"),
    ("truncated", b'{\n "fx": 64,\n "fy": ', 3, "invalid JSON"),
    ("latin1", '{"fx": 64, "note": "\xe9"}'.encode("latin-1"), 1, "UTF-8"),
]


@pytest.mark.parametrize(
    "case, body, line, words", INTRINSICS_BAD_FILES, ids=[c[0] for c in INTRINSICS_BAD_FILES]
)
def test_intrinsics_malformed_files(tmp_path, case, body, line, words):
    p = _file(tmp_path, "intrinsics.json", body)
    with pytest.raises(TumFormatError) as exc:
        read_intrinsics(tmp_path)
    assert_names(exc.value, p, line, words)


def test_intrinsics_with_bom_and_crlf_read(tmp_path):
    p = _intr(tmp_path)
    p.write_bytes(b"\xef\xbb\xbf" + p.read_bytes().replace(b"\n", b"\r\n"))
    assert read_intrinsics(tmp_path).fx == 64.0


def _copy_stub(tmp_path) -> Path:
    dst = tmp_path / "seq with space"
    shutil.copytree(STUB, dst)
    return dst


def test_sequence_in_a_folder_with_spaces_loads(tmp_path):
    seq = load_sequence(_copy_stub(tmp_path))
    assert seq.rgb(0).shape == (96, 128, 3)


def test_intrinsics_size_against_the_images(tmp_path):
    root = _copy_stub(tmp_path)
    d = json.loads((root / "intrinsics.json").read_text())
    d["width"], d["height"], d["cx"], d["cy"] = 640, 480, 319.5, 239.5
    (root / "intrinsics.json").write_text(json.dumps(d))
    with pytest.raises(TumFormatError) as exc:
        load_sequence(root)
    assert_names(exc.value, root / "intrinsics.json", None, "640x480 do not match the images")


def test_depth_image_of_another_size_names_the_file_and_list_line(tmp_path):
    seq = load_sequence(_copy_stub(tmp_path))
    cv2.imwrite(str(seq.depth_files[1]), np.zeros((10, 10), np.uint16))
    with pytest.raises(TumFormatError) as exc:
        seq.depth(1)
    assert_names(exc.value, seq.depth_files[1], None, "intrinsics say 128x96 (listed at")
    assert "depth.txt:4" in str(exc.value)


# --------------------------------------------------------------------------- caches


def _frames(tmp_path, n=3):
    rng = np.random.default_rng(0)
    base = (rng.random((40, 48)) * 255).astype(np.uint8)
    paths = []
    for i in range(n):
        paths.append(tmp_path / f"f{i}.png")
        cv2.imwrite(str(paths[-1]), np.roll(base, i, axis=1))
    return paths


def _trunc(p):
    p.write_bytes(p.read_bytes()[:64])


def _garbage(p):
    p.write_bytes(b"not a zip at all")


def _missing_array(p):
    np.savez(p, flow_crop=np.zeros((3, 2, 2, 2), np.float32))


def _short(p):
    with np.load(p) as z:
        arrays = {k: z[k][:1] for k in z.files}
    np.savez(p, **arrays)


@pytest.mark.parametrize("corrupt", [_trunc, _garbage, _missing_array, _short])
def test_flow_cache_unreadable_is_deleted_and_rebuilt(tmp_path, corrupt):
    paths, cache = _frames(tmp_path), tmp_path / "cache"
    first = F.sequence_inputs(paths, cache, size=(8, 8))
    corrupt(cache / "inputs.npz")
    with pytest.warns(CacheWarning, match=r"inputs.npz: unreadable cache"):
        again = F.sequence_inputs(paths, cache, size=(8, 8))
    for k in first:
        np.testing.assert_array_equal(again[k], first[k])
    assert F.cached_sequence_inputs(paths, cache, size=(8, 8)) is not None


def test_flow_cache_corrupt_config_is_rebuilt(tmp_path):
    paths, cache = _frames(tmp_path), tmp_path / "cache"
    F.sequence_inputs(paths, cache, size=(8, 8))
    (cache / "config.json").write_bytes(b"\0\0")
    with pytest.warns(
        CacheWarning, match=r"inputs.npz: unreadable cache \(DataError: .*config.json"
    ):
        assert F.cached_sequence_inputs(paths, cache, size=(8, 8)) is None
    assert not (cache / "inputs.npz").exists()


@pytest.mark.parametrize("corrupt", [_trunc, _garbage])
def test_feature_memo_unreadable_is_deleted_and_rebuilt(tmp_path, corrupt, monkeypatch):
    monkeypatch.setattr(feature_memo, "image_features", lambda img: np.full(99, img.mean()))
    paths, memo = _frames(tmp_path), tmp_path / "memo" / feature_memo.MEMO_NAME
    first = feature_memo.image_features_of(paths, memo)
    corrupt(memo)
    with pytest.warns(CacheWarning, match=rf"{memo.name}: unreadable cache"):
        again = feature_memo.image_features_of(paths, memo)
    np.testing.assert_array_equal(first, again)
    assert feature_memo.memo_covers(paths, memo)


def test_twin_cache_rebuilds_a_corrupt_stamp_or_a_lost_flight(tmp_path, monkeypatch):
    built = []

    def fake(out, cfg, processes, progress):
        built.append(cfg.seed)
        for i in range(cfg.n_flights):
            (out / f"flight_{i:02d}").mkdir()
            (out / f"flight_{i:02d}" / "rgb.txt").write_text("")

    monkeypatch.setattr(twin, "_write_flights", fake)
    cfg = twin.TwinConfig(seed=3, n_flights=2)
    d = tmp_path / "fidelity"
    assert len(twin.ensure_twin(d, cfg)) == 2 and built == [3]
    assert len(twin.ensure_twin(d, cfg)) == 2 and built == [3]
    (d / "twin_config.json").write_text("{")
    with pytest.warns(CacheWarning, match="twin_config.json: unreadable cache key"):
        twin.ensure_twin(d, cfg)
    shutil.rmtree(d / "flight_01")
    with pytest.warns(CacheWarning, match="fidelity: corrupt cache"):
        assert len(twin.ensure_twin(d, cfg)) == 2
    assert built == [3, 3, 3]
