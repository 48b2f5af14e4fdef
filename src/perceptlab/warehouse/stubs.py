"""Tiny fixture of the warehouse twin for CI: 20 frames at 160 x 120 (the 640 x 480 L515
camera scaled by 1/4, written to camera.json), in the full twin's on-disk layout."""

from __future__ import annotations

from pathlib import Path

from perceptlab.warehouse.twin import write_twin

STUB_FRAMES = 20
STUB_SCALE = 0.25


def write_stubs(out_dir: Path, seed: int = 0) -> None:
    """Write the tiny warehouse fixtures (a few frames, JSON-lines annotations) into
    ``out_dir``."""
    write_twin(Path(out_dir), STUB_FRAMES, seed=seed, scale=STUB_SCALE, test_fraction=0.3)
