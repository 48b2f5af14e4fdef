"""Independent jobs in spawned worker processes, for the chapters that train many small
networks on a few cores.

Small networks gain little from a second torch thread (their steps are dominated by
per-operator overhead, not arithmetic), so on a 2-core machine two or three processes of
one thread each finish a list of independent fits sooner than one process of two threads.
Results do not depend on the number of workers as long as every job seeds itself.
"""

from __future__ import annotations

import multiprocessing as mp

import torch


def _set_threads(threads: int) -> None:
    torch.set_num_threads(threads)


def map_processes(fn, items: list, workers: int = 1, threads: int = 1) -> list:
    """``[fn(x) for x in items]``, in ``workers`` spawned processes of ``threads`` torch
    threads each when ``workers`` > 1 (``fn`` must be picklable: a module-level function
    or a ``functools.partial`` of one). The order of the results is that of ``items``.

    ``workers`` may exceed the core count: three equal jobs on two cores end after about
    1.5 job-times together, against 2 in rounds of two and one.
    """
    if workers < 1:
        raise ValueError(f"workers must be >= 1, got {workers}")
    if threads < 1:
        raise ValueError(f"threads must be >= 1, got {threads}")
    if workers == 1 or len(items) <= 1:
        return [fn(x) for x in items]
    with mp.get_context("spawn").Pool(min(workers, len(items)), _set_threads, (threads,)) as pool:
        return pool.map(fn, items, chunksize=1)
