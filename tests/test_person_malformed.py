"""Malformed NICR Multi-Task and Orientation files, twin frames, grid-point summaries and the
twin cache of paper 000: each hostile case names its file and line, each benign variant
(BOM, CRLF, spaces in folders, the real samples' layout) reads."""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pytest
from malformed import assert_names

from perceptlab.io import CacheWarning, DataError
from perceptlab.person import formats as nicr
from perceptlab.person import generate, lr_grid
from perceptlab.person.scenes import KINECT2
from perceptlab.person.twin import TwinFrame


def _mt(root: Path) -> Path:
    depth = np.arange(24, dtype=np.uint16).reshape(6, 4) + 1000
    mask = np.ones((6, 4), bool)
    nicr.write_multitask_sample(
        root, "train", "person-standing", "p3_tape x", "00001_1", depth, mask,
        (10, 20, 14, 26), "standing",
    )  # fmt: skip
    return root / "train" / "person-standing" / "json" / "p3_tape x" / "00001_1.json"


def _or(root: Path) -> Path:
    nicr.write_orientation_sample(
        root, "train", 7, "p7-s-Kinect1-1-Take1", np.full((5, 3), 2500, np.uint16),
        np.ones((5, 3), bool), (2, 4, 5, 9), 45.0,
    )  # fmt: skip
    return root / "training" / "json" / "p7" / "p7-s-Kinect1-1-Take1.json"


def _edit(jp: Path, **change) -> Path:
    obj = json.loads(jp.read_text())
    for k, v in change.items():
        obj[k] = v
    jp.write_text(json.dumps(obj, indent=2))  # NaN / Infinity written as literals
    return jp


def _line(jp: Path, key: str) -> int:
    return next(i for i, ln in enumerate(jp.read_text().splitlines(), 1) if f'"{key}"' in ln)


MULTITASK_BAD = [
    ("roi-fraction", {"ROI_X": 10.5}, "ROI_X", "wrong type"),
    ("roi-text", {"ROI_Y": "20"}, "ROI_Y", "wrong type"),
    ("roi-zero-width", {"ROI_Width": 0}, "ROI_X", "does not fit"),
    ("roi-outside", {"ROI_X": 5000}, "ROI_X", "does not fit"),
    ("roi-negative", {"ROI_Y": -1}, "ROI_X", "does not fit"),
    ("class-number", {"Class": 3}, "Class", "wrong type"),
    ("class-unknown", {"Class": "dancing"}, "Class", "unknown Class"),
    ("roi-bool", {"ROI_Height": True}, "ROI_Height", "wrong type"),
]


@pytest.mark.parametrize(
    "case, change, key, words", MULTITASK_BAD, ids=[c[0] for c in MULTITASK_BAD]
)
def test_multitask_json_malformed_names_file_and_line(tmp_path, case, change, key, words):
    jp = _edit(_mt(tmp_path), **change)
    with pytest.raises(nicr.DatasetFormatError) as exc:
        nicr.load_multitask(tmp_path, "train")
    assert_names(exc.value, jp, _line(jp, key), words)


ORIENTATION_BAD = [
    ("degree-nan", {"Degree": float("nan")}, "Degree", "must be finite"),
    ("degree-inf", {"Degree": float("inf")}, "Degree", "must be finite"),
    ("degree-negative", {"Degree": -1.0}, "Degree", "outside [0, 360)"),
    ("degree-text", {"Degree": "45"}, "Degree", "wrong type"),
    ("roi-reversed", {"ROI_x": {"small": [5, 2]}}, "ROI_x", "must hold"),
    ("roi-float", {"ROI_y": {"small": [4.0, 9.5]}}, "ROI_y", "must hold"),
    ("roi-not-dict", {"ROI_y": [4, 9]}, "ROI_y", "wrong type"),
]


@pytest.mark.parametrize(
    "case, change, key, words", ORIENTATION_BAD, ids=[c[0] for c in ORIENTATION_BAD]
)
def test_orientation_json_malformed_names_file_and_line(tmp_path, case, change, key, words):
    jp = _edit(_or(tmp_path), **change)
    with pytest.raises(nicr.DatasetFormatError) as exc:
        nicr.load_orientation(tmp_path, "train")
    assert_names(exc.value, jp, _line(jp, key), words)


JSON_FILES_BAD = [
    ("binary", b"\0\x01\x02", None, "binary"),
    ("latin1", b'{\n "Class": "st\xe9nding"}', 2, "UTF-8"),
    ("array", b"[1, 2]", 1, "expected a json object"),
    ("truncated", b'{\n "Class": "standing",\n', 3, "invalid json"),
]


@pytest.mark.parametrize(
    "case, body, line, words", JSON_FILES_BAD, ids=[c[0] for c in JSON_FILES_BAD]
)
def test_multitask_json_files_malformed(tmp_path, case, body, line, words):
    jp = _mt(tmp_path)
    jp.write_bytes(body)
    with pytest.raises(DataError) as exc:
        nicr.load_multitask(tmp_path, "train")
    assert isinstance(exc.value, nicr.DatasetFormatError)
    assert_names(exc.value, jp, line, words)


def test_multitask_json_with_bom_and_crlf_in_a_folder_with_spaces_reads(tmp_path):
    jp = _mt(tmp_path / "nicr data")
    jp.write_bytes(b"\xef\xbb\xbf" + jp.read_bytes().replace(b"\n", b"\r\n"))
    (rec,) = nicr.load_multitask(tmp_path / "nicr data", "train")
    assert rec.depth_mm.shape == (6, 4) and rec.person_id == "p3"


def test_legacy_one_string_form_still_prints_its_message():
    assert str(nicr.DatasetFormatError("x.json: bad")) == "x.json: bad"


# --------------------------------------------------------------------------- twin frames


def _frame() -> TwinFrame:
    depth = np.full((KINECT2.height, KINECT2.width), 2.5, np.float32)
    return TwinFrame(depth, np.zeros(depth.shape, np.int32), [], np.eye(4))


@pytest.mark.parametrize(
    "T, words",
    [([[1, 0, 0], [0, 1, 0], [0, 0, 1]], "4x4"), ([[float("nan")] * 4] * 4, "finite")],
    ids=["T-3x3", "T-nan"],
)
def test_twin_frame_pose_checked(tmp_path, T, words):
    generate.write_frame(tmp_path, "f-0000", _frame())
    jp = tmp_path / "f-0000.json"
    _edit(jp, T_cw=T)
    with pytest.raises(nicr.DatasetFormatError) as exc:
        generate.load_frames(tmp_path)
    assert_names(exc.value, jp, None, words)


def test_twin_frame_binary_json_named(tmp_path):
    generate.write_frame(tmp_path, "f-0000", _frame())
    (tmp_path / "f-0000.json").write_bytes(b"\0\0")
    with pytest.raises(nicr.DatasetFormatError) as exc:
        generate.load_frames(tmp_path)
    assert_names(exc.value, tmp_path / "f-0000.json", None, "binary")


# --------------------------------------------------------------------------- caches


@pytest.mark.parametrize(
    "body",
    [b'{"val": {"f1": 0.5}, "te', b"\0\0", b'{"val": 1, "test": {}}', b"[]"],
    ids=["truncated", "binary", "val-not-dict", "list"],
)
def test_grid_point_summary_unreadable_is_deleted_with_a_warning(tmp_path, body):
    p = tmp_path / "abc.point.json"
    p.write_bytes(body)
    with pytest.warns(CacheWarning, match=r"abc.point.json: unreadable cache"):
        assert lr_grid._read_point(p) is None
    assert not p.exists()
    p.write_text(json.dumps({"val": {"f1": 0.5}, "test": {"f1": 0.4}}))
    assert lr_grid._read_point(p) == {"val": {"f1": 0.5}, "test": {"f1": 0.4}}


def test_twin_cache_rebuilds_on_a_corrupt_stamp(tmp_path, monkeypatch):
    built = []
    monkeypatch.setattr(generate, "write_twin", lambda out, cfg, **kw: built.append(1))
    cfg, d = generate.TwinConfig(seed=5), tmp_path / "person"
    assert generate.ensure_twin(d, cfg) and not generate.ensure_twin(d, cfg)
    (d / "twin_config.json").write_text('{"seed": 5')
    with pytest.warns(CacheWarning, match="twin_config.json: unreadable cache key"):
        assert generate.ensure_twin(d, cfg)
    assert len(built) == 2 and sorted(p.name for p in tmp_path.iterdir()) == ["person"]
