"""Atomic output, and the one error type for bad input data.

Atomic output: write to a temporary name in the same folder, then rename. A crash or a bad
input half-way through never leaves a truncated results file, and a file that was already
there stays intact until its replacement is complete.

:class:`DataError` is what every reader raises for a file it cannot accept: the message
starts with ``path:line:`` (or ``path:`` where no line applies) so an editor can jump to it.
"""

from __future__ import annotations

import json
import math
import os
import tempfile
from collections.abc import Callable, Iterator
from contextlib import contextmanager
from pathlib import Path
from typing import Any

import numpy as np


class DataError(ValueError):
    """A malformed or inconsistent input file (or parameter), located as ``path:line: message``.

    ``path`` is the offending file (None when the input is not a file, e.g. a parameter),
    ``line`` its 1-based line number (None when no line applies: a binary file, a JSON key,
    a missing file), ``key`` an optional field or parameter name that the message is about.
    ``str(err)`` is ``"path:line: message"``, ``"path: message"`` without a line, and the key,
    when given, leads the message: ``"camera.json: fx: must be > 0, got -1"``.

    A subclass of ValueError, so callers that caught ValueError keep working.
    """

    def __init__(
        self,
        path: str | os.PathLike | None,
        line: int | None = None,
        message: str = "",
        *,
        key: str | None = None,
    ):
        self.path = Path(path) if path is not None else None
        self.line = int(line) if line is not None else None
        self.key = key
        self.message = str(message)
        super().__init__(self._text())

    def _text(self) -> str:
        where = "" if self.path is None else str(self.path)
        if self.line is not None:
            where = f"{where}:{self.line}" if where else f"line {self.line}"
        msg = f"{self.key}: {self.message}" if self.key else self.message
        return f"{where}: {msg}" if where else msg

    def __str__(self) -> str:
        return self._text()

    def __reduce__(self):
        # Keyword-only ``key`` is not carried by BaseException's default pickling; worker
        # processes (DataLoader, multiprocessing) must hand the error back intact.
        return (_rebuild_data_error, (type(self), self.path, self.line, self.message, self.key))


def _rebuild_data_error(cls, path, line, message, key):
    return cls(path, line, message, key=key)


@contextmanager
def atomic_path(path: str | os.PathLike) -> Iterator[Path]:
    """Yield a temporary path beside ``path``; rename it onto ``path`` on success.

    The temporary file keeps ``path``'s suffix so writers that infer a format from
    the name (matplotlib, cv2.imwrite, torch.save) still work.
    """
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    fd, tmp = tempfile.mkstemp(
        prefix=f".{path.stem}.", suffix=f".tmp{path.suffix}", dir=path.parent
    )
    os.close(fd)
    tmp = Path(tmp)
    try:
        yield tmp
        os.replace(tmp, path)
    finally:
        if tmp.exists():
            tmp.unlink()


def write_bytes(path: str | os.PathLike, data: bytes) -> Path:
    with atomic_path(path) as tmp:
        tmp.write_bytes(data)
    return Path(path)


def write_text(path: str | os.PathLike, text: str) -> Path:
    return write_bytes(path, text.encode("utf-8"))


def to_jsonable(obj: Any) -> Any:
    """Convert numpy scalars/arrays, paths and tuples to plain JSON types; NaN/inf -> None."""
    if isinstance(obj, dict):
        return {str(k): to_jsonable(v) for k, v in obj.items()}
    if isinstance(obj, list | tuple):
        return [to_jsonable(v) for v in obj]
    if isinstance(obj, np.ndarray):
        return to_jsonable(obj.tolist())
    if isinstance(obj, np.bool_):
        return bool(obj)
    if isinstance(obj, np.integer):
        return int(obj)
    if isinstance(obj, float | np.floating):
        f = float(obj)
        return f if math.isfinite(f) else None
    if isinstance(obj, os.PathLike):
        return str(obj)
    return obj


def write_json(path: str | os.PathLike, obj: Any) -> Path:
    """Write ``obj`` as indented JSON, atomically. Non-finite floats become null."""
    return write_text(path, json.dumps(to_jsonable(obj), indent=2, sort_keys=False) + "\n")


def save_with(path: str | os.PathLike, writer: Callable[[Path], Any]) -> Path:
    """Call ``writer(tmp_path)`` and atomically move the result to ``path``.

    Example: ``save_with(out / "fig.png", lambda p: fig.savefig(p, dpi=120))``.
    """
    with atomic_path(path) as tmp:
        writer(tmp)
    return Path(path)
