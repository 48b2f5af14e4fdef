"""Pretrained weights: every ImageNet network the repository can start from, in one place.

Each entry names a torchvision weight enum (``VGG19_Weights.IMAGENET1K_V1``, ...). The
checkpoint file is looked up in the standard torch cache, ``torch.hub.get_dir()/checkpoints``
(``~/.cache/torch/hub/checkpoints`` unless ``TORCH_HOME`` says otherwise), under the file
name torchvision itself downloads it to, so a file fetched by any torchvision program is
found here too. Nothing in the library downloads: the one command that does is

    make weights            # = python -m perceptlab.weights

which fetches the missing files through the enums (torchvision checks each file's hash)
and prints their names and sizes. Offline it stops at once, naming the files to copy and
the folder to copy them into. A notebook asks :func:`status` which weights it will run
with and records the answer (``"imagenet"`` or ``"random"``, and why) in metrics.json.

Networks (``NAMES``): ``vgg19`` (notebook 03, paper 004's fc7 features) and the ImageNet
backbones of paper 000's reference code for notebook 04's ``real`` profile:
``mobilenet_v2``, ``resnet18``, ``resnet34``, ``resnet50``, ``resnext50``,
``efficientnet_b0``.
"""

from __future__ import annotations

import argparse
import socket
import sys
from dataclasses import dataclass
from pathlib import Path
from urllib.parse import urlparse

import torch
import torchvision

# name -> (torchvision builder, weight enum class, enum member, notebooks that use it)
_TABLE = {
    "vgg19": ("vgg19", "VGG19_Weights", "IMAGENET1K_V1", "03"),
    "mobilenet_v2": ("mobilenet_v2", "MobileNet_V2_Weights", "IMAGENET1K_V1", "04 (real)"),
    "resnet18": ("resnet18", "ResNet18_Weights", "IMAGENET1K_V1", "04 (real)"),
    "resnet34": ("resnet34", "ResNet34_Weights", "IMAGENET1K_V1", "04 (real)"),
    "resnet50": ("resnet50", "ResNet50_Weights", "IMAGENET1K_V1", "04 (real)"),
    "resnext50": ("resnext50_32x4d", "ResNeXt50_32X4D_Weights", "IMAGENET1K_V1", "04 (real)"),
    "efficientnet_b0": ("efficientnet_b0", "EfficientNet_B0_Weights", "IMAGENET1K_V1", "04 (real)"),
}
NAMES = tuple(_TABLE)
DOWNLOAD_HOST = "download.pytorch.org"


class MissingWeights(FileNotFoundError):
    """A pretrained checkpoint is not in the torch cache; the message says what to copy where."""


@dataclass(frozen=True)
class WeightStatus:
    """What a network will run with: ``kind`` is ``"imagenet"`` (file found) or
    ``"random"``; ``reason`` says why, ``path`` is the file (None when missing)."""

    name: str
    kind: str
    reason: str
    path: Path | None

    def describe(self) -> dict:
        """For metrics.json: name, kind, reason, file name."""
        return {
            "name": self.name,
            "kind": self.kind,
            "reason": self.reason,
            "file": self.path.name if self.path else None,
        }


def _check(name: str) -> tuple:
    if name not in _TABLE:
        raise ValueError(f"unknown pretrained network {name!r}; known: {list(NAMES)}")
    return _TABLE[name]


def enum(name: str):
    """The torchvision weight enum member of ``name`` (e.g. ``VGG19_Weights.IMAGENET1K_V1``)."""
    _, cls, member, _ = _check(name)
    return getattr(getattr(torchvision.models, cls), member)


def file_name(name: str) -> str:
    """The checkpoint's file name, as torchvision saves it (``vgg19-dcbb9e9d.pth``)."""
    return Path(urlparse(enum(name).url).path).name


def size_mb(name: str) -> float:
    """The checkpoint's size in MB as torchvision lists it (NaN if it does not say)."""
    return float(enum(name).meta.get("_file_size", float("nan")))


def cache_dir(hub_dir=None) -> Path:
    """The folder the checkpoints live in: ``<torch hub dir>/checkpoints``."""
    return (Path(hub_dir) if hub_dir is not None else Path(torch.hub.get_dir())) / "checkpoints"


def path(name: str, hub_dir=None) -> Path | None:
    """The cached checkpoint of ``name``, or None when it is not there."""
    p = cache_dir(hub_dir) / file_name(name)
    return p if p.is_file() else None


def status(name: str, hub_dir=None) -> WeightStatus:
    """``imagenet`` when the checkpoint is cached, else ``random`` with the reason."""
    p = path(name, hub_dir)
    if p is not None:
        return WeightStatus(name, "imagenet", f"{enum(name)} found at {p}", p)
    return WeightStatus(
        name,
        "random",
        f"{file_name(name)} is not in {cache_dir(hub_dir)} (run `make weights` on a machine "
        "with a network, or copy the file there)",
        None,
    )


def state_dict(name: str, hub_dir=None) -> dict:
    """The ImageNet state dict of ``name`` from the cache; MissingWeights if absent."""
    p = path(name, hub_dir)
    if p is None:
        raise MissingWeights(copy_instructions([name], hub_dir))
    return torch.load(p, map_location="cpu", weights_only=True)


def build(name: str, hub_dir=None, allow_random: bool = False):
    """(torchvision network with ImageNet weights, WeightStatus); with ``allow_random`` a
    missing file gives the randomly initialised network instead of MissingWeights."""
    builder = getattr(torchvision.models, _check(name)[0])
    st = status(name, hub_dir)
    if st.kind == "random" and not allow_random:
        raise MissingWeights(copy_instructions([name], hub_dir))
    net = builder(weights=None)
    if st.kind == "imagenet":
        net.load_state_dict(state_dict(name, hub_dir))
    return net, st


def copy_instructions(names, hub_dir=None) -> str:
    """The message that says which files to copy where (the offline answer)."""
    lines = [
        "pretrained weights missing; nothing downloads at run time. On a machine with a "
        "network run `make weights` (or fetch the URLs below), then copy these files into "
        f"{cache_dir(hub_dir)}/ on this machine:"
    ]
    for n in names:
        lines.append(f"  {file_name(n):44s} {size_mb(n):8.1f} MB  {enum(n).url}  ({n})")
    return "\n".join(lines)


def online(host: str = DOWNLOAD_HOST, timeout: float = 3.0) -> bool:
    """True when a TCP connection to ``host``:443 opens within ``timeout`` seconds."""
    try:
        with socket.create_connection((host, 443), timeout=timeout):
            return True
    except OSError:
        return False


def table(hub_dir=None) -> list[dict]:
    """One row per network: name, file, MB, used by, status."""
    return [
        {
            "name": n,
            "file": file_name(n),
            "MB": size_mb(n),
            "notebooks": _TABLE[n][3],
            "status": status(n, hub_dir).kind,
        }
        for n in NAMES
    ]


def fetch(names=NAMES, hub_dir=None, connected=None) -> list[Path]:
    """Download the missing checkpoints of ``names`` through torchvision's enums (hash
    checked) into the cache; offline, MissingWeights at once with the copy instructions.
    ``connected`` overrides the network probe (tests)."""
    missing = [n for n in names if path(n, hub_dir) is None]
    if not missing:
        return [path(n, hub_dir) for n in names]
    if not (online() if connected is None else connected):
        raise MissingWeights(
            f"no connection to {DOWNLOAD_HOST}.\n" + copy_instructions(missing, hub_dir)
        )
    if hub_dir is not None:
        torch.hub.set_dir(str(hub_dir))
    for n in missing:
        print(f"downloading {file_name(n)} ({size_mb(n):.1f} MB) for {n}", flush=True)
        enum(n).get_state_dict(progress=True, check_hash=True)
    return [path(n, hub_dir) for n in names]


def main(argv=None) -> int:
    """``python -m perceptlab.weights [--check] [names...]``: fetch (or list) the weights."""
    ap = argparse.ArgumentParser(prog="python -m perceptlab.weights", description=__doc__)
    ap.add_argument("names", nargs="*", default=list(NAMES), help=f"subset of {list(NAMES)}")
    ap.add_argument("--check", action="store_true", help="list what is cached, download nothing")
    args = ap.parse_args(argv)
    for n in args.names:
        _check(n)
    try:
        if not args.check:
            fetch(args.names)
    except MissingWeights as exc:
        print(exc, file=sys.stderr)
        return 2
    finally:
        print(f"torch cache: {cache_dir()}")
        for row in table():
            if row["name"] in args.names:
                print(f"  {row['name']:16s} {row['file']:44s} {row['MB']:8.1f} MB  {row['status']}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
