"""Warehouse twin, depth validation, LiDAR ground truth and loaders (paper 001 section 3.2)."""

import json
import shutil
from pathlib import Path

import numpy as np
import pytest

from perceptlab.sim import PinholeCamera
from perceptlab.warehouse.depth import (
    _nearer_cluster_median,
    depth_to_range,
    ground_truth_distance,
    validate_keypoint_depth,
)
from perceptlab.warehouse.formats import load_annotations, load_camera, load_freespace
from perceptlab.warehouse.twin import detector_keypoints, l515_camera, render_frame

STUBS = Path(__file__).resolve().parents[1] / "data_stubs" / "warehouse"


def test_l515_intrinsics():
    cam = l515_camera()
    assert (cam.fx, cam.fy, cam.cx, cam.cy, cam.width, cam.height) == (600, 600, 319, 248, 640, 480)


def test_depth_validation_agreeing_window_gives_median():
    depth = np.full((50, 60), 2.0, np.float32)
    depth[20:25, 28:33] = np.linspace(1.98, 2.02, 25).reshape(5, 5)
    kp = np.array([[30.0, 22.0, 0.9]])
    assert validate_keypoint_depth(depth, kp)[0] == pytest.approx(2.0, abs=1e-6)


def test_depth_validation_rejects_edges_holes_low_confidence_and_border():
    depth = np.full((50, 60), 2.0, np.float32)
    depth[:, 30:] = 5.0  # a silhouette edge through the window
    depth[5:15, 5:15] = 0  # a glossy patch: no return
    kp = np.array(
        [
            [30.0, 25.0, 0.9],  # on the edge
            [10.0, 10.0, 0.9],  # in the hole
            [45.0, 25.0, 0.15],  # confident enough? no: 15 % < 20 %
            [1.0, 25.0, 0.9],  # window leaves the image
            [45.0, 25.0, 0.9],
        ]
    )  # fine
    out = validate_keypoint_depth(depth, kp)
    np.testing.assert_allclose(out, [0, 0, 0, 0, 5.0])
    with pytest.raises(ValueError, match="odd"):
        validate_keypoint_depth(depth, kp, window=4)


def test_depth_to_range_on_axis_and_off_axis():
    cam = PinholeCamera.from_intrinsics(100, 100, 50, 40, 101, 81)
    r = depth_to_range(cam, np.array([[50.0, 40.0], [150.0, 40.0]]), np.array([2.0, 2.0]))
    np.testing.assert_allclose(r, [2.0, 2.0 * np.sqrt(2)])


def test_ground_truth_distance_uses_person_points_and_clusters():
    cam = l515_camera()
    depth = np.full((480, 640), 8.0, np.float32)  # background wall
    inst = np.zeros((480, 640), np.int32)
    depth[200:300, 300:340] = 4.0
    inst[200:300, 300:340] = 7
    depth[200:300, 340:360] = 3.0  # a rack post in front, inside the box
    rng = np.random.default_rng(0)
    d, d_cl, n = ground_truth_distance(cam, depth, inst, 7, (300, 200, 360, 300), rng, noise_m=0.0)
    assert n > 3
    ranges = depth_to_range(cam, np.array([[320.0, 250.0]]), np.array([4.0]))
    assert d == pytest.approx(ranges[0], abs=0.01)
    assert d_cl < 3.1  # the label-free 2-means "foreground" is the post, not the person
    assert _nearer_cluster_median(np.array([1.0, 1.1, 5.0, 5.2])) == pytest.approx(1.05)
    nan = ground_truth_distance(cam, depth, inst, 99, (290, 190, 360, 310), rng)
    assert np.isnan(nan[0]) and nan[2] == 0


def test_detector_keypoints_edge_and_hidden_joints():
    from perceptlab.sim import render
    from perceptlab.warehouse.scene import camera_pose, random_worker

    cam = l515_camera(0.25)
    T = camera_pose()
    rng = np.random.default_rng(1)
    w = random_worker(rng, (0.0, 0.8), 1000)  # very close: legs and head out of frame
    prims = __import__("perceptlab.sim.body", fromlist=["x"]).body_primitives(
        w.joints, w.shape, 9, 1000
    )
    f = render(prims, cam, T)
    kp = detector_keypoints(cam, T, w, f.depth, f.instance, rng)
    uv, _ = cam.project(T, w.keypoints3d)
    outside = ~(
        (uv[:, 0] >= 0)
        & (uv[:, 0] <= cam.width - 1)
        & (uv[:, 1] >= 0)
        & (uv[:, 1] <= cam.height - 1)
    )
    assert outside.any()
    assert (kp[outside, 2] < 0.2).all()
    assert ((kp[:, 0] >= 0) & (kp[:, 0] <= cam.width - 1)).all()  # placed at the edge


def test_render_frame_is_seeded_and_consistent():
    cam = l515_camera(0.25)
    a = render_frame(np.random.default_rng(3), cam)
    b = render_frame(np.random.default_rng(3), cam)
    np.testing.assert_array_equal(a["rgb"], b["rgb"])
    assert a["people"] == b["people"]
    assert a["free"].any() and (~a["free"]).any()
    assert a["depth"].max() <= 9.0  # the L515's range
    for p in a["people"]:
        assert len(p["keypoints"]) == 17 and p["distance"] > 0


def test_stubs_load_and_match_the_format():
    cam, rec = load_camera(STUBS)
    assert (cam.width, cam.height) == (160, 120) and rec["depth_scale"] == 1000
    tr = load_annotations(STUBS / "annotations_train.jsonl", cam)
    assert tr.keypoints.shape[1:] == (17, 4) and (tr.distance > 0).all()
    imgs, masks, names = load_freespace(STUBS, "test")
    assert imgs.shape[1:] == (120, 160, 3) and set(np.unique(masks)) <= {0, 1}


def _bad_copy(tmp_path, mutate):
    d = tmp_path / "wh"
    shutil.copytree(STUBS, d)
    path = d / "annotations_train.jsonl"
    lines = path.read_text().splitlines()
    rec = json.loads(lines[1])
    mutate(rec)
    lines[1] = json.dumps(rec)
    path.write_text("\n".join(lines) + "\n")
    return d, path


@pytest.mark.parametrize(
    "mutate, message",
    [
        (lambda r: r.__setitem__("keypoints", r["keypoints"][:16]), "17 x"),
        (lambda r: r.__setitem__("distance", -1.0), "distance must be a positive"),
        (lambda r: r.__setitem__("distance", float("nan")), "distance must be a positive"),
        (lambda r: r.__setitem__("box", [10, 10, 900, 50]), "outside"),
        (lambda r: r.pop("box"), "missing field 'box'"),
    ],
)
def test_bad_annotation_lines_name_file_and_line(tmp_path, mutate, message):
    d, path = _bad_copy(tmp_path, mutate)
    cam, _ = load_camera(d)
    with pytest.raises(ValueError, match=message) as e:
        load_annotations(path, cam)
    assert f"{path}:2:" in str(e.value)


def test_invalid_json_line_named(tmp_path):
    d = tmp_path / "wh"
    shutil.copytree(STUBS, d)
    path = d / "annotations_test.jsonl"
    path.write_text(path.read_text() + "{not json\n")
    n = len(path.read_text().splitlines())
    with pytest.raises(ValueError, match=f"{path}:{n}: invalid JSON"):
        load_annotations(path, load_camera(d)[0])


def test_mask_of_other_size_rejected(tmp_path):
    import cv2

    d = tmp_path / "wh"
    shutil.copytree(STUBS, d)
    first = (d / "freespace_train.txt").read_text().splitlines()[0].split()[1]
    cv2.imwrite(str(d / first), np.zeros((60, 80), np.uint8))
    with pytest.raises(ValueError, match="freespace_train.txt:1: mask .* is 80x60 but image"):
        load_freespace(d, "train")


def test_keep_clear_moves_a_worker_out_of_the_lens_along_its_bearing():
    from perceptlab.warehouse.scene import MIN_CLEARANCE, keep_clear, random_worker

    eye = np.array([0.0, 0.0, 1.0])
    w = random_worker(np.random.default_rng(2), (0.15, 0.3), 1000)  # arms around the camera
    joints = np.array(list(w.joints.values()))
    assert np.linalg.norm(joints - eye, axis=1).min() < MIN_CLEARANCE
    moved = keep_clear(w, eye)
    joints2 = np.array(list(moved.joints.values()))
    assert np.linalg.norm(joints2 - eye, axis=1).min() >= MIN_CLEARANCE
    p0, p1 = np.array(w.pose.position), np.array(moved.pose.position)
    assert p0[0] * p1[1] - p0[1] * p1[0] == pytest.approx(0, abs=1e-9)  # same bearing
    assert p1 @ p0 > p0 @ p0  # pushed back
    np.testing.assert_allclose(joints2 - joints, np.tile(np.r_[p1 - p0, 0], (len(joints), 1)))
    far = random_worker(np.random.default_rng(2), (0.0, 5.0), 1001)
    assert keep_clear(far, eye).pose.position == far.pose.position  # already clear: unchanged
