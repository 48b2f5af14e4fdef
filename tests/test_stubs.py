"""data_stubs/ is exactly what `make stubs` writes: deterministic, and committed up to date."""

from __future__ import annotations

import hashlib
import importlib.util
from pathlib import Path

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


@pytest.mark.parametrize("package", WITH_STUBS)
def test_stubs_regenerate_byte_for_byte(package, tmp_path):
    out = regenerate(package, root=tmp_path)
    fresh, committed = _digest(out), _digest(ROOT / "data_stubs" / package)
    assert fresh, f"{package}: write_stubs wrote nothing"
    assert sorted(fresh) == sorted(committed), (
        f"data_stubs/{package} differs from what `make stubs` writes (files "
        f"{sorted(set(fresh) ^ set(committed))[:5]}...): run `make stubs` and commit"
    )
    changed = [k for k in fresh if fresh[k] != committed[k]]
    assert not changed, f"data_stubs/{package}: {changed[:5]} differ; stubs are not deterministic"
    size = sum((out / k).stat().st_size for k in fresh)
    assert size < 3_000_000, f"data_stubs/{package} is {size / 1e6:.1f} MB; keep fixtures small"
