"""The architecture read off the imports: the core never imports a paper package, a paper
package never imports another, and only ``latency`` (notebook 05's cross-paper chapter)
spans papers."""

from __future__ import annotations

import ast
from pathlib import Path

import pytest

SRC = Path(__file__).resolve().parents[1] / "src" / "perceptlab"
PAPERS = {"fidelity", "camera_pose", "person", "warehouse", "pedestrians"}
SPANNING = {"latency"}
# the command-line entry points that run every chapter (make replicate, bench, stubs)
ENTRY_POINTS = {"replicate.py", "bench.py", "stubs.py", "report.py"}


def _imports(path: Path) -> set[str]:
    tree = ast.parse(path.read_text(), filename=str(path))
    out = set()
    for node in ast.walk(tree):
        if isinstance(node, ast.Import):
            out |= {a.name for a in node.names}
        elif isinstance(node, ast.ImportFrom) and node.module and node.level == 0:
            out.add(node.module)
            out |= {f"{node.module}.{a.name}" for a in node.names}
    return {m for m in out if m.startswith("perceptlab.")}


def _owner(path: Path) -> str:
    rel = path.relative_to(SRC).parts
    return rel[0] if len(rel) > 1 else "core"


def _paper_of(module: str) -> str | None:
    part = module.split(".")[1]
    return part if part in PAPERS | SPANNING else None


MODULES = sorted(SRC.rglob("*.py"))


@pytest.mark.parametrize("path", MODULES, ids=lambda p: str(p.relative_to(SRC)))
def test_imports_respect_the_layers(path):
    owner = _owner(path)
    if owner == "core" and path.name in ENTRY_POINTS:
        return
    used = {_paper_of(m) for m in _imports(path)} - {None}
    if owner in SPANNING:
        return
    if owner in PAPERS:
        others = used - {owner}
        assert not others, f"{path.relative_to(SRC)} (paper package) imports {sorted(others)}"
    else:
        assert not used, f"{path.relative_to(SRC)} (core) imports paper packages {sorted(used)}"


def test_the_checker_sees_a_violation(tmp_path):
    bad = tmp_path / "m.py"
    bad.write_text("from perceptlab.person.models import build_person_net\n")
    assert _paper_of(next(iter(_imports(bad)))) == "person"
