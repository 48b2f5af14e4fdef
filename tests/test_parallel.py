import os

import pytest
import torch

from perceptlab.parallel import map_processes


def _pid_and_threads(x):
    return x * x, os.getpid(), torch.get_num_threads()


def test_map_processes_keeps_order_in_workers():
    assert map_processes(abs, [-3, 1, -2], workers=1) == [3, 1, 2]
    assert map_processes(abs, [-3, 1, -2, -7], workers=2) == [3, 1, 2, 7]


def test_more_workers_than_cores_run_in_other_processes_with_their_threads():
    out = map_processes(_pid_and_threads, [1, 2, 3], workers=3, threads=1)
    assert [o[0] for o in out] == [1, 4, 9]
    assert os.getpid() not in {o[1] for o in out}
    assert {o[2] for o in out} == {1}


def test_bad_counts_name_the_parameter():
    with pytest.raises(ValueError, match="workers"):
        map_processes(abs, [1], workers=0)
    with pytest.raises(ValueError, match="threads"):
        map_processes(abs, [1, 2], workers=2, threads=0)
