"""Kinetics-skeleton reader, folder and label checks, the reference feeder's tensors."""

import json
import os
from pathlib import Path

import numpy as np
import pytest

from perceptlab.pedestrians.kinetics import (
    class_list,
    format_kinetics_clip,
    kinetics_sample,
    kinetics_tensors,
    load_kinetics_dataset,
    read_kinetics_clip,
    read_kinetics_folder,
    top_k_accuracy,
    twin_kinetics_items,
    write_kinetics_twin,
)

REAL = Path(
    os.environ.get("PERCEPTLAB_REAL_DATA", Path(__file__).resolve().parents[2] / "shared/real_data")
)
KIN = REAL / "kinetics_skeleton"


def _clip_doc():
    pose = [0.5, 0.5] * 18
    score = [0.9] * 18
    return {
        "data": [
            {"frame_index": 1, "skeleton": [{"pose": pose, "score": score}]},
            {"frame_index": 3, "skeleton": [{"pose": pose, "score": score}] * 2},
        ],
        "label": "walking",
        "label_index": 2,
    }


def test_clip_shape_from_frame_index_and_people(tmp_path):
    p = tmp_path / "abc.json"
    p.write_text(json.dumps(_clip_doc()))
    c = read_kinetics_clip(p)
    assert (c.id, c.label, c.label_index) == ("abc", "walking", 2)
    assert c.keypoints.shape == (3, 2, 18, 3)  # T = largest frame_index, M = most people
    assert (c.keypoints[1] == 0).all() and (c.keypoints[0, 1] == 0).all()
    np.testing.assert_allclose(c.keypoints[2, 1, :, 2], 0.9)


def _mutate(doc, fn):
    fn(doc)
    return doc


BAD = [
    (lambda d: d.pop("label"), ":1: missing key 'label'"),
    (lambda d: d.pop("data"), ":1: missing key 'data'"),
    (lambda d: d.update(label_index="2"), "'label_index' must be an integer"),
    (lambda d: d["data"][1].pop("frame_index"), "data[1] lacks 'frame_index'"),
    (lambda d: d["data"][1].update(frame_index=0), "data[1] (frame_index 0): frame_index must"),
    (lambda d: d["data"][1].update(frame_index=1), "frame_index 1 appears twice"),
    (lambda d: d["data"][1].pop("skeleton"), "data[1] (frame_index 3) lacks the 'skeleton'"),
    (lambda d: d["data"][1]["skeleton"][0]["pose"].pop(), "skeleton[0].pose has 35 values"),
    (lambda d: d["data"][1]["skeleton"][0].pop("score"), "skeleton[0].score is missing"),
    (lambda d: d["data"][0]["skeleton"][0].update(pose=[2.0] * 36), "pose[0] = 2.0 is outside"),
    (lambda d: d["data"][0]["skeleton"][0].update(score=[None] * 18), "not a number"),
]


@pytest.mark.parametrize("fn, message", BAD)
def test_bad_clips_name_the_file_and_frame(tmp_path, fn, message):
    p = tmp_path / "bad.json"
    p.write_text(json.dumps(_mutate(_clip_doc(), fn)).replace("}, {", "},\n{"))
    with pytest.raises(ValueError) as err:
        read_kinetics_clip(p)
    assert str(p) in str(err.value) and message in str(err.value), str(err.value)


def test_folder_checks_the_label_file(tmp_path):
    (tmp_path / "v").mkdir()
    (tmp_path / "v" / "abc.json").write_text(json.dumps(_clip_doc()))
    lab = tmp_path / "labels.json"
    lab.write_text(
        json.dumps({"abc": {"has_skeleton": True, "label": "walking", "label_index": 2}})
    )
    assert [c.id for c in read_kinetics_folder(tmp_path / "v", lab)] == ["abc"]
    lab.write_text(
        json.dumps({"abc": {"has_skeleton": True, "label": "walking", "label_index": 3}})
    )
    with pytest.raises(ValueError, match=r"abc.json: label .*disagrees with labels.json"):
        read_kinetics_folder(tmp_path / "v", lab)
    lab.write_text(json.dumps({"abc": {"has_skeleton": False, "label": "x", "label_index": 3}}))
    assert read_kinetics_folder(tmp_path / "v", lab) == []  # no skeleton: skipped
    lab.write_text(json.dumps({"zzz": {"has_skeleton": True, "label": "x", "label_index": 3}}))
    with pytest.raises(ValueError, match="abc.json: clip is not listed"):
        read_kinetics_folder(tmp_path / "v", lab)
    lab.write_text(json.dumps({"abc": {"label": "walking", "label_index": 2}}))
    with pytest.raises(ValueError, match=r"labels.json:1: entry 'abc' lacks 'has_skeleton'"):
        read_kinetics_folder(tmp_path / "v", lab)


def test_feeder_sample_centres_flips_and_keeps_the_best_scored_people():
    kp = np.zeros((5, 3, 18, 3))
    kp[:, 0, :, :2], kp[:, 0, :, 2] = 0.75, 0.2
    kp[:, 1, :, :2], kp[:, 1, :, 2] = 0.25, 0.9
    kp[:, 2, 0] = [0.5, 0.5, 0.1]  # one joint seen: lowest summed score, dropped
    kp[1, 1, 4, 2] = 0.0  # an unseen joint becomes 0
    x = kinetics_sample(kp, frames=8, people=2)
    assert x.shape == (3, 8, 18, 2) and x.dtype == np.float32
    np.testing.assert_allclose(x[0, 0, :, 0], -0.25)  # best-scored person first, x - 0.5
    np.testing.assert_allclose(x[1, 0, :, 0], 0.25)  # y - 0.5, negated
    np.testing.assert_allclose(x[0, 0, :, 1], 0.25)
    assert x[0, 1, 4, 0] == 0.0 and x[2, 1, 4, 0] == 0.0
    assert (x[:, 5:] == 0).all()  # padded
    long = np.zeros((40, 1, 18, 3))
    long[30:36, 0, :, 2] = 1.0
    assert kinetics_sample(long, frames=6, people=1)[2].sum() == 6 * 18  # best window


def test_top_k_accuracy_known_answers():
    s = np.array([[0.1, 0.5, 0.4], [0.8, 0.15, 0.05]])
    assert top_k_accuracy(s, np.array([2, 0]), 1) == 0.5
    assert top_k_accuracy(s, np.array([2, 0]), 2) == 1.0
    assert top_k_accuracy(s, np.array([0, 2]), 2) == 0.0


def test_twin_written_as_kinetics_reads_back(tmp_path):
    items = twin_kinetics_items({"train": 1, "val": 1}, n_frames=6, seed=0, skip_index={1})
    write_kinetics_twin(tmp_path, items)
    data = load_kinetics_dataset(tmp_path)
    assert len(data["train"]) == 6 and len(data["val"]) == 6
    classes = [i for i, _ in class_list(data["train"] + data["val"])]
    assert classes == [0, 2, 3, 4, 5, 6]  # index 1 skipped
    X, y = kinetics_tensors(data["val"], classes, frames=6)
    assert X.shape == (6, 3, 6, 18, 2) and sorted(y.tolist()) == list(range(6))
    orig = items[0][4]
    np.testing.assert_allclose(data["train"][0].keypoints[:, :1], orig, atol=6e-4)
    text = format_kinetics_clip(orig, "standing", 0)
    assert json.loads(text)["data"][0]["frame_index"] == 1


@pytest.mark.skipif(not (KIN / "__u6odV5hrI.json").exists(), reason="../shared/real_data absent")
def test_real_kinetics_clip_and_an_assembled_folder(tmp_path):
    clip = read_kinetics_clip(KIN / "__u6odV5hrI.json")
    assert (clip.label, clip.label_index) == ("parkour", 207)
    assert clip.keypoints.shape == (299, 2, 18, 3)
    assert 0 < (clip.keypoints[..., 2] > 0).sum() and clip.keypoints.max() <= 1.0
    entry = json.loads((KIN / "kinetics_val_label.json").read_text())["__u6odV5hrI"]
    items = twin_kinetics_items({"train": 1, "val": 1}, 8, seed=1, skip_index={207})
    write_kinetics_twin(tmp_path, items, [("val", KIN / "__u6odV5hrI.json", entry)])
    data = load_kinetics_dataset(tmp_path)
    real = [c for c in data["val"] if c.id == "__u6odV5hrI"]
    assert len(real) == 1 and real[0].keypoints.shape == clip.keypoints.shape
    assert (207, "parkour") in class_list(data["train"] + data["val"])
