"""Depth region proposals of paper 000 section III: plane, labels, clusters, recall."""

from __future__ import annotations

import numpy as np
import pytest

from perceptlab.person.proposals import (
    GROUND,
    OBJECT,
    STRUCTURE,
    RegionProposer,
    label_points,
    match_persons,
    plane_from_pose,
    proposal_recall,
    ransac_ground_plane,
)
from perceptlab.person.scenes import KINECT2, PersonSpec, posed_person, robot_camera, scene_object
from perceptlab.sim import Rectangle, render
from perceptlab.sim.body import BodyShape


def test_ransac_recovers_a_plane_among_outliers():
    rng = np.random.default_rng(0)
    n_true = np.array([0.0, -np.cos(0.1), np.sin(0.1)])  # camera y is down; tilted by 0.1 rad
    d_true = 1.2
    xz = rng.uniform(-4, 4, (3000, 2))
    # points on n.p + d = 0: solve for y
    y = -(d_true + n_true[0] * xz[:, 0] + n_true[2] * xz[:, 1]) / n_true[1]
    plane_pts = np.c_[xz[:, 0], y, xz[:, 1]] + rng.normal(0, 0.005, (3000, 3))
    outliers = rng.uniform(-4, 4, (1500, 3))
    n, d = ransac_ground_plane(np.vstack([plane_pts, outliers]), rng)
    assert abs(n @ n_true) > 0.999 and d == pytest.approx(d_true, abs=0.02)
    with pytest.raises(ValueError, match="no plausible ground plane"):
        ransac_ground_plane(np.c_[np.zeros(50), rng.normal(size=50), rng.normal(size=50)], rng)


def test_plane_from_pose_gives_camera_height():
    T = robot_camera(height=1.3, pitch_deg=8.0)
    n, d = plane_from_pose(T)
    assert d == pytest.approx(1.3) and np.linalg.norm(n) == pytest.approx(1.0)


def test_label_points_thresholds():
    h = np.array([-0.05, 0.05, 0.5, 2.2, 2.5, 1.0])
    valid = np.array([True, True, True, True, True, False])
    assert list(label_points(h, valid)) == [GROUND, GROUND, OBJECT, OBJECT, STRUCTURE, 0]


def _scene():
    T = robot_camera()
    floor = Rectangle((10, 0, 0), (1, 0, 0), (0, 1, 0), (30, 30), class_id=1, instance_id=1)
    wall = Rectangle((9.0, 0, 1.5), (0, 1, 0), (0, 0, 1), (20, 3.0), class_id=2, instance_id=2)
    rng = np.random.default_rng(1)
    a, _ = posed_person(PersonSpec(0, BodyShape(1.8, 1.0), "standing", (3.0, 1.0), 0.0), rng, 10)
    b, _ = posed_person(
        PersonSpec(1, BodyShape(1.6, 1.0), "sitting", (5.0, -1.5), 90.0, "chair"), rng, 11
    )
    box = scene_object("box", (6.0, 1.5), 0.2, rng, 12)
    return render([floor, wall] + a + b + box, KINECT2, T), T


def test_proposals_find_persons_and_drop_walls():
    frame, T = _scene()
    rp = RegionProposer(KINECT2)
    props, labels, clusters = rp.propose(frame.depth, return_labels=True)
    wall = frame.instance == 2
    # the wall is fixed structure; only slivers at the image corners, whose top is out of
    # view, can survive as objects
    assert np.any(labels[wall] == STRUCTURE) and np.mean(clusters[wall] > 0) < 0.02
    lab, matched, n = match_persons(props, frame.instance, [10, 11])
    assert n == 2 and sorted(matched[matched >= 0]) == [10, 11]
    assert proposal_recall([matched], [n]) == 1.0
    # each person's box holds its visible pixels (but the feet, within 10 cm of the floor)
    for p, m in zip(props, matched):
        if m >= 0:
            x0, y0, x1, y1 = p.box
            inside = (frame.instance[y0:y1, x0:x1] == m).sum()
            assert inside >= 0.9 * (frame.instance == m).sum()
            patch = p.patch(frame.depth)
            assert patch.shape == (y1 - y0, x1 - x0) and np.all(patch[~p.mask] == 0)
    # the known plane gives the same persons as RANSAC
    props2 = rp.propose(frame.depth, plane_from_pose(T))
    _, matched2, _ = match_persons(props2, frame.instance, [10, 11])
    assert sorted(matched2[matched2 >= 0]) == [10, 11]


def test_recall_counts_missed_persons():
    assert proposal_recall([np.array([10, -1]), np.array([-1])], [2, 1]) == pytest.approx(1 / 3)
    with pytest.raises(ValueError, match="no visible person"):
        proposal_recall([np.array([])], [0])


def test_bad_depth_shape():
    with pytest.raises(ValueError, match="depth shape"):
        RegionProposer(KINECT2).propose(np.zeros((10, 10)))
