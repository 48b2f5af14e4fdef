"""The optimizer and initial-learning-rate grid of paper 000 section V-A.

The paper trained every configuration with SGD (momentum 0.9) over five initial learning
rates and with Adam over four, and reported the run best on validation. A *grid* here is
a mapping ``{optimizer: [lr, ...]}``; :func:`search_lr` trains one configuration once per
grid point and keeps the point whose validation metrics rank best.
"""

from __future__ import annotations

import json
import math
import shutil
from collections.abc import Mapping
from dataclasses import dataclass, field, replace
from pathlib import Path

from perceptlab.io import DataError, discard_cache, read_text, write_json
from perceptlab.person.evaluation import rank_sum_epoch
from perceptlab.person.training import TrainConfig, TrainResult, split_metrics, train_person_net

# Section V-A: "SGD with momentum of 0.9 and Adam with initial learning rates of
# {0.001, 0.01, 0.05, 0.1, 0.2} and {0.0001, 0.0005, 0.001, 0.01}, respectively"
PAPER_LR_GRID: dict[str, tuple[float, ...]] = {
    "sgd": (0.001, 0.01, 0.05, 0.1, 0.2),
    "adam": (0.0001, 0.0005, 0.001, 0.01),
}
OPTIMIZERS = ("adam", "sgd")


def check_grid(grid, name: str = "lr_grid") -> dict[str, tuple[float, ...]]:
    """Validate a grid ``{optimizer: [lr, ...]}`` (or the string "paper"); the error names
    the parameter ``name``; a string holding a JSON object is parsed first. Returns it with
    tuples of floats, optimizers in given order."""
    if isinstance(grid, str) and grid.strip().startswith("{"):
        try:  # papermill -p passes a dict as its JSON text
            grid = json.loads(grid)
        except json.JSONDecodeError as exc:
            raise ValueError(
                f"parameter {name!r}: invalid JSON grid {grid!r} ({exc.msg})"
            ) from None
    if isinstance(grid, str):
        if grid != "paper":
            raise ValueError(
                f"parameter {name!r}: a grid is a dict optimizer -> learning rates or "
                f"'paper', got {grid!r}"
            )
        grid = PAPER_LR_GRID
    if not isinstance(grid, Mapping) or not grid:
        raise ValueError(
            f"parameter {name!r}: expected a non-empty dict optimizer -> "
            f"learning rates, got {grid!r}"
        )
    out = {}
    for opt, lrs in grid.items():
        if opt not in OPTIMIZERS:
            raise ValueError(
                f"parameter {name!r}: unknown optimizer {opt!r} (choose from {OPTIMIZERS})"
            )
        lrs = (lrs,) if isinstance(lrs, (int, float)) else tuple(lrs)
        if not lrs:
            raise ValueError(f"parameter {name!r}[{opt!r}]: no learning rates")
        for lr in lrs:
            bad = isinstance(lr, bool) or not isinstance(lr, (int, float))
            if bad or not math.isfinite(lr) or not 0 < lr <= 1:
                raise ValueError(
                    f"parameter {name!r}[{opt!r}]: learning rate {lr!r} is not in (0, 1]"
                )
        if len(set(lrs)) != len(lrs):
            raise ValueError(f"parameter {name!r}[{opt!r}]: repeated learning rate in {lrs}")
        out[opt] = tuple(float(v) for v in lrs)
    return out


def grid_points(grid) -> list[tuple[str, float]]:
    """The (optimizer, lr) points of a grid, in its order."""
    return [(opt, lr) for opt, lrs in check_grid(grid).items() for lr in lrs]


def point_key(optimizer: str, lr: float) -> str:
    """A readable name of a grid point, e.g. ``"adam@0.001"`` (metrics.json keys)."""
    return f"{optimizer}@{lr:g}"


def parse_point(key: str) -> tuple[str, float]:
    """Inverse of :func:`point_key`: ``"sgd@0.1"`` -> ("sgd", 0.1)."""
    opt, sep, lr = key.partition("@")
    if not sep or opt not in OPTIMIZERS:
        raise ValueError(f"not a grid point: {key!r} (expected e.g. 'adam@0.001')")
    return opt, float(lr)


def best_point(val: dict[str, dict]) -> str:
    """The key whose validation metrics have the smallest sum of per-task ranks (for one
    task simply its best metric; ties go to the earlier key)."""
    if not val:
        raise ValueError("best_point: no runs to choose from")
    keys = list(val)
    return keys[rank_sum_epoch([{f"val_{k}": v for k, v in val[q].items()} for q in keys])]


@dataclass
class GridSearch:
    """The outcome of :func:`search_lr`: the chosen point's run and test metrics, and
    every point's validation and test metrics (``points[key] = {"val": .., "test": ..}``)."""

    best_key: str
    result: TrainResult
    test: dict
    points: dict = field(default_factory=dict)

    @property
    def optimizer(self) -> str:
        return self.result.config.optimizer

    @property
    def lr(self) -> float:
        return self.result.config.lr


def _read_point(summary: Path) -> dict | None:
    """A pruned point's metrics ``{"val": {...}, "test": {...}}`` from its json, or None when
    the file is unreadable (deleted with a warning; the point is then trained again)."""
    try:
        point = json.loads(read_text(summary))
        if not (
            isinstance(point, dict) and all(isinstance(point.get(k), dict) for k in ("val", "test"))
        ):
            raise ValueError("expected {'val': {...}, 'test': {...}}")
    except (DataError, ValueError) as exc:
        discard_cache(summary, exc)
        return None
    return point


def search_lr(
    cfg: TrainConfig, data: dict, grid, *, checkpoint_root=None, device="cpu", prune: bool = False
) -> GridSearch:
    """Train ``cfg`` at every (optimizer, lr) of ``grid`` and keep the best on validation.

    ``data`` holds the stacked ``train`` / ``valid`` / ``test`` splits. With several tasks
    the choice is by the sum of per-task ranks over *all* points (a pairwise running best
    would not give the same answer), so every point's network is held until the end.

    With ``checkpoint_root`` every point resumes from its own checkpoint folder (named by
    :meth:`TrainConfig.key`, which hashes the optimizer and lr) and leaves its metrics in
    ``<key>.point.json`` beside it. ``prune`` then deletes the losing points' folders: a
    rerun reads their metrics from the json instead of training them again, and should a
    changed grid make a pruned point the winner, it is retrained (same seed, same run).
    """
    root = Path(checkpoint_root) if checkpoint_root is not None else None
    runs, points, configs = {}, {}, {}
    for opt, lr in grid_points(grid):
        run = replace(cfg, optimizer=opt, lr=lr)
        key = point_key(opt, lr)
        configs[key] = run
        summary = root / f"{run.key()}.point.json" if root is not None else None
        if summary is not None and summary.exists() and not (root / run.key()).exists():
            point = _read_point(summary)  # a pruned loser
            if point is not None:
                points[key] = point
                continue
        runs[key] = _train(run, data, root, device)
        points[key] = {
            "val": dict(runs[key].val),
            "test": split_metrics(runs[key], data["test"], device),
            "budget": runs[key].budget,
        }
        if summary is not None:
            write_json(summary, points[key])
    best = best_point({k: p["val"] for k, p in points.items()})
    if best not in runs:
        runs[best] = _train(configs[best], data, root, device)
    if prune and root is not None:
        for key, res in runs.items():
            if key != best and res.checkpoint_dir is not None:
                shutil.rmtree(res.checkpoint_dir, ignore_errors=True)
    return GridSearch(best, runs[best], points[best]["test"], points)


def _train(cfg: TrainConfig, data: dict, root, device) -> TrainResult:
    return train_person_net(cfg, data["train"], data["valid"], checkpoint_root=root, device=device)
