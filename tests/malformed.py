"""Shared pieces of the malformed-input tables (tests/test_*_malformed.py).

Each table row is one hostile or benign variant of an on-disk file; a hostile one must fail
with an error whose text starts with the file (and holds the line or key where one applies).
"""

from __future__ import annotations

import os
from pathlib import Path

import pytest

# <repo root>/../shared/real_data, or where PERCEPTLAB_REAL_DATA points (a worktree elsewhere)
REAL = Path(
    os.environ.get("PERCEPTLAB_REAL_DATA")
    or Path(__file__).resolve().parents[2] / "shared" / "real_data"
)


def assert_names(exc: BaseException, path, line: int | None = None, words: str = "") -> str:
    """The error text starts with ``path`` (and ``:line``) and contains ``words``."""
    msg = str(exc)
    head = f"{path}:{line}:" if line is not None else f"{path}"
    assert msg.startswith(head), f"{msg!r} does not start with {head!r}"
    assert words.lower() in msg.lower(), f"{words!r} not in {msg!r}"
    return msg


def needs_real(*parts: str) -> Path:
    p = REAL.joinpath(*parts)
    if not p.exists():
        pytest.skip(f"{p} absent (real data samples are not part of the repository)")
    return p
