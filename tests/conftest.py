"""Shared fixtures. ``notebook_metrics(name)`` executes a notebook once per test session
with papermill on ``profile="tiny"`` and returns the metrics.json it wrote."""

from __future__ import annotations

import json
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]
NOTEBOOKS = ROOT / "notebooks"
KERNEL = "perceptlab"


def execute_notebook(name: str, out_dir: Path, **parameters) -> dict:
    """Run ``notebooks/<name>.ipynb`` into ``out_dir``; return its metrics.json as a dict.

    A failing cell fails the test with papermill's message: the cell and its traceback.
    """
    import papermill as pm

    out_dir.mkdir(parents=True, exist_ok=True)
    params = {"profile": "tiny", "output_dir": str(out_dir), **parameters}
    try:
        pm.execute_notebook(
            str(NOTEBOOKS / f"{name}.ipynb"),
            str(out_dir / f"{name}.ipynb"),
            parameters=params,
            kernel_name=KERNEL,
            cwd=str(ROOT),
            progress_bar=False,
            log_output=False,
        )
    except pm.PapermillExecutionError as exc:
        pytest.fail(
            f"notebook {name} failed in cell {exc.exec_count}:\n{exc.ename}: "
            f"{exc.evalue}\n{''.join(exc.traceback)}",
            pytrace=False,
        )
    path = out_dir / "metrics.json"
    assert path.exists(), f"notebook {name} wrote no metrics.json in {out_dir}"
    return json.loads(path.read_text())


@pytest.fixture(scope="session")
def notebook_run(tmp_path_factory):
    """``run(name) -> (metrics, out_dir)``: each notebook executed once per session."""
    cache: dict[str, tuple[dict, Path]] = {}

    def run(name: str) -> tuple[dict, Path]:
        if name not in cache:
            out = tmp_path_factory.mktemp(name)
            cache[name] = (execute_notebook(name, out), out)
        return cache[name]

    return run


@pytest.fixture(scope="session")
def notebook_metrics(notebook_run):
    return lambda name: notebook_run(name)[0]


@pytest.fixture(scope="module")
def one_torch_thread():
    """Torch on one thread for a test module (``pytestmark = pytest.mark.usefixtures(...)``):
    small tensors gain nothing from threads, and on a shared 2-core machine two waiting
    threads are several times slower than one."""
    import torch

    n = torch.get_num_threads()
    torch.set_num_threads(1)
    yield
    torch.set_num_threads(n)
