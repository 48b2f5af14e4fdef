"""Tiny fixtures for CI: the Dome and Map twins at 64 x 64 pixels, few images.

``data_stubs/camera_pose/Dome`` (Panoptic ``calibration_dome.json`` + Cambridge lists) and
``data_stubs/camera_pose/Map`` (Cambridge lists), in the real datasets' on-disk formats.
"""

from __future__ import annotations

from pathlib import Path

from perceptlab.camera_pose.twin import write_twins

STUB_COUNTS = {"dome_train": 24, "dome_test": 8, "map_train": 24, "map_test": 8}
STUB_SIZE = 64


def write_stubs(out_dir: Path, seed: int = 0) -> None:
    """Write the fixtures into ``out_dir`` (deterministic for a given seed)."""
    write_twins(Path(out_dir), **STUB_COUNTS, size=STUB_SIZE, seed=seed)
