"""Habits read off the source: every module and every public module-level function and
class of ``src/perceptlab`` has a docstring, and no code or test cites an issue number
(a reader cannot look one up; say what the code does instead)."""

from __future__ import annotations

import ast
import re
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]
SRC = ROOT / "src" / "perceptlab"

# Public names allowed without a docstring, as "<path under src/perceptlab>::<name>".
# Empty now, and it stays so: document new code instead of listing it here.
UNDOCUMENTED: set[str] = set()

MODULES = sorted(SRC.rglob("*.py"))
ISSUE_NUMBER = re.compile(r"\bissues?[\s_#-]*\d+", re.IGNORECASE)
_DEFS = (ast.FunctionDef, ast.AsyncFunctionDef, ast.ClassDef)


def public_without_docstring(path: Path, root: Path = SRC) -> list[str]:
    """``"<path under root>::<name>"`` of each public top-level function or class of
    ``path`` that has no docstring (names starting with ``_`` are private)."""
    tree = ast.parse(path.read_text(), filename=str(path))
    rel = path.relative_to(root).as_posix()
    return [
        f"{rel}::{node.name}"
        for node in tree.body
        if isinstance(node, _DEFS)
        and not node.name.startswith("_")
        and ast.get_docstring(node) is None
    ]


def test_the_checker_sees_a_missing_docstring(tmp_path):
    mod = tmp_path / "m.py"
    mod.write_text('def f():\n    """Doc."""\n\n\ndef g():\n    pass\n\n\nclass _H:\n    pass\n')
    assert public_without_docstring(mod, tmp_path) == ["m.py::g"]
    assert ISSUE_NUMBER.search("see issue 9 section 1") and ISSUE_NUMBER.search("issue_15")
    assert not ISSUE_NUMBER.search("the tissue model") and not ISSUE_NUMBER.search("issues")


@pytest.mark.parametrize("path", MODULES, ids=lambda p: p.relative_to(SRC).as_posix())
def test_module_and_public_names_have_docstrings(path):
    tree = ast.parse(path.read_text(), filename=str(path))
    assert ast.get_docstring(tree), f"{path.relative_to(SRC)}: no module docstring"
    missing = [n for n in public_without_docstring(path) if n not in UNDOCUMENTED]
    assert not missing, f"public names without a docstring: {missing}"


def test_the_allow_list_only_names_undocumented_code():
    current = {n for p in MODULES for n in public_without_docstring(p)}
    stale = sorted(UNDOCUMENTED - current)
    assert not stale, f"documented (or gone) now: delete from UNDOCUMENTED: {stale}"


@pytest.mark.parametrize("folder", ["src", "tests"])
def test_no_issue_numbers_in_code_or_tests(folder):
    hits = [
        f"{p.relative_to(ROOT)}:{i}: {line.strip()}"
        for p in sorted((ROOT / folder).rglob("*.py"))
        if p.resolve() != Path(__file__).resolve()
        for i, line in enumerate(p.read_text().splitlines(), 1)
        if ISSUE_NUMBER.search(line)
    ]
    assert not hits, "cite what the code does, not an issue number:\n" + "\n".join(hits)
