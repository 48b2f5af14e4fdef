"""Tiny fixtures of the person twin in the NICR layouts (``make stubs``).

A handful of persons (4-10 m away, so the 16-bit PGM patches stay small), the six
non-person buildings and two full frames; deterministic for a seed.
"""

from __future__ import annotations

from pathlib import Path

from perceptlab.person.generate import TwinConfig, write_twin

STUB_CONFIG = TwinConfig(
    n_identities=6,
    n_orientation_only=3,
    n_shared=2,
    per_posture=2,
    per_orientation_person=4,
    per_building=3,
    min_distance=5.0,
    max_distance=10.0,
    n_frames=2,
)


def write_stubs(out_dir: Path, seed: int = 0) -> None:
    """Write the tiny twin into ``out_dir`` (the NICR folders plus ``frames/``)."""
    from dataclasses import replace

    write_twin(Path(out_dir), replace(STUB_CONFIG, seed=seed))
