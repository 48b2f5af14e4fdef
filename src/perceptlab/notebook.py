"""The notebook contract in code: parameter checks, data modes, and the metrics.json writer.

Every notebook's first code cell (tagged ``parameters``) sets ``profile``, ``data_dir``,
``output_dir``, ``seed``, ``device`` and its own knobs, then calls :func:`start`. Knobs
left at ``None`` take the profile's default through :func:`pick`; a bad value stops the
notebook at once with a message naming the parameter and the allowed values.
"""

from __future__ import annotations

import datetime as _dt
import platform
import subprocess
import time
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from perceptlab.io import save_with, write_json
from perceptlab.seeding import resolve_device, seed_everything

PROFILES = ("tiny", "full", "real")
DATA_LABELS = {"tiny": "stub", "full": "synthetic twin"}


def repo_root() -> Path:
    """The repository root (the folder holding pyproject.toml), else the working directory."""
    here = Path(__file__).resolve().parents[2]
    return here if (here / "pyproject.toml").exists() else Path.cwd()


def check_choice(name: str, value: Any, allowed) -> Any:
    """Return ``value`` if it is one of ``allowed``, else raise naming the parameter."""
    allowed = tuple(allowed)
    if value not in allowed:
        raise ValueError(f"parameter {name!r} must be one of {allowed}, got {value!r}")
    return value


def check_range(name: str, value: Any, lo=None, hi=None, integer: bool = False) -> Any:
    """Return ``value`` if it is a number in [lo, hi] (an int when ``integer``), else raise."""
    kind = "an integer" if integer else "a number"
    ok_type = (
        isinstance(value, int | np.integer)
        if integer
        else isinstance(value, int | float | np.integer | np.floating)
    )
    if isinstance(value, bool) or not ok_type:
        raise ValueError(f"parameter {name!r} must be {kind}, got {value!r}")
    if (lo is not None and value < lo) or (hi is not None and value > hi):
        raise ValueError(f"parameter {name!r} must be in [{lo}, {hi}], got {value!r}")
    return value


def pick(name: str, value: Any, profile: str, **by_profile: Any) -> Any:
    """``value`` if set, else the default of ``profile`` (``real`` falls back to ``full``)."""
    if value is not None:
        return value
    if profile in by_profile:
        return by_profile[profile]
    if profile == "real" and "full" in by_profile:
        return by_profile["full"]
    raise ValueError(f"parameter {name!r} has no default for profile {profile!r}; set it")


def git_commit() -> str:
    try:
        out = subprocess.run(
            ["git", "rev-parse", "--short", "HEAD"],
            cwd=repo_root(),
            capture_output=True,
            text=True,
            timeout=5,
        )
        dirty = subprocess.run(
            ["git", "status", "--porcelain", "--untracked-files=no"],
            cwd=repo_root(),
            capture_output=True,
            text=True,
            timeout=5,
        )
        return out.stdout.strip() + ("+dirty" if dirty.stdout.strip() else "") or "unknown"
    except (OSError, subprocess.SubprocessError):
        return "unknown"


@dataclass
class NotebookRun:
    """What one execution of a notebook is: its mode, folders, seed and clock."""

    notebook: str
    profile: str
    data_dir: Path
    output_dir: Path
    seed: int
    device: str
    rng: np.random.Generator
    started: float = field(default_factory=time.perf_counter)
    notes: list[str] = field(default_factory=list)

    @property
    def data_label(self) -> str:
        """'stub', 'synthetic twin', or the real dataset's path: said in every table."""
        return DATA_LABELS.get(self.profile, str(self.data_dir))

    def note(self, text: str) -> None:
        """Record a caveat (printed now, kept in metrics.json and the report)."""
        print(f"NOTE: {text}")
        self.notes.append(text)

    def figure(self, fig, name: str, dpi: int = 110) -> Path:
        """Save a matplotlib figure as ``output_dir/name.png``, atomically."""
        return save_with(
            self.output_dir / f"{name}.png", lambda p: fig.savefig(p, dpi=dpi, bbox_inches="tight")
        )

    def finish(
        self,
        *,
        title: str,
        metrics: dict,
        paper: dict,
        table: list[dict],
        claims: list[dict] | None = None,
        extra: dict | None = None,
    ) -> dict:
        """Write ``output_dir/metrics.json`` and return what was written.

        ``table`` rows: ``{"quantity", "paper", "ours", "note"}`` (paper may be None where
        the paper gives no number). ``claims``: ``{"claim", "reproduced": bool | None,
        "evidence"}`` with None meaning "not testable on this data".
        """
        for row in table:
            missing = {"quantity", "paper", "ours", "note"} - set(row)
            if missing:
                raise ValueError(f"table row {row!r} lacks {sorted(missing)}")
        record = {
            "notebook": self.notebook,
            "title": title,
            "profile": self.profile,
            "seed": self.seed,
            "data": self.data_label,
            "device": self.device,
            "runtime_s": round(time.perf_counter() - self.started, 3),
            "metrics": metrics,
            "paper": paper,
            "table": table,
            "claims": claims or [],
            "notes": self.notes,
            "git_commit": git_commit(),
            "date": _dt.datetime.now(_dt.UTC).strftime("%Y-%m-%d %H:%M UTC"),
            "machine": f"{platform.machine()} {platform.processor() or ''}".strip(),
            **(extra or {}),
        }
        write_json(self.output_dir / "metrics.json", record)
        return record


def start(
    notebook: str,
    *,
    package: str,
    profile: str,
    data_dir=None,
    output_dir=None,
    seed: int = 0,
    device: str = "auto",
) -> NotebookRun:
    """Validate the common parameters, seed everything, resolve folders.

    ``data_dir`` None means ``data_stubs/<package>`` for ``tiny`` and ``data/<package>``
    (the cached full-scale twin) for ``full``; ``real`` needs an explicit path.
    ``output_dir`` None means ``results/<notebook>``.
    """
    check_choice("profile", profile, PROFILES)
    check_choice("device", device, ("auto", "cpu", "cuda"))
    check_range("seed", seed, 0, 2**32 - 1, integer=True)
    root = repo_root()
    if data_dir is None:
        if profile == "real":
            raise ValueError(
                "parameter 'data_dir' must point at the real dataset when "
                "profile='real' (see README: data modes)"
            )
        data_dir = root / ("data_stubs" if profile == "tiny" else "data") / package
    data_dir = Path(data_dir).expanduser()
    if profile == "real" and not data_dir.exists():
        raise FileNotFoundError(f"parameter 'data_dir': {data_dir} does not exist")
    output_dir = Path(output_dir) if output_dir is not None else root / "results" / notebook
    output_dir.mkdir(parents=True, exist_ok=True)
    rng = seed_everything(int(seed))
    run = NotebookRun(
        notebook,
        profile,
        data_dir.resolve(),
        output_dir.resolve(),
        int(seed),
        resolve_device(device),
        rng,
    )
    print(
        f"{notebook}: profile={profile} data={run.data_label} ({run.data_dir}) "
        f"device={run.device} seed={seed} -> {run.output_dir}"
    )
    return run
