"""The optimizer / learning-rate grid of paper 000 section V-A."""

from __future__ import annotations

from dataclasses import replace

import pytest
from test_person_training import _data

from perceptlab.person.lr_grid import (
    PAPER_LR_GRID,
    best_point,
    check_grid,
    grid_points,
    parse_point,
    point_key,
    search_lr,
)
from perceptlab.person.training import TrainConfig, split_metrics, train_person_net

pytestmark = pytest.mark.usefixtures("one_torch_thread")


def test_paper_grid_has_the_nine_points_of_section_5a():
    pts = grid_points("paper")
    assert len(pts) == 9
    assert [lr for o, lr in pts if o == "sgd"] == [0.001, 0.01, 0.05, 0.1, 0.2]
    assert [lr for o, lr in pts if o == "adam"] == [0.0001, 0.0005, 0.001, 0.01]
    assert check_grid("paper") == PAPER_LR_GRID
    assert check_grid({"adam": 1e-3}) == {"adam": (0.001,)}  # a bare number is one point


@pytest.mark.parametrize(
    "grid, match",
    [
        ({"rmsprop": [0.1]}, "unknown optimizer 'rmsprop'"),
        ({"sgd": []}, r"'sgd'\]: no learning rates"),
        ({"adam": [0.0]}, r"learning rate 0.0 is not in \(0, 1\]"),
        ({"adam": [2.0]}, "not in"),
        ({"adam": [float("nan")]}, "not in"),
        ({"adam": [True]}, "not in"),
        ({"adam": ["0.1"]}, "not in"),
        ({"sgd": [0.1, 0.1]}, "repeated"),
        ({}, "non-empty"),
        ("fast", "'paper'"),
    ],
)
def test_bad_grids_name_the_parameter(grid, match):
    with pytest.raises(ValueError, match=match) as err:
        check_grid(grid, "big_lr_grid")
    assert "'big_lr_grid'" in str(err.value)


def test_point_keys_round_trip():
    assert point_key("adam", 0.0005) == "adam@0.0005"
    assert parse_point(point_key("sgd", 0.2)) == ("sgd", 0.2)
    with pytest.raises(ValueError, match="not a grid point"):
        parse_point("adam0.1")


def test_best_point_single_and_multi_task():
    assert best_point({"a": {"person_f1": 0.7}, "b": {"person_f1": 0.9}}) == "b"
    assert (
        best_point({"a": {"orientation_mae_deg": 20.0}, "b": {"orientation_mae_deg": 30.0}}) == "a"
    )
    # rank sums O + P: a 1+3, b 2+1, c 3+2 -> b; ties would go to the earlier key
    val = {
        "a": {"orientation_mae_deg": 10.0, "posture_bacc": 0.5},
        "b": {"orientation_mae_deg": 12.0, "posture_bacc": 0.9},
        "c": {"orientation_mae_deg": 15.0, "posture_bacc": 0.8},
    }
    assert best_point(val) == "b"
    assert best_point({"x": {"person_f1": 0.5}, "y": {"person_f1": 0.5}}) == "x"
    with pytest.raises(ValueError, match="no runs"):
        best_point({})


def test_search_lr_trains_every_point_and_keeps_the_best_on_validation(tmp_path):
    d = _data(24)
    data = {"train": d, "valid": _data(24, seed=1), "test": _data(24, seed=2)}
    cfg = TrainConfig(
        backbone="mobilenet_v2_0.25",
        tasks=("person", "posture"),
        input_size=(32, 32),
        epochs=2,
        batch_size=8,
        seed=0,
    )
    grid = {"adam": [1e-3, 1e-2], "sgd": [0.05]}
    g = search_lr(cfg, data, grid, checkpoint_root=tmp_path)
    assert list(g.points) == ["adam@0.001", "adam@0.01", "sgd@0.05"]
    assert g.best_key == best_point({k: p["val"] for k, p in g.points.items()})
    assert (g.optimizer, g.lr) == parse_point(g.best_key)
    assert g.result.config.tasks == ("person", "posture")
    assert g.test == g.points[g.best_key]["test"] and set(g.test) == {"person_f1", "posture_bacc"}
    # each point has its own checkpoint folder, and a rerun resumes to the same metrics
    assert len([p for p in tmp_path.iterdir() if p.is_dir()]) == 3
    again = search_lr(cfg, data, grid, checkpoint_root=tmp_path)
    assert again.points == g.points and again.best_key == g.best_key
    # the grid point really reaches the optimizer: another point trains differently
    opt, lr = next((o, v) for o, v in grid_points(grid) if point_key(o, v) != g.best_key)
    other = train_person_net(replace(cfg, optimizer=opt, lr=lr), d, data["valid"])
    assert [h["train_loss"] for h in other.history] != [h["train_loss"] for h in g.result.history]


def test_prune_keeps_the_winner_and_the_losers_metrics(tmp_path, monkeypatch):
    import perceptlab.person.lr_grid as lg

    data = {"train": _data(24), "valid": _data(24, seed=1), "test": _data(24, seed=2)}
    cfg = TrainConfig(
        backbone="mobilenet_v2_0.25",
        tasks=("person",),
        input_size=(32, 32),
        epochs=2,
        batch_size=8,
        seed=0,
    )
    grid = {"adam": [1e-3, 1e-2], "sgd": [0.05]}
    g = search_lr(cfg, data, grid, checkpoint_root=tmp_path, prune=True)
    folders = [p for p in tmp_path.iterdir() if p.is_dir()]
    assert folders == [g.result.checkpoint_dir]  # only the winner keeps its weights
    assert len(list(tmp_path.glob("*.point.json"))) == 3
    # a rerun trains nothing new: the winner resumes, the losers come from their json
    trained = []
    real = lg.train_person_net
    monkeypatch.setattr(
        lg, "train_person_net", lambda c, *a, **k: trained.append(c) or real(c, *a, **k)
    )
    again = search_lr(cfg, data, grid, checkpoint_root=tmp_path, prune=True)
    assert again.points == g.points and again.best_key == g.best_key
    assert [(c.optimizer, c.lr) for c in trained] == [(g.optimizer, g.lr)]
    # the winner's weights gone too: it is retrained, to the same metrics
    import shutil

    shutil.rmtree(g.result.checkpoint_dir)
    third = search_lr(cfg, data, grid, checkpoint_root=tmp_path, prune=True)
    assert third.best_key == g.best_key and third.result.checkpoint_dir.exists()
    assert split_metrics(third.result, data["test"]) == g.test  # retrained, not read back
