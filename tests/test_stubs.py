"""data_stubs/ is what `make stubs` writes: byte-for-byte deterministic on one machine, and
the committed copy up to date within what differs between CPUs.

Across CPUs (an AVX-512 Xeon against an AVX2 EPYC) BLAS-backed pose arithmetic differs in
its last bits: a printed float changes in its 16th digit, and a few pixels on primitive
boundaries change owner. So the committed stubs are compared with a fresh build by content
(numbers to 1e-9 relative, at most 1 % of an image's pixels), and determinism is checked
byte for byte between two builds on the same machine.
"""

from __future__ import annotations

import hashlib
import importlib.util
import math
import re
from pathlib import Path

import cv2
import pytest

from perceptlab.stubs import PACKAGES, regenerate

ROOT = Path(__file__).resolve().parents[1]
WITH_STUBS = [
    p
    for p in PACKAGES
    if importlib.util.find_spec(f"perceptlab.{p}") is not None
    and importlib.util.find_spec(f"perceptlab.{p}.stubs") is not None
]


def _digest(folder: Path) -> dict[str, str]:
    return {
        str(p.relative_to(folder)): hashlib.sha256(p.read_bytes()).hexdigest()
        for p in sorted(folder.rglob("*"))
        if p.is_file()
    }


_NUMBER = re.compile(r"(-?\d+(?:\.\d*)?(?:[eE][-+]?\d+)?)")
_IMAGES = {".png", ".pgm", ".jpg", ".jpeg"}


def _content_gap(a: Path, b: Path) -> str | None:
    """None when ``a`` and ``b`` hold the same data up to CPU rounding, else what differs."""
    if a.suffix.lower() in _IMAGES:
        x, y = (cv2.imread(str(p), cv2.IMREAD_UNCHANGED) for p in (a, b))
        if x is None or y is None or x.shape != y.shape or x.dtype != y.dtype:
            return "image shape or type"
        moved = (x != y).reshape(x.shape[0], x.shape[1], -1).any(-1).mean()
        return None if moved <= 0.01 else f"{moved:.1%} of the pixels"
    try:
        ta, tb = a.read_text(encoding="utf-8"), b.read_text(encoding="utf-8")
    except UnicodeDecodeError:
        return "binary bytes"
    pa, pb = _NUMBER.split(ta), _NUMBER.split(tb)
    if len(pa) != len(pb):
        return "text layout"
    for i, (u, v) in enumerate(zip(pa, pb)):
        if i % 2 == 0 and u != v:
            return f"text {u[:30]!r} against {v[:30]!r}"
        if i % 2 == 1 and not math.isclose(float(u), float(v), rel_tol=1e-9, abs_tol=1e-12):
            return f"number {u} against {v}"
    return None


@pytest.mark.parametrize("package", WITH_STUBS)
def test_stubs_regenerate_byte_for_byte(package, tmp_path):
    out = regenerate(package, root=tmp_path / "a")
    fresh, committed = _digest(out), _digest(ROOT / "data_stubs" / package)
    assert fresh, f"{package}: write_stubs wrote nothing"
    again = _digest(regenerate(package, root=tmp_path / "b"))
    assert again == fresh, f"data_stubs/{package}: two builds differ; stubs are not deterministic"
    assert sorted(fresh) == sorted(committed), (
        f"data_stubs/{package} differs from what `make stubs` writes (files "
        f"{sorted(set(fresh) ^ set(committed))[:5]}...): run `make stubs` and commit"
    )
    gaps = {
        k: _content_gap(out / k, ROOT / "data_stubs" / package / k)
        for k in fresh
        if fresh[k] != committed[k]
    }
    gaps = {k: v for k, v in gaps.items() if v is not None}
    assert not gaps, f"data_stubs/{package} is out of date ({gaps}): run `make stubs` and commit"
    size = sum((out / k).stat().st_size for k in fresh)
    assert size < 3_000_000, f"data_stubs/{package} is {size / 1e6:.1f} MB; keep fixtures small"
