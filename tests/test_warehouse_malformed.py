"""Malformed warehouse data folders (camera.json, annotations JSON lines, depth and RGB
images, free-space lists) and the twin cache: each hostile case names its file and line or
key, each benign variant (BOM, CRLF, spaces in the folder) reads."""

from __future__ import annotations

import json
import shutil
from pathlib import Path

import cv2
import numpy as np
import pytest
from malformed import assert_names

from perceptlab.io import CacheWarning, DataError, MissingFileError
from perceptlab.warehouse import twin
from perceptlab.warehouse.formats import load_annotations, load_camera, load_freespace, read_depth

STUBS = Path(__file__).resolve().parents[1] / "data_stubs" / "warehouse"


@pytest.fixture
def wh(tmp_path) -> Path:
    d = tmp_path / "ware house"  # a space in the folder is benign
    shutil.copytree(STUBS, d)
    return d


def _camera(d: Path, **change):
    rec = json.loads((d / "camera.json").read_text())
    for k, v in change.items():
        if v is _DROP:
            rec.pop(k)
        else:
            rec[k] = v
    (d / "camera.json").write_text(json.dumps(rec, indent=2))
    return d / "camera.json"


_DROP = object()
CAMERA_BAD = [
    ("fx-negative", {"fx": -150.0}, "fx", "> 0"),
    ("fx-nan", {"fx": float("nan")}, "fx", "finite"),
    ("fy-zero", {"fy": 0}, "fy", "> 0"),
    ("fy-inf", {"fy": float("inf")}, "fy", "finite"),
    ("depth-scale-zero", {"depth_scale": 0}, "depth_scale", "> 0"),
    ("depth-scale-negative", {"depth_scale": -1000}, "depth_scale", "> 0"),
    ("depth-scale-nan", {"depth_scale": float("nan")}, "depth_scale", "finite"),
    ("width-fraction", {"width": 160.5}, "width", "integer"),
    ("height-text", {"height": "120"}, "height", "a number"),
    ("height-missing", {"height": _DROP}, "height", "missing"),
    ("cx-outside", {"cx": 1e4}, "cx", "outside"),
    ("cy-nan", {"cy": float("nan")}, "cy", "finite"),
]


@pytest.mark.parametrize("case, change, key, words", CAMERA_BAD, ids=[c[0] for c in CAMERA_BAD])
def test_camera_malformed_names_file_line_and_key(wh, case, change, key, words):
    p = _camera(wh, **change)
    with pytest.raises(DataError) as exc:
        load_camera(wh)
    assert exc.value.key == key
    line = next((i for i, ln in enumerate(p.read_text().splitlines(), 1) if f'"{key}"' in ln), None)
    assert_names(exc.value, p, line, words)


CAMERA_BAD_FILES = [
    ("binary", b"\x89PNG\r\n\x1a\n\0", None, "binary"),
    ("array", b"[150, 150]", 1, "expected a JSON object"),
    ("truncated", b'{\n "fx": 150,\n', 3, "invalid JSON"),
]


@pytest.mark.parametrize(
    "case, body, line, words", CAMERA_BAD_FILES, ids=[c[0] for c in CAMERA_BAD_FILES]
)
def test_camera_malformed_files(wh, case, body, line, words):
    (wh / "camera.json").write_bytes(body)
    with pytest.raises(DataError) as exc:
        load_camera(wh)
    assert_names(exc.value, wh / "camera.json", line, words)


def test_camera_missing_is_a_file_not_found(wh):
    (wh / "camera.json").unlink()
    with pytest.raises(MissingFileError) as exc:
        load_camera(wh)
    assert isinstance(exc.value, FileNotFoundError)
    assert_names(exc.value, wh / "camera.json", None, "missing")


def test_camera_with_bom_and_crlf_reads(wh):
    p = wh / "camera.json"
    p.write_bytes(b"\xef\xbb\xbf" + p.read_bytes().replace(b"\n", b"\r\n"))
    cam, rec = load_camera(wh)
    assert cam.width == 160 and rec["depth_scale"] == 1000.0


# --------------------------------------------------------------------------- annotations


def _edit(rec, **change):
    for k, v in change.items():
        rec[k] = v


def _kp(index, col, value):
    def edit(rec):
        rec["keypoints"][index][col] = value

    return edit


ANNOTATION_BAD = [
    ("confidence-above-1", _kp(3, 2, 1.5), "confidence 1.5 is outside [0, 1]"),
    ("confidence-negative", _kp(0, 2, -0.1), "outside [0, 1]"),
    ("keypoint-depth-negative", _kp(0, 3, -2.0), "negative"),
    ("keypoint-inf", _kp(0, 0, float("inf")), "non-finite"),
    (
        "distance-clustered-nan",
        lambda r: _edit(r, distance_clustered=float("nan")),
        "distance_clustered",
    ),
    ("distance-clustered-zero", lambda r: _edit(r, distance_clustered=0), "distance_clustered"),
    ("position-nan", lambda r: _edit(r, position=[float("nan"), 1.0]), "'position'"),
    ("position-short", lambda r: _edit(r, position=[1.0]), "'position'"),
    ("image-dotdot", lambda r: _edit(r, image="../../etc/passwd"), "inside the data folder"),
    ("image-absolute", lambda r: _edit(r, image="/tmp/x.png"), "inside the data folder"),
    ("depth-map-number", lambda r: _edit(r, depth_map=7), "relative file path"),
    ("box-text", lambda r: _edit(r, box="wide"), "non-numeric"),
    ("keypoint-text", _kp(1, 0, "left"), "non-numeric"),
]


@pytest.mark.parametrize("case, mutate, words", ANNOTATION_BAD, ids=[c[0] for c in ANNOTATION_BAD])
def test_annotation_malformed_names_file_and_line(wh, case, mutate, words):
    path = wh / "annotations_train.jsonl"
    lines = path.read_text().splitlines()
    rec = json.loads(lines[2])
    mutate(rec)
    lines[2] = json.dumps(rec)
    path.write_text("\n".join(lines) + "\n")
    with pytest.raises(DataError) as exc:
        load_annotations(path, load_camera(wh)[0])
    assert_names(exc.value, path, 3, words)


def test_annotation_binary_and_latin1_named(wh):
    path = wh / "annotations_test.jsonl"
    path.write_bytes(b"\0\x01\x02")
    with pytest.raises(DataError) as exc:
        load_annotations(path, load_camera(wh)[0])
    assert_names(exc.value, path, None, "binary")
    path.write_bytes(b'{"frame": "\xe9"}\n')
    with pytest.raises(DataError) as exc:
        load_annotations(path, load_camera(wh)[0])
    assert_names(exc.value, path, 1, "UTF-8")


def test_annotation_crlf_and_bom_read(wh):
    path = wh / "annotations_test.jsonl"
    want = load_annotations(path, load_camera(wh)[0])
    path.write_bytes(b"\xef\xbb\xbf" + path.read_bytes().replace(b"\n", b"\r\n"))
    got = load_annotations(path, load_camera(wh)[0])
    np.testing.assert_array_equal(got.keypoints, want.keypoints)


# --------------------------------------------------------------------------- images


def _first_depth(wh) -> Path:
    return (
        wh / json.loads((wh / "annotations_train.jsonl").read_text().splitlines()[0])["depth_map"]
    )


DEPTH_BAD = [
    ("8-bit", lambda p: cv2.imwrite(str(p), np.full((120, 160), 9, np.uint8)), "16-bit"),
    ("colour", lambda p: cv2.imwrite(str(p), np.zeros((120, 160, 3), np.uint16)), "single-channel"),
    ("not-an-image", lambda p: p.write_bytes(b"garbage"), "not an image"),
    ("missing", lambda p: p.unlink(), "file missing"),
]


@pytest.mark.parametrize("case, damage, words", DEPTH_BAD, ids=[c[0] for c in DEPTH_BAD])
def test_depth_map_malformed_named(wh, case, damage, words):
    p = _first_depth(wh)
    damage(p)
    with pytest.raises(DataError) as exc:
        read_depth(p)
    assert_names(exc.value, p, None, words)


@pytest.mark.parametrize("scale", [0, -1.0, float("nan"), float("inf")])
def test_depth_scale_must_be_positive_and_finite(wh, scale):
    with pytest.raises(DataError, match=r"^depth_scale: must be a positive finite number"):
        read_depth(_first_depth(wh), scale)


FREESPACE_BAD = [
    ("three-columns", lambda ln: ln + " extra", "expected 'image mask'"),
    ("dotdot", lambda ln: "../x.png " + ln.split()[1], "inside the data folder"),
    ("missing-image", lambda ln: "rgb/none.png " + ln.split()[1], "file missing"),
]


@pytest.mark.parametrize("case, edit, words", FREESPACE_BAD, ids=[c[0] for c in FREESPACE_BAD])
def test_freespace_list_malformed_names_list_and_line(wh, case, edit, words):
    lst = wh / "freespace_train.txt"
    lines = lst.read_text().splitlines()
    lines[1] = edit(lines[1])
    lst.write_text("\n".join(lines) + "\n")
    with pytest.raises(DataError) as exc:
        load_freespace(wh, "train")
    assert_names(exc.value, lst, 2, words)


def test_freespace_list_with_crlf_reads(wh):
    lst = wh / "freespace_train.txt"
    n = len(load_freespace(wh, "train")[2])
    lst.write_bytes(lst.read_bytes().replace(b"\n", b"\r\n"))
    assert len(load_freespace(wh, "train")[2]) == n


# --------------------------------------------------------------------------- twin cache


def test_twin_cache_is_swapped_in_whole_and_rebuilt_when_corrupt(tmp_path, monkeypatch):
    built = []

    def fake(out, n_frames, seed, scale, progress=False):
        built.append(n_frames)
        (Path(out) / "camera.json").write_text("{}")

    monkeypatch.setattr(twin, "write_twin", fake)
    d = tmp_path / "warehouse"
    twin.ensure_twin(d, 4)
    twin.ensure_twin(d, 4)
    assert built == [4]

    def killed(out, *a, **k):
        (Path(out) / "camera.json").write_text("half")
        raise KeyboardInterrupt

    monkeypatch.setattr(twin, "write_twin", killed)
    with pytest.raises(KeyboardInterrupt):
        twin.ensure_twin(d, 5)
    assert (d / "camera.json").read_text() == "{}"  # the old twin is intact
    monkeypatch.setattr(twin, "write_twin", fake)
    (d / "twin_config.json").write_bytes(b"\0")
    with pytest.warns(CacheWarning, match="twin_config.json: unreadable cache key"):
        twin.ensure_twin(d, 4)
    assert built == [4, 4] and sorted(p.name for p in tmp_path.iterdir()) == ["warehouse"]
