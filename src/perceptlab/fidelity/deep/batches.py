"""Batches, manoeuvres and flow augmentation for the deep models of paper 003.

* :class:`TensorBatches`: an endless-friendly, resumable batch source over in-memory
  arrays (a DataLoader of single samples is far slower for 64x48 inputs). Its shuffling
  uses its own ``torch.Generator`` (attribute ``generator``), which
  :func:`perceptlab.train.fit` saves and restores, so interrupted runs resume exactly.
* :func:`manoeuvre_labels`: steady / turning / accelerating per image from the IMU.
* Manoeuvre-aware batching (the paper's future work, section 4): with ``groups`` every
  batch draws the same number of samples from each manoeuvre, so the rare manoeuvres
  that move the error rate (turns, accelerations) are not swamped by steady flight.
* :func:`augment_flow`: mirror flips (with the matching sign change of the flow
  component), a random gain and additive noise: the regularisation option of the issue.
"""

from __future__ import annotations

import numpy as np
import torch

__all__ = ["TensorBatches", "manoeuvre_labels", "MANOEUVRES", "augment_flow"]

MANOEUVRES = ("steady", "turning", "accelerating")


class TensorBatches:
    """Mini-batches ``(x[idx], y[idx])`` of in-memory tensors.

    x (N, ...) and y (N, ...) tensors; ``batch_size`` <= N (a larger one is cut to N).
    Without ``groups``: one pass is a random permutation cut into ``len(self)`` full
    batches. With ``groups`` (N,) int labels: each batch has ``batch_size // G`` samples of
    each of the G groups present (drawn without replacement inside a pass of that group,
    recycled when a group runs out), and a pass has ``N // batch_size`` batches.
    """

    def __init__(
        self, x: torch.Tensor, y: torch.Tensor, batch_size: int, *, seed: int = 0, groups=None
    ):
        if len(x) != len(y) or len(x) == 0:
            raise ValueError(f"x and y need the same non-zero length, got {len(x)}, {len(y)}")
        if batch_size < 1:
            raise ValueError(f"parameter 'batch_size' must be >= 1, got {batch_size}")
        self.x, self.y = x, y
        self.batch_size = min(int(batch_size), len(x))
        self.generator = torch.Generator().manual_seed(int(seed))
        self.groups = None
        if groups is not None:
            g = np.asarray(groups)
            if g.shape != (len(x),):
                raise ValueError(f"groups must be ({len(x)},), got {g.shape}")
            self.groups = [torch.from_numpy(np.flatnonzero(g == k)) for k in np.unique(g)]
            if self.batch_size < len(self.groups):
                raise ValueError(f"batch_size {self.batch_size} < {len(self.groups)} groups")

    def __len__(self) -> int:
        return max(1, len(self.x) // self.batch_size)

    def _indices(self):
        if self.groups is None:
            perm = torch.randperm(len(self.x), generator=self.generator)
            for b in range(len(self)):
                yield perm[b * self.batch_size : (b + 1) * self.batch_size]
            return
        per = self.batch_size // len(self.groups)
        orders = [m[torch.randperm(len(m), generator=self.generator)] for m in self.groups]
        pos = [0] * len(orders)
        for _ in range(len(self)):
            parts = []
            for k, members in enumerate(self.groups):
                if pos[k] + per > len(orders[k]):  # group exhausted: reshuffle it
                    orders[k] = members[torch.randperm(len(members), generator=self.generator)]
                    pos[k] = 0
                take = orders[k][pos[k] : pos[k] + per]
                parts.append(
                    take
                    if len(take) == per
                    else members[torch.randint(len(members), (per,), generator=self.generator)]
                )
                pos[k] += per
            yield torch.cat(parts)

    def __iter__(self):
        for idx in self._indices():
            yield self.x[idx], self.y[idx]


def manoeuvre_labels(gyro, accel, quantile: float = 2 / 3, reference=None) -> np.ndarray:
    """Manoeuvre per image from the IMU: 0 steady, 1 turning, 2 accelerating (section 4).

    gyro (N, 3) rad/s and accel (N, 3) m/s^2 per image (e.g. the mean of the IMU messages
    between two frames). "Turning" is a rotation rate ``||gyro||`` above its ``quantile``;
    "accelerating" (if not turning) is a specific-force change ``||accel - median||``
    above its ``quantile``. The thresholds come from ``reference`` = (gyro, accel) of the
    training split when given, so validation is labelled by training thresholds.
    """
    gyro, accel = np.asarray(gyro, float), np.asarray(accel, float)
    if gyro.ndim != 2 or gyro.shape[1] != 3 or accel.shape != gyro.shape:
        raise ValueError(f"gyro and accel must both be (N, 3), got {gyro.shape}, {accel.shape}")
    rg, ra = (gyro, accel) if reference is None else map(np.asarray, reference)
    centre = np.median(ra, axis=0)
    t_rot = np.quantile(np.linalg.norm(rg, axis=1), quantile)
    t_acc = np.quantile(np.linalg.norm(ra - centre, axis=1), quantile)
    rot, acc = np.linalg.norm(gyro, axis=1), np.linalg.norm(accel - centre, axis=1)
    labels = np.zeros(len(gyro), np.int64)
    labels[acc > t_acc] = 2
    labels[rot > t_rot] = 1
    return labels


def augment_flow(
    x: torch.Tensor,
    generator: torch.Generator | None = None,
    *,
    flow: bool = True,
    gain: tuple[float, float] = (0.8, 1.25),
    noise: float = 0.05,
) -> torch.Tensor:
    """Random flips, gain and noise for a batch (B, 2, h, w) of flows (or image pairs).

    A left-right mirror of the scene mirrors the flow field and negates its horizontal
    component (channel 0); an up-down mirror negates channel 1. For image pairs
    (``flow=False``) only the pixels move. ``noise`` is the Gaussian standard deviation
    relative to the batch's standard deviation. Uses the torch global RNG when
    ``generator`` is None (which :func:`perceptlab.train.fit` checkpoints).
    """
    B = x.shape[0]
    out = x.clone()
    for dim, ch in ((3, 0), (2, 1)):
        m = torch.rand(B, generator=generator) < 0.5
        if m.any():
            flipped = out[m].flip(dim)
            if flow:
                flipped[:, ch] = -flipped[:, ch]
            out[m] = flipped
    g = torch.empty(B, 1, 1, 1).uniform_(*gain, generator=generator)
    out = out * g
    if noise > 0:
        out = out + noise * out.std() * torch.randn(out.shape, generator=generator)
    return out
