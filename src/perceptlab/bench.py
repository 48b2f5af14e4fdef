"""``make bench``: speed figures of every package, written to results/bench.json.

Each module in ``MODULES`` exposes ``run(quick: bool = False) -> dict`` of medians or rates
over repeats. Tests never assert on wall-clock time; this is where speed is measured.
"""

from __future__ import annotations

import argparse
import datetime as dt
import importlib
import os
import platform
import time
import traceback
import warnings

from perceptlab.io import DataError, read_json, write_json
from perceptlab.notebook import git_commit, repo_root

# Dotted module paths under perceptlab; a module that does not exist (yet) is skipped.
MODULES = (
    "sim.bench",
    "fidelity.bench",
    "fidelity.flow_bench",
    "camera_pose.bench",
    "person.bench",
    "warehouse.bench",
    "pedestrians.bench",
    "profiling.bench",
    "latency.bench",
    "distributed_bench",
)


def main(argv=None) -> int:
    """``make bench``: run each package's ``bench.run`` and write ``results/bench.json``;
    returns the exit status."""
    ap = argparse.ArgumentParser(description=__doc__)
    ap.add_argument("--quick", action="store_true", help="few repeats (a smoke run)")
    ap.add_argument("--only", nargs="*", default=None, help="module names to run")
    args = ap.parse_args(argv)
    out = {
        "date": dt.datetime.now(dt.UTC).isoformat(timespec="seconds"),
        "git_commit": git_commit(),
        "machine": platform.platform(),
        "cpu_count": os.cpu_count(),
        "results": {},
    }
    path = repo_root() / "results" / "bench.json"
    if args.only and path.exists():  # a partial run updates its rows, keeps the others
        try:
            prev = read_json(path)
            out["results"] = dict(prev.get("results", {})) if isinstance(prev, dict) else {}
        except (DataError, TypeError, ValueError) as exc:  # the other rows are lost: say so
            warnings.warn(f"{path}: unreadable ({exc}); its other rows are not kept", stacklevel=1)
    for name in args.only or MODULES:
        try:
            mod = importlib.import_module(f"perceptlab.{name}")
        except ModuleNotFoundError as exc:
            full = f"perceptlab.{name}"
            if exc.name and (full == exc.name or full.startswith(exc.name + ".")):
                continue
            raise
        t0 = time.perf_counter()
        try:
            res = mod.run(quick=args.quick)
        except Exception as exc:  # report, do not hide, and go on with the others
            res = {"failed": f"{type(exc).__name__}: {exc}", "traceback": traceback.format_exc()}
        res["bench_seconds"] = round(time.perf_counter() - t0, 2)
        out["results"][name] = res
        print(f"{name}: {res}")
    write_json(path, out)
    print(f"wrote {path}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
