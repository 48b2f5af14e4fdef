"""``make stubs``: regenerate data_stubs/ deterministically from the twins.

Each paper package that has tiny fixtures exposes ``perceptlab.<package>.stubs.write_stubs(
out_dir: Path, seed: int = 0)``, which writes its fixture in the real dataset's on-disk
format into ``out_dir``. The fixture is built in a temporary folder and swapped in whole,
so a failure leaves the committed stubs untouched.
"""

from __future__ import annotations

import importlib
import sys
from pathlib import Path

from perceptlab.io import cached_dir
from perceptlab.notebook import repo_root

PACKAGES = ("fidelity", "camera_pose", "person", "warehouse", "pedestrians")


def regenerate(package: str, root: Path | None = None, seed: int = 0) -> Path | None:
    """Rebuild ``data_stubs/<package>``; None when the package has no stubs module yet."""
    try:
        mod = importlib.import_module(f"perceptlab.{package}.stubs")
    except ModuleNotFoundError as exc:
        if exc.name in (f"perceptlab.{package}", f"perceptlab.{package}.stubs"):
            return None
        raise
    target = (root or repo_root() / "data_stubs") / package
    cached_dir(target, None, lambda tmp: mod.write_stubs(tmp, seed=seed))  # always rebuilt
    return target


def main(argv=None) -> int:
    """Command line: regenerate the stubs of the packages named (default: all of them)."""
    names = (argv if argv else sys.argv[1:]) or PACKAGES
    for name in names:
        out = regenerate(name)
        print(f"{name}: {'written to ' + str(out) if out else 'no stubs module yet, skipped'}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
