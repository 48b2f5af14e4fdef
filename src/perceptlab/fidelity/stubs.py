"""``make stubs`` for paper 003: a tiny twin (2 flights, 5.2 s, 128x96, 5 Hz), TUM layout.

Written by the same generator as the full twin (:func:`perceptlab.fidelity.twin.generate_twin`),
so the notebooks' loaders, labels and features run on it unchanged; only its size differs.
"""

from __future__ import annotations

from pathlib import Path

from perceptlab.fidelity.twin import TwinConfig, generate_twin

# Small enough to commit (about 1.5 MB), long enough for train/val/test blocks of time;
# lighter sensor noise than the full twin, because noise is what PNG cannot compress.
STUB_CONFIG = dict(
    n_flights=2,
    duration_s=5.2,
    width=128,
    height=96,
    fps=5.0,
    imu_per_frame=8,
    sheet_share=0.3,
    rgb_noise=0.5,
    depth_noise=0.3,
)


def stub_config(seed: int = 0) -> TwinConfig:
    """The twin configuration of the tiny fixtures in ``data_stubs/fidelity`` (a few short
    flights)."""
    return TwinConfig(seed=seed, **STUB_CONFIG)


def write_stubs(out_dir: Path, seed: int = 0) -> None:
    """Write the tiny fixture into ``out_dir`` (deterministic for a given ``seed``)."""
    out_dir = Path(out_dir)
    tmp = out_dir / "twin"
    generate_twin(tmp, stub_config(seed), processes=1, progress=False)
    for p in tmp.iterdir():
        p.rename(out_dir / p.name)
    tmp.rmdir()
