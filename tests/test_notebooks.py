"""Every notebook: committed clean, has a parameters cell, runs on tiny fixtures, and
writes a metrics.json with the contract's keys and finite numbers."""

from __future__ import annotations

import json
import math

import pytest
from conftest import NOTEBOOKS

NAMES = sorted(p.stem for p in NOTEBOOKS.glob("[0-9][0-9]_*.ipynb"))
REQUIRED = {
    "notebook",
    "title",
    "profile",
    "seed",
    "data",
    "runtime_s",
    "metrics",
    "paper",
    "table",
    "claims",
}


def _numbers(obj):
    if isinstance(obj, bool) or obj is None:
        return
    if isinstance(obj, int | float):
        yield obj
    elif isinstance(obj, dict):
        for v in obj.values():
            yield from _numbers(v)
    elif isinstance(obj, list):
        for v in obj:
            yield from _numbers(v)


def test_there_are_notebooks():
    assert "00_synthetic_twins" in NAMES


@pytest.mark.parametrize("name", NAMES)
def test_committed_without_outputs_and_with_parameters_cell(name):
    nb = json.loads((NOTEBOOKS / f"{name}.ipynb").read_text())
    code = [c for c in nb["cells"] if c["cell_type"] == "code"]
    dirty = [i for i, c in enumerate(code) if c.get("outputs") or c.get("execution_count")]
    assert not dirty, f"{name}: code cells {dirty} carry outputs or execution counts"
    tagged = [
        i for i, c in enumerate(code) if "parameters" in c.get("metadata", {}).get("tags", [])
    ]
    assert tagged == [0], f"{name}: the first code cell must be the one tagged 'parameters'"
    src = "".join(code[0]["source"])
    for p in ("profile", "data_dir", "output_dir", "seed", "device"):
        assert f"{p} =" in src, f"{name}: parameters cell lacks {p!r}"
    assert nb["cells"][0]["cell_type"] == "markdown", f"{name}: must open with markdown"


MAX_CELL_LINES = 30  # the notebook contract: logic longer than this belongs in src/perceptlab


@pytest.mark.parametrize("name", NAMES)
def test_no_code_cell_over_the_contract_length(name):
    nb = json.loads((NOTEBOOKS / f"{name}.ipynb").read_text())
    code = [c for c in nb["cells"] if c["cell_type"] == "code"]
    sizes = [sum(1 for line in "".join(c["source"]).splitlines() if line.strip()) for c in code]
    long = {i: n for i, n in enumerate(sizes) if n > MAX_CELL_LINES}
    assert not long, f"{name}: code cells over {MAX_CELL_LINES} non-blank lines {long}"


@pytest.mark.notebook
@pytest.mark.parametrize("name", NAMES)
def test_notebook_runs_on_tiny_and_writes_metrics(name, notebook_metrics):
    m = notebook_metrics(name)
    assert REQUIRED <= set(m), f"{name}: metrics.json lacks {sorted(REQUIRED - set(m))}"
    assert m["notebook"] == name and m["profile"] == "tiny" and m["data"] == "stub"
    assert m["runtime_s"] > 0
    assert all(math.isfinite(x) for x in _numbers(m["metrics"])), f"{name}: non-finite metric"
    assert m["table"], f"{name}: the final table is empty"
    for row in m["table"]:
        assert {"quantity", "paper", "ours", "note"} <= set(row)


@pytest.mark.notebook
@pytest.mark.parametrize("name", NAMES)
def test_executed_notebook_shows_every_figure_it_saved(name, notebook_run):
    """A library module that chose a non-interactive backend hid every figure from the
    executed notebook (and from JupyterLab) while the PNG files were still written."""
    _, out = notebook_run(name)
    saved = sorted(p.name for p in out.rglob("*.png"))
    nb = json.loads((out / f"{name}.ipynb").read_text())
    shown = sum(
        "image/png" in o.get("data", {})
        for c in nb["cells"]
        if c["cell_type"] == "code"
        for o in c.get("outputs", [])
    )
    assert shown >= len(saved), f"{name}: saved {len(saved)} figures {saved}, shows {shown}"
