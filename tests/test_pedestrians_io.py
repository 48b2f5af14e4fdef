"""OpenPose JSON writer/loader and the dataset folder (paper 002, sections 3.4, 4.2)."""

import json

import numpy as np
import pytest

from perceptlab.pedestrians.clips import load_dataset, write_dataset
from perceptlab.pedestrians.formats import (
    format_frame,
    frame_name,
    read_clip,
    read_frame,
    write_frame,
)
from perceptlab.pedestrians.twin import simulate


def _people(n, rng):
    kp = rng.uniform(0, 600, size=(n, 18, 3))
    kp[..., 2] = rng.uniform(0.1, 1.0, size=(n, 18))
    kp[:, 3] = 0.0  # a missed joint, written 0, 0, 0
    return np.round(kp, 3)


def test_round_trip_keeps_values_ids_and_missing_joints(tmp_path):
    kp = _people(3, np.random.default_rng(0))
    path = write_frame(tmp_path / frame_name("v", 7), kp, [4, 9, 2])
    assert path.name == "v_000000000007_keypoints.json"
    ids, back = read_frame(path)
    assert ids == [4, 9, 2]
    np.testing.assert_allclose(back, kp, atol=1e-9)
    assert (back[:, 3] == 0).all()
    doc = json.loads(path.read_text())  # OpenPose's own keys are there
    assert doc["version"] == 1.3 and len(doc["people"][0]["pose_keypoints_2d"]) == 54
    assert doc["people"][1]["face_keypoints_2d"] == []


def test_untracked_people_are_linked_by_nearest_centroid(tmp_path):
    rng = np.random.default_rng(1)
    a, b = _people(1, rng)[0], _people(1, rng)[0]
    a[[1, 8, 11], :2], b[[1, 8, 11], :2] = 100.0, 400.0
    shift = np.array([1.0, 1.0, 0.0])
    for t in range(3):  # OpenPose order changes between frames, ids are -1
        pa, pb = a + t * shift, b - t * shift
        people = np.stack([pa, pb]) if t % 2 == 0 else np.stack([pb, pa])
        write_frame(tmp_path / frame_name("v", t), people)
    ids, kp = read_clip(tmp_path)
    assert len(ids) == 2
    cen = kp[:, :, 1, 0]
    assert np.all(np.abs(np.diff(cen, axis=0)) <= 1.0 + 1e-9)  # nobody jumps between tracks


@pytest.mark.parametrize(
    "mutate, message",
    [
        (lambda v: v[:-3], "has 51 values, expected 54"),
        (lambda v: v + [0.0] * 22, "has 76 values"),
        (lambda v: v[:5] + ["NaN"] + v[6:], "NaN"),
        (lambda v: v[:5] + [-0.5] + v[6:], "confidence -0.5, outside [0, 1]"),
        (lambda v: v[:5] + [1.5] + v[6:], "confidence 1.5, outside [0, 1]"),
        (lambda v: v + [0.0] * 21, "is BODY_25 but people[0] is COCO-18"),
        (lambda v: v[:4] + [None] + v[5:], "not a number"),
    ],
)
def test_loader_rejects_bad_person_naming_file_and_line(tmp_path, mutate, message):
    text = format_frame(_people(3, np.random.default_rng(2)))
    lines = text.splitlines()
    doc_line = 3  # person 1 sits on line 3 (line 1 opens the file, one person per line)
    person = json.loads(lines[doc_line - 1].rstrip(","))
    vals = mutate(person["pose_keypoints_2d"])
    body = json.dumps(vals).replace('"NaN"', "NaN")
    lines[doc_line - 1] = (
        lines[doc_line - 1].split('"pose_keypoints_2d":')[0] + f'"pose_keypoints_2d":{body}}},'
    )
    path = tmp_path / "bad_000000000000_keypoints.json"
    path.write_text("\n".join(lines))
    with pytest.raises(ValueError) as err:
        read_frame(path)
    msg = str(err.value)
    assert f"{path}:3:" in msg and "people[1]" in msg and message in msg


def test_loader_rejects_broken_json_and_missing_people(tmp_path):
    bad = tmp_path / "a_keypoints.json"
    bad.write_text('{"version":1.3,"people":[\n{"person_id":[-1],\n')
    with pytest.raises(ValueError, match=r"a_keypoints.json:\d+: not valid JSON"):
        read_frame(bad)
    bad.write_bytes(b"\xff\xfe{")
    with pytest.raises(ValueError, match=r"a_keypoints.json:1: not UTF-8"):
        read_frame(bad)
    bad.write_text('{"version": 1.3}')
    with pytest.raises(ValueError, match="a_keypoints.json:1: no 'people' list"):
        read_frame(bad)
    with pytest.raises(ValueError, match="no \\*_keypoints.json"):
        read_clip(tmp_path / "empty")


def test_empty_frame_reads_as_no_people(tmp_path):
    path = write_frame(tmp_path / frame_name("v", 0), np.zeros((0, 18, 3)))
    ids, kp = read_frame(path)
    assert ids == [] and kp.shape == (0, 18, 3)


def test_dataset_round_trip_and_bad_index(tmp_path):
    rng = np.random.default_rng(3)
    caps = [
        ("c0", "train", simulate(["walking"], rng, 4)),
        ("c1", "scene", simulate(["sitting", "running"], rng, 4, spread=2.0)),
    ]
    write_dataset(tmp_path, caps, {"k": 1})
    meta, clips = load_dataset(tmp_path)
    assert [c.id for c in clips] == ["c0", "c1"] and meta["config"] == {"k": 1}
    assert clips[1].actions == ["sitting", "running"]
    np.testing.assert_allclose(clips[1].keypoints, caps[1][2].keypoints, atol=6e-4)
    np.testing.assert_allclose(
        clips[1].truth["head_forward_cam"], caps[1][2].head_forward_cam, atol=1e-4
    )
    idx = json.loads((tmp_path / "dataset.json").read_text())
    idx["clips"][0]["split"] = "test"
    (tmp_path / "dataset.json").write_text(json.dumps(idx))
    with pytest.raises(ValueError, match=r"dataset.json:\d+: clips\[0\]: split must be one of"):
        load_dataset(tmp_path)
    idx["clips"][0]["split"] = "train"
    idx["clips"][0]["people"] = {"0": "dancing"}
    (tmp_path / "dataset.json").write_text(json.dumps(idx))
    with pytest.raises(ValueError, match=r"clips\[0\]: action 'dancing'"):
        load_dataset(tmp_path)
    with pytest.raises(FileNotFoundError, match="dataset.json"):
        load_dataset(tmp_path / "nowhere")


def test_twin_source_generates_once_and_regenerates_on_a_new_config(tmp_path):
    from perceptlab.pedestrians.clips import TwinSource

    cfg = {"seed": 0, "per_action": {"train": 1}, "n_scenes": 1, "people": [2, 2], "n_frames": 3}
    src = TwinSource(tmp_path / "twin", cfg, progress=False)
    assert not src.is_current()
    _, clips = src.load()
    assert src.is_current() and len(clips) == 7 and clips[-1].keypoints.shape == (3, 2, 18, 3)
    stamp = (tmp_path / "twin" / "dataset.json").stat().st_mtime_ns
    src.load()  # cached: not rewritten
    assert (tmp_path / "twin" / "dataset.json").stat().st_mtime_ns == stamp
    _, again = TwinSource(tmp_path / "twin", {**cfg, "seed": 1}, progress=False).load()
    assert not np.allclose(again[0].keypoints, clips[0].keypoints)


def test_committed_stubs_are_small_complete_openpose_clips():
    from pathlib import Path

    from perceptlab.pedestrians.motion import ACTIONS

    root = Path(__file__).resolve().parents[1] / "data_stubs" / "pedestrians"
    size = sum(p.stat().st_size for p in root.rglob("*") if p.is_file())
    assert size < 1.5e6
    _, clips = load_dataset(root)
    train = {c.actions[0] for c in clips if c.split == "train"}
    assert train == set(ACTIONS)
    scenes = [c for c in clips if c.split == "scene"]
    assert scenes and all(c.keypoints.shape[1] >= 3 and c.truth is not None for c in scenes)
