"""Scratch memory for a numpy pipeline run frame after frame, as a stack.

A numpy pipeline over a 512x424 image makes a dozen image-sized temporaries per frame.
Whether their memory is fresh each time is up to the C allocator and the process's
history: when it is, every 4 KB page costs a fault (about 3 us on the virtual machines
this project is measured on, 425 of them for one float64 image), as much as the
arithmetic on it. Arrays kept from frame to frame avoid that, but one array per
temporary spreads the pipeline over more memory than fits in cache, and a memory-bound
step then runs up to 1.6x slower (measured on the region proposer). A stack gives both:
each frame of the pipeline carves its arrays from memory allocated once, and releases
them when it ends, so the next step reuses memory that is still in cache, as a C++
implementation's stack would.
"""

from __future__ import annotations

import math

import numpy as np

_ALIGN = 64  # bytes: a cache line, and what numpy's SIMD loops like


class Scratch:
    """A stack of scratch memory: ``with scratch.frame():`` opens a frame, ``empty(shape,
    dtype)`` inside it returns an uninitialised array on top of the stack, and closing the
    frame releases every array it handed out.

    The memory grows to fit: an array that does not fit is a fresh numpy array, and when
    the outermost frame closes the stack is reallocated a quarter larger than the most any
    frame asked for, so from the second frame of the same pipeline on nothing is allocated.
    The arrays must not outlive their frame (copy what a call returns). Not thread-safe:
    one owner at a time. Pickling gives an empty stack.
    """

    def __init__(self) -> None:
        self._memory = np.empty(0, np.uint8)
        self._top = 0  # first free byte
        self._high = 0  # the most bytes ever asked for at once
        self._frames: list[int] = []  # the top of the stack when each open frame began

    def frame(self) -> Scratch:
        """``with scratch.frame():`` (a context manager; ``as`` gives the scratch)."""
        return self

    def __enter__(self) -> Scratch:
        self._frames.append(self._top)
        return self

    def __exit__(self, *exc) -> None:
        self._top = self._frames.pop()
        if not self._frames and self._high > self._memory.size:
            size = self._high + self._high // 4
            raw = np.empty(size + _ALIGN, np.uint8)
            skip = -raw.ctypes.data % _ALIGN
            self._memory = raw[skip : skip + size]

    def empty(self, shape, dtype=np.float64) -> np.ndarray:
        """An array of ``shape`` and ``dtype`` (contents undefined), valid until the
        innermost open frame closes."""
        if not self._frames:
            raise RuntimeError("Scratch.empty: open a frame first (with scratch.frame(): ...)")
        shape = (int(shape),) if np.ndim(shape) == 0 else tuple(int(s) for s in shape)
        dtype = np.dtype(dtype)
        start = -(-self._top // _ALIGN) * _ALIGN
        end = start + math.prod(shape) * dtype.itemsize
        self._top = end
        self._high = max(self._high, end)
        if end > self._memory.size:
            return np.empty(shape, dtype)
        return self._memory[start:end].view(dtype).reshape(shape)

    @property
    def nbytes(self) -> int:
        """Bytes of memory the stack holds."""
        return self._memory.size

    def __reduce__(self):
        return (Scratch, ())
