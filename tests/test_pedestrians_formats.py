"""OpenPose BODY_25 and COCO-18 frames, frame order, gaps, and the dataset index checks
(paper 002, sections 3.4, 4.2)."""

import json
import os
import warnings
from pathlib import Path

import numpy as np
import pytest

from perceptlab.pedestrians.clips import load_dataset, read_truth, write_dataset
from perceptlab.pedestrians.formats import (
    BODY25_TO_COCO18,
    format_frame,
    frame_name,
    read_clip,
    read_frame,
    to_body25,
    write_frame,
)
from perceptlab.pedestrians.twin import simulate

REAL = Path(
    os.environ.get("PERCEPTLAB_REAL_DATA", Path(__file__).resolve().parents[2] / "shared/real_data")
)
BODY25 = REAL / "openpose_body25" / "im1010_openpose.json"


def _people(n, seed=0):
    rng = np.random.default_rng(seed)
    kp = rng.uniform(10, 400, size=(n, 18, 3))
    kp[..., 2] = rng.uniform(0.1, 1.0, size=(n, 18))
    return np.round(kp, 3)


def test_body25_maps_to_coco18_and_drops_midhip_and_feet(tmp_path):
    coco = _people(2)
    b25 = to_body25(coco)
    assert b25.shape == (2, 25, 3)
    assert (b25[:, 19:] == 0).all()  # feet missing
    np.testing.assert_allclose(b25[:, 8, :2], 0.5 * (coco[:, 8, :2] + coco[:, 11, :2]))
    b25[:, 19:] = 7.0  # feet and MidHip must not leak into COCO-18
    b25[:, 19:, 2] = 0.5
    b25[:, 8] = [999.0, 999.0, 0.9]
    doc = {"version": 1.3, "people": [{"pose_keypoints_2d": p.ravel().tolist()} for p in b25]}
    path = tmp_path / "x_000000000000_keypoints.json"
    path.write_text(json.dumps(doc))
    ids, back = read_frame(path)
    assert ids == [-1, -1]
    np.testing.assert_allclose(back, coco)
    assert len(json.loads(format_frame(coco, layout="BODY_25"))["people"][0]["pose_keypoints_2d"])
    assert BODY25_TO_COCO18[8] == 9 and 8 not in BODY25_TO_COCO18


def test_body25_written_and_read_back_as_a_clip(tmp_path):
    coco = _people(1)
    for t in range(3):
        write_frame(tmp_path / frame_name("v", t), coco + [t, 0, 0], [0], layout="BODY_25")
    text = (tmp_path / frame_name("v", 0)).read_text()
    assert len(json.loads(text)["people"][0]["pose_keypoints_2d"]) == 75
    ids, kp = read_clip(tmp_path)
    assert ids == [0] and kp.shape == (3, 1, 18, 3)
    np.testing.assert_allclose(kp[2, 0], coco[0] + [2, 0, 0], atol=1e-3)


@pytest.mark.skipif(not BODY25.exists(), reason="../shared/real_data is absent")
def test_real_openpose_body25_file():
    raw = json.loads(BODY25.read_text())["people"][0]["pose_keypoints_2d"]
    assert len(raw) == 75
    ids, kp = read_frame(BODY25)
    assert ids == [-1] and kp.shape == (1, 18, 3)
    raw = np.asarray(raw).reshape(25, 3)
    np.testing.assert_allclose(kp[0], raw[list(BODY25_TO_COCO18)])
    # the real file: nose and neck seen, right elbow (3) and wrist (4) missed, as written
    assert kp[0, 0, 2] > 0.5 and kp[0, 1, 2] > 0.5 and (kp[0, 3] == 0).all()
    assert ((kp[0, :, 2] >= 0) & (kp[0, :, 2] <= 1)).all()


def test_frames_are_ordered_by_number_not_text(tmp_path):
    for t in (0, 1, 2, 9, 10, 11):  # unpadded numbers sort 0, 1, 10, 11, 2, 9 as text
        p = tmp_path / f"v_{t}_keypoints.json"
        p.write_text(format_frame(_people(1) + [t, 0, 0], [0]))
    with warnings.catch_warnings(record=True) as w:
        warnings.simplefilter("always")
        ids, kp = read_clip(tmp_path)
    assert kp.shape[0] == 12  # frames 0..11, the gap 3..8 kept as empty frames
    seen = kp[:, 0, 0, 2] > 0
    assert seen.tolist() == [True] * 3 + [False] * 6 + [True] * 3
    np.testing.assert_allclose(kp[seen, 0, 0, 0] - kp[0, 0, 0, 0], [0, 1, 2, 9, 10, 11])
    assert any("6 missing frame(s) between 0 and 11" in str(x.message) for x in w)


def test_duplicate_frame_numbers_are_rejected(tmp_path):
    write_frame(tmp_path / "a_000000000001_keypoints.json", _people(1))
    write_frame(tmp_path / "b_1_keypoints.json", _people(1))
    with pytest.raises(ValueError, match=r"keypoints.json: frame number 1 also belongs to"):
        read_clip(tmp_path)


def _dataset(tmp_path):
    rng = np.random.default_rng(3)
    caps = [
        ("c0", "train", simulate(["walking"], rng, 4)),
        ("c1", "scene", simulate(["sitting", "running"], rng, 4, spread=2.0)),
    ]
    write_dataset(tmp_path, caps, {"k": 1})
    return json.loads((tmp_path / "dataset.json").read_text())


def _set(d, path, value):
    *head, last = path
    for k in head:
        d = d[k]
    if value is KeyError:
        del d[last]
    else:
        d[last] = value


BAD_INDEX = [
    (("actions",), KeyError, "missing key 'actions'"),
    (("actions",), [], "'actions' must be a non-empty list"),
    (("actions",), ["walking", "walking"], "lists a name twice"),
    (("image_size",), "vga", "'image_size' must be [width, height]"),
    (("image_size",), [640, 0], "'image_size' must be [width, height]"),
    (("image_size",), [640.5, 480], "'image_size' must be [width, height]"),
    (("fps",), 0, "'fps' must be a number > 0"),
    (("fps",), "ten", "'fps' must be a number > 0"),
    (("config",), [1], "'config' must be an object"),
    (("clips",), {"c0": 1}, "'clips' must be a list"),
    (("clips", 0), "c0", "clips[0] must be an object"),
    (("clips", 0, "id"), "../outside/c0001", "id must be a folder name inside the dataset"),
    (("clips", 0, "id"), "/etc", "id must be a folder name inside the dataset"),
    (("clips", 0, "id"), "..", "id must be a folder name inside the dataset"),
    (("clips", 0, "id"), 7, "id must be a folder name"),
    (("clips", 0, "split"), "test", "split must be one of"),
    (("clips", 0, "people"), ["walking"], "'people' must be an object"),
    (("clips", 0, "people"), {"zero": "walking"}, "people key 'zero' is not a person id"),
    (("clips", 0, "people"), {"0": "dancing"}, "action 'dancing' is not in actions"),
    (("clips", 0, "action"), "dancing", "action 'dancing' is not in actions"),
]


@pytest.mark.parametrize("where, value, message", BAD_INDEX)
def test_every_index_field_is_checked_naming_the_file(tmp_path, where, value, message):
    idx = _dataset(tmp_path)
    _set(idx, where, value)
    (tmp_path / "dataset.json").write_text(json.dumps(idx, indent=1))
    with pytest.raises(ValueError) as err:
        load_dataset(tmp_path)
    msg = str(err.value)
    assert f"{tmp_path / 'dataset.json'}:" in msg and message in msg, msg


def test_index_that_is_not_json_names_the_line(tmp_path):
    _dataset(tmp_path)
    (tmp_path / "dataset.json").write_text('{"actions": ["a"],\n "clips": [}')
    with pytest.raises(ValueError, match=r"dataset.json:2: not valid JSON"):
        load_dataset(tmp_path)


def test_keypoints_far_outside_the_image_are_rejected(tmp_path):
    idx = _dataset(tmp_path)
    idx["image_size"] = [64, 48]  # the clips were made at 640 x 480
    (tmp_path / "dataset.json").write_text(json.dumps(idx))
    with pytest.raises(ValueError, match=r"c\d: frame 0, person 0, keypoint \d+ at .* outside"):
        load_dataset(tmp_path)


BAD_TRUTH = [
    ("K", KeyError, "missing key 'K'"),
    ("K", [[1, 0], [0, 1]], "'K' has shape (2, 2), expected (3, 3)"),
    ("K", [[0, 0, 1], [0, 0, 1], [0, 0, 1]], "'K' needs focal lengths > 0"),
    ("K", [["a", 0, 1], [0, 1, 1], [0, 0, 1]], "'K' must be an array of numbers"),
    ("T_cw", [[float("nan")] * 4] * 4, "'T_cw' holds NaN or infinite values"),
    ("heights", [1.7], "'heights' has shape (1,), expected (2,)"),
    ("heights", [1.7, -1.0], "'heights' must be > 0 m"),
    ("head_forward_cam", [[[0, 0, 1]] * 2] * 3, "'head_forward_cam' has shape (3, 2, 3)"),
    ("centroid_world", [[[0, 0, 1]]] * 4, "'centroid_world' has shape (4, 1, 3)"),
]


@pytest.mark.parametrize("key, value, message", BAD_TRUTH)
def test_every_truth_field_is_checked_naming_the_file(tmp_path, key, value, message):
    _dataset(tmp_path)
    tpath = tmp_path / "truth" / "c1.json"
    truth = json.loads(tpath.read_text())
    _set(truth, (key,), value)
    tpath.write_text(json.dumps(truth))  # json writes NaN as the bare token NaN
    with pytest.raises(ValueError) as err:
        load_dataset(tmp_path)
    assert f"{tpath}:" in str(err.value) and message in str(err.value), str(err.value)
    with pytest.raises(ValueError, match=message.split("(")[0].strip()):
        read_truth(tpath, 4, 2)  # the reader on its own says the same


def test_benign_variants_are_accepted(tmp_path):
    idx = _dataset(tmp_path / "with space")
    root = tmp_path / "with space"
    text = json.dumps(idx, indent=2).replace("\n", "\r\n")
    (root / "dataset.json").write_bytes(b"\xef\xbb\xbf" + text.encode())  # BOM + CRLF
    meta, clips = load_dataset(root)
    assert [c.id for c in clips] == ["c0", "c1"] and meta["fps"] == 10.0


def test_body25_dataset_without_ids_is_tracked(tmp_path):
    rng = np.random.default_rng(5)
    cap = simulate(["walking", "standing"], rng, 6, spread=2.5, distance=(3.0, 6.0))
    write_dataset(tmp_path, [("s0", "scene", cap)], layout="BODY_25", anonymous_splits=("scene",))
    frame = json.loads((tmp_path / "s0" / frame_name("s0", 0)).read_text())
    assert {p["person_id"][0] for p in frame["people"]} == {-1}
    assert len(frame["people"][0]["pose_keypoints_2d"]) == 75
    _, clips = load_dataset(tmp_path)
    kp = clips[0].keypoints
    assert kp.shape == (6, 2, 18, 3) and clips[0].actions == [None, None]
    # each track is one of the true people over the whole clip
    for p in range(2):
        d = [np.abs(kp[:, p, 1, :2] - cap.keypoints[:, q, 1, :2]).max() for q in range(2)]
        assert min(d) < 1e-2
