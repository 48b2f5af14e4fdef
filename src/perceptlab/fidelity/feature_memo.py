"""A per-image memo of the classical features, shared by notebooks 01 and 02.

Both notebooks describe the same twin flights with LBP + BRISK + Harris
(:func:`~perceptlab.fidelity.features.image_features`): notebook 01 its labelled frames,
notebook 02 its dataset rows. The features are the slow step (about 27 ms an image), so
each flight keeps one memo file, ``<cache_root>/<flight>/image_features.npz``, keyed by
image file name and size; whichever notebook runs second computes only the images the
first did not. This module imports only OpenCV and NumPy, so spawned workers start fast.
"""

from __future__ import annotations

from collections.abc import Callable, Sequence
from pathlib import Path

import cv2
import numpy as np

from perceptlab.fidelity.features import FEATURE_NAMES, image_features
from perceptlab.io import CACHE_READ_ERRORS, atomic_path, discard_cache

MEMO_NAME = "image_features.npz"
# bump when image_features changes: a memo of another version is ignored and rewritten
FEATURES_VERSION = 1

__all__ = [
    "MEMO_NAME",
    "FEATURES_VERSION",
    "memo_path",
    "read_rgb",
    "memo_covers",
    "image_features_of",
]


def memo_path(cache_root, flight: str) -> Path:
    """Where the memo of ``flight`` lives under ``cache_root``."""
    return Path(cache_root) / flight / MEMO_NAME


def read_rgb(path) -> np.ndarray:
    """An image file as (H, W, 3) uint8 RGB; unreadable files raise naming the file."""
    img = cv2.imread(str(path), cv2.IMREAD_COLOR)
    if img is None:
        raise ValueError(f"cannot read image {path}")
    return cv2.cvtColor(img, cv2.COLOR_BGR2RGB)


def _key(path) -> str:
    p = Path(path)
    return f"{p.name}:{p.stat().st_size}"


def _read_memo(path: Path) -> dict[str, np.ndarray]:
    """The memo's entries; a missing or other-version memo counts as empty, an unreadable
    one is deleted with a warning naming it (it is a cache: the features are computed again)."""
    if not path.exists():
        return {}
    try:
        with np.load(path, allow_pickle=False) as z:
            if int(z["version"]) != FEATURES_VERSION or z["features"].shape[1:] != (
                len(FEATURE_NAMES),
            ):
                return {}
            keys, feats = z["keys"].tolist(), z["features"]
        if len(keys) != len(feats) or not np.all(np.isfinite(feats)):
            raise ValueError(f"{len(keys)} keys for {len(feats)} feature rows, or non-finite")
        return dict(zip(keys, feats))
    except CACHE_READ_ERRORS as exc:
        discard_cache(path, exc)
        return {}


def memo_covers(files: Sequence, memo) -> bool:
    """True when ``memo`` already holds the features of every one of ``files``."""
    known = _read_memo(Path(memo))
    return all(_key(f) in known for f in files)


def image_features_of(
    files: Sequence,
    memo: Path | None = None,
    *,
    read: Callable[[int], np.ndarray] | None = None,
    progress: bool = False,
    desc: str = "features",
) -> np.ndarray:
    """(M, 99) features of the image ``files``, taken from and added to ``memo``.

    ``read(j)`` returns image ``j`` as RGB (default :func:`read_rgb` of ``files[j]``; a
    loader that names the list file and line can be passed instead). The memo is written
    only when something was added, to a temporary name first.
    """
    read = read or (lambda j: read_rgb(files[j]))
    keys = [_key(f) for f in files]
    known = _read_memo(Path(memo)) if memo is not None else {}
    todo = [j for j, k in enumerate(keys) if k not in known]
    if todo:
        from tqdm.auto import tqdm

        for j in tqdm(todo, desc=desc, disable=not progress, leave=False):
            known[keys[j]] = image_features(read(j))
        if memo is not None:
            names = sorted(known)
            with atomic_path(Path(memo)) as tmp:  # keeps the .npz suffix
                np.savez(
                    tmp,
                    version=FEATURES_VERSION,
                    keys=np.array(names),
                    features=np.stack([known[k] for k in names]).astype(np.float64),
                )
    if not keys:
        return np.zeros((0, len(FEATURE_NAMES)))
    return np.stack([known[k] for k in keys]).astype(np.float64)
