"""VGG19 fc7 features (paper 004, section 2.1), cached on disk.

fc7 is the 4096-value output of the second fully connected layer after its ReLU:
torchvision ``vgg19`` ``features`` -> ``avgpool`` -> flatten -> ``classifier[:5]``
(fc6, ReLU, dropout, fc7, ReLU) in eval mode, on ImageNet-normalised RGB resized to
``size`` x ``size`` (224 in the paper). ImageNet weights are used only when found in the
local torch hub cache (``torch.hub.get_dir()/checkpoints/vgg19-*.pth``); nothing is
downloaded. Random weights are a stand-in that the caller has to allow explicitly.
"""

from __future__ import annotations

import hashlib
from pathlib import Path

import cv2
import numpy as np
import torch
import torchvision

from perceptlab.io import CACHE_READ_ERRORS, DataError, discard_cache, save_with

IMAGENET_MEAN = (0.485, 0.456, 0.406)
IMAGENET_STD = (0.229, 0.224, 0.225)


def find_vgg19_weights(hub_dir=None) -> Path | None:
    """Path of a cached torchvision VGG19 ImageNet checkpoint, or None."""
    root = Path(hub_dir) if hub_dir is not None else Path(torch.hub.get_dir())
    found = sorted((root / "checkpoints").glob("vgg19-*.pth"))
    return found[0] if found else None


class VGG19FC7(torch.nn.Module):
    """VGG19 truncated at fc7: (B, 3, H, W) normalised images -> (B, 4096) features."""

    def __init__(self, weights_path=None, seed: int = 0):
        super().__init__()
        if weights_path is None:
            torch.manual_seed(seed)  # random weights: the same seed gives the same network
            net = torchvision.models.vgg19(weights=None)
        else:  # built on the meta device: no time spent on a random init that is overwritten
            with torch.device("meta"):
                net = torchvision.models.vgg19(weights=None)
            load_weights(net, weights_path)
        self.features, self.avgpool = net.features, net.avgpool
        self.fc7 = net.classifier[:5]
        self.eval()

    def forward(self, x: torch.Tensor) -> torch.Tensor:
        return self.fc7(torch.flatten(self.avgpool(self.features(x)), 1))


def load_weights(net: torch.nn.Module, weights_path) -> None:
    """Load a checkpoint into ``net`` strictly (every key, every shape), naming the file.

    Reads through :func:`perceptlab.train._load` (the reader ``train.fit`` resumes with, so a
    truncated or foreign file names itself); a missing, unexpected or misshapen key raises
    :class:`perceptlab.io.DataError` listing the first few.
    """
    from perceptlab.train import _load

    state = _load(Path(weights_path))
    if isinstance(state, dict) and "model" in state and isinstance(state["model"], dict):
        state = state["model"]  # a train.fit checkpoint
    try:
        net.load_state_dict(state, strict=True, assign=True)
    except RuntimeError as exc:
        first = " ".join(str(exc).split())[:300]
        raise DataError(
            weights_path, None, f"checkpoint does not match {type(net).__name__}: {first}"
        ) from exc


def weights_id(weights_path, seed: int) -> str:
    """A label for the weights: the checkpoint name, or ``random(seed=...)``."""
    return Path(weights_path).name if weights_path is not None else f"random(seed={seed})"


def load_images(paths, size: int) -> torch.Tensor:
    """Read RGB images, resize to ``size`` x ``size`` (area), normalise: (N, 3, size, size)."""
    out = np.empty((len(paths), size, size, 3), np.float32)
    for i, p in enumerate(paths):
        bgr = cv2.imread(str(p), cv2.IMREAD_COLOR)
        if bgr is None:
            raise FileNotFoundError(f"{p}: cannot read image")
        if bgr.shape[:2] != (size, size):
            bgr = cv2.resize(bgr, (size, size), interpolation=cv2.INTER_AREA)
        out[i] = bgr[..., ::-1] / 255.0
    out = (out - np.array(IMAGENET_MEAN, np.float32)) / np.array(IMAGENET_STD, np.float32)
    return torch.from_numpy(out.transpose(0, 3, 1, 2).copy())


def _read_cached(file, n: int) -> np.ndarray | None:
    """The cached (n, 4096) features in ``file``, or None to compute them; a file that cannot
    be read, or holds another shape or non-finite values, is deleted with a warning."""
    if file is None or not file.exists():
        return None
    try:
        feats = np.load(file, allow_pickle=False)
        if feats.shape != (n, 4096):
            raise ValueError(f"shape {feats.shape}, expected {(n, 4096)}")
        if not np.all(np.isfinite(feats)):
            raise ValueError("non-finite features")
    except CACHE_READ_ERRORS as exc:
        discard_cache(file, exc)
        return None
    return feats


def cache_key(paths, weights: str, size: int) -> str:
    """SHA-256 over the image list (names and contents), the weights label and the size.

    A name is the path's last three parts (``vgaImgs/01_02/01_02_00000007.png``), so the
    same images under another data folder share the cache.
    """
    h = hashlib.sha256(f"{weights}|{size}".encode())
    for p in paths:
        h.update("/".join(Path(p).parts[-3:]).encode())
        h.update(hashlib.sha256(Path(p).read_bytes()).digest())
    return h.hexdigest()[:20]


def extract_fc7(
    paths,
    *,
    size: int = 224,
    weights_path=None,
    seed: int = 0,
    batch_size: int = 16,
    cache_dir=None,
    progress: bool = False,
) -> tuple[np.ndarray, dict]:
    """fc7 features (N, 4096) float32 of the images at ``paths``, and an info dict.

    With ``cache_dir`` the result is stored as ``vgg19_fc7_<key>.npy`` where the key hashes
    the image list, the weights and ``size`` (:func:`cache_key`); a second call with the
    same inputs reads it back instead of running the network. info: ``weights``, ``size``,
    ``cached`` (bool), ``key``.
    """
    ((feats, info),) = extract_fc7_lists(
        [paths],
        size=size,
        weights_path=weights_path,
        seed=seed,
        batch_size=batch_size,
        cache_dir=cache_dir,
        progress=progress,
    )
    return feats, info


def extract_fc7_lists(
    lists,
    *,
    size: int = 224,
    weights_path=None,
    seed: int = 0,
    batch_size: int = 16,
    cache_dir=None,
    progress: bool = False,
) -> list:
    """:func:`extract_fc7` for several image lists: ``[(feats, info), ...]`` in order.

    Each list has its own cache file; the network (143 M parameters, seconds to build) is
    built once, and only if some list is not in the cache.
    """
    from tqdm.auto import tqdm

    wid = weights_id(weights_path, seed)
    out, todo = [], []
    for paths in lists:
        paths = [Path(p) for p in paths]
        key = cache_key(paths, wid, size)
        info = {"weights": wid, "size": size, "key": key, "cached": False}
        file = Path(cache_dir) / f"vgg19_fc7_{key}.npy" if cache_dir is not None else None
        feats = _read_cached(file, len(paths))
        if feats is not None:
            info["cached"] = True
        else:
            todo.append((len(out), paths, file))
        out.append([feats, info])
    if todo:
        net = VGG19FC7(weights_path, seed)
        bar = tqdm(total=sum(len(p) for _, p, _ in todo), desc="VGG19 fc7", disable=not progress)
        for j, paths, file in todo:
            feats = np.empty((len(paths), 4096), np.float32)
            with torch.inference_mode():
                for i in range(0, len(paths), batch_size):
                    feats[i : i + batch_size] = net(
                        load_images(paths[i : i + batch_size], size)
                    ).numpy()
                    bar.update(len(paths[i : i + batch_size]))
            if file is not None:
                save_with(file, lambda p, f=feats: np.save(p, f))
            out[j][0] = feats
        bar.close()
    return [tuple(o) for o in out]
