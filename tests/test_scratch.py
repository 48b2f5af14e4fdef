"""The scratch stack: frames release their arrays, memory is reused and grows to fit."""

from __future__ import annotations

import pickle

import numpy as np
import pytest

from perceptlab.scratch import Scratch


def test_arrays_of_one_frame_do_not_overlap_and_a_closed_frame_is_reused():
    ws = Scratch()
    for _ in range(2):  # the first round grows the stack, the second runs on it
        with ws.frame():
            a = ws.empty((100, 3))
            b = ws.empty(7, np.int32)
            with ws.frame():
                c = ws.empty(50, bool)
                c_addr = c.ctypes.data
            d = ws.empty(50, bool)  # on top again: where c was
            a[:], b[:], d[:] = 1.5, 7, True
            assert a.shape == (100, 3) and a.dtype == np.float64 and b.dtype == np.int32
            assert not np.shares_memory(a, b) and not np.shares_memory(b, d)
            assert np.all(a == 1.5) and np.all(b == 7)
    assert d.ctypes.data == c_addr
    for arr in (a, b, d):
        assert np.shares_memory(arr, ws._memory) and arr.ctypes.data % 64 == 0


def test_the_stack_grows_to_the_most_asked_for_and_then_stops_allocating():
    ws = Scratch()
    assert ws.nbytes == 0
    with ws.frame():
        first = ws.empty(1000)
    assert not np.shares_memory(first, ws._memory)  # did not fit: a fresh array
    held = ws.nbytes
    assert held >= 8000
    for n in (1000, 400, 1000):
        with ws.frame():
            assert np.shares_memory(ws.empty(n), ws._memory)
    assert ws.nbytes == held
    with ws.frame():
        ws.empty(held)  # more than there is: fresh, and the stack grows once the frame closes
    assert ws.nbytes >= 8 * held


def test_empty_needs_an_open_frame_and_pickles_empty():
    ws = Scratch()
    with pytest.raises(RuntimeError, match="open a frame"):
        ws.empty(3)
    with ws.frame():
        ws.empty(10_000)
    assert ws.nbytes > 0 and pickle.loads(pickle.dumps(ws)).nbytes == 0
    with ws.frame():  # an error inside a frame still closes it
        with pytest.raises(ValueError):
            with ws.frame():
                ws.empty(10)
                raise ValueError("inside")
        assert len(ws._frames) == 1
