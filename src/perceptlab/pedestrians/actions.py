"""Action recognition with ST-GCN: skeleton normalisation, tensors, training, inference.

Paper 002, sections 4.3 and 5.2. A pedestrian's keypoints (T, 18, 3) become an ST-GCN
sample (3, T, 18): x and y centred on the mean neck position of the clip and divided by
the median torso length (neck to mid-hip) in pixels, so a sample says how the body moves
in body lengths, whatever the camera distance; confidence stays the third channel; a
missing joint is (0, 0, 0), as ST-GCN's OpenPose input has it.
"""

from __future__ import annotations

from collections.abc import Sequence

import numpy as np
import torch
from torch import nn

from perceptlab.metrics import accuracy
from perceptlab.train import fit

NECK, RHIP, LHIP = 1, 8, 11


def torso_length_px(kp: np.ndarray) -> np.ndarray:
    """Neck to mid-hip length (...,) in pixels of keypoints (..., 18, 3); NaN if the neck
    or both hips are missing (one hip alone stands in for the mid-hip)."""
    neck, rh, lh = kp[..., NECK, :], kp[..., RHIP, :], kp[..., LHIP, :]
    w = np.stack([rh[..., 2] > 0, lh[..., 2] > 0], -1).astype(float)
    with np.errstate(invalid="ignore", divide="ignore"):
        hip = (rh[..., :2] * w[..., :1] + lh[..., :2] * w[..., 1:]) / w.sum(-1, keepdims=True)
    d = np.linalg.norm(neck[..., :2] - hip, axis=-1)
    return np.where(neck[..., 2] > 0, d, np.nan)


def normalize_skeleton(kp: np.ndarray) -> np.ndarray:
    """One pedestrian's keypoints (T, 18, 3) -> ST-GCN sample (3, T, 18), float32.

    An all-missing track gives zeros.
    """
    kp = np.asarray(kp, float)
    if kp.ndim != 3 or kp.shape[1:] != (18, 3):
        raise ValueError(f"keypoints must be (T, 18, 3), got {kp.shape}")
    seen = kp[..., 2] > 0
    out = np.zeros((3, kp.shape[0], 18), np.float32)
    if not seen.any():
        return out
    necks = kp[seen[:, NECK], NECK, :2]
    centre = necks.mean(0) if len(necks) else kp[seen][:, :2].mean(0)
    torso = torso_length_px(kp)
    if np.isfinite(torso).any():
        scale = float(np.nanmedian(torso))
    else:
        pts = kp[seen][:, :2]
        scale = float(np.ptp(pts[:, 1])) / 3.0
    scale = max(scale, 1.0)
    xy = (kp[..., :2] - centre) / scale
    out[0] = np.where(seen, xy[..., 0], 0.0)
    out[1] = np.where(seen, xy[..., 1], 0.0)
    out[2] = np.where(seen, kp[..., 2], 0.0)
    return out


def person_samples(tracks: np.ndarray) -> np.ndarray:
    """Pedestrian tracks (P, T, 18, 3) -> per-pedestrian batch (P, 3, T, 18, 1)."""
    return np.stack([normalize_skeleton(t) for t in tracks])[..., None]


def scene_sample(tracks: np.ndarray) -> np.ndarray:
    """Pedestrian tracks (P, T, 18, 3) -> one holistic sample (1, 3, T, 18, P): every
    pedestrian as one of ST-GCN's M bodies (the thesis's use, section 6)."""
    return np.moveaxis(person_samples(tracks)[..., 0], 0, -1)[None]


def clip_tensors(clips, actions: Sequence[str]) -> tuple[np.ndarray, np.ndarray]:
    """Single-person samples of every person in ``clips`` -> X (N, 3, T, 18, 1), y (N,)."""
    X, y = [], []
    for c in clips:
        tracks = np.moveaxis(c.keypoints, 1, 0)
        for track, act in zip(tracks, c.actions):
            if act is None:
                continue
            X.append(normalize_skeleton(track)[..., None])
            y.append(actions.index(act))
    if not X:
        raise ValueError("no labelled pedestrians in these clips")
    return np.stack(X), np.asarray(y, np.int64)


def _loader(X, y, batch_size: int, shuffle: bool, seed: int):
    ds = torch.utils.data.TensorDataset(torch.from_numpy(X), torch.from_numpy(y))
    g = torch.Generator().manual_seed(seed) if shuffle else None
    return torch.utils.data.DataLoader(ds, batch_size=batch_size, shuffle=shuffle, generator=g)


def _loss_fn(model, batch, device):
    x, y = batch[0].to(device), batch[1].to(device)
    logits = model(x)
    loss = nn.functional.cross_entropy(logits, y)
    return loss, {"train_accuracy": float((logits.argmax(1) == y).float().mean())}


def _evaluate(model, loader, device):
    losses, hits, n = 0.0, 0, 0
    for x, y in loader:
        logits = model(x.to(device))
        losses += float(nn.functional.cross_entropy(logits, y.to(device), reduction="sum"))
        hits += int((logits.argmax(1).cpu() == y).sum())
        n += len(y)
    return {"val_loss": losses / n, "val_accuracy": hits / n}


def train_action_model(
    model: nn.Module,
    train: tuple,
    val: tuple,
    *,
    epochs: int,
    lr: float = 0.05,
    batch_size: int = 16,
    weight_decay: float = 1e-4,
    optimizer: str = "sgd",
    grad_clip: float | None = 5.0,
    checkpoint_dir=None,
    seed: int = 0,
    device: str = "cpu",
    progress: bool = True,
    fast=None,
):
    """Train ST-GCN through :func:`perceptlab.train.fit` (checkpoint and resume come with
    it) with ``optimizer`` "sgd" (Nesterov momentum 0.9, as Yan et al.) or "adam"
    (AdamW, quicker to converge in a short run), a cosine schedule and gradient-norm
    clipping at ``grad_clip``; the epoch with the best validation accuracy is kept.
    ``train``/``val`` are (X, y) arrays; ``fast`` a :class:`perceptlab.accel.FastPath`
    (bf16 autocast of the forward pass where the CPU has it). -> FitResult."""
    torch.manual_seed(seed)
    if optimizer == "sgd":
        opt = torch.optim.SGD(
            model.parameters(), lr=lr, momentum=0.9, nesterov=True, weight_decay=weight_decay
        )
    elif optimizer == "adam":
        opt = torch.optim.AdamW(model.parameters(), lr=lr, weight_decay=weight_decay)
    else:
        raise ValueError(f"optimizer must be 'sgd' or 'adam', got {optimizer!r}")
    sched = torch.optim.lr_scheduler.CosineAnnealingLR(opt, T_max=max(epochs, 1))
    return fit(
        model,
        _loader(*train, batch_size, True, seed),
        loss_fn=_loss_fn,
        optimizer=opt,
        epochs=epochs,
        val_loader=_loader(*val, 64, False, seed),
        evaluate=_evaluate,
        scheduler=sched,
        select=("val_accuracy", "max"),
        grad_clip=grad_clip,
        checkpoint_dir=checkpoint_dir,
        seed=seed,
        device=device,
        progress=progress,
        desc="ST-GCN",
        fast=fast,
    )


@torch.no_grad()
def predict_proba(
    model: nn.Module, X: np.ndarray, batch_size: int = 64, device: str = "cpu"
) -> np.ndarray:
    """Softmax scores (N, classes) of samples X (N, 3, T, 18, M), in eval mode."""
    if any(m.training for m in model.modules()):  # eval() walks every module: 1 ms a call
        model.eval()
    out = [
        torch.softmax(
            model(torch.from_numpy(np.ascontiguousarray(X[i : i + batch_size])).to(device)), 1
        )
        .cpu()
        .numpy()
        for i in range(0, len(X), batch_size)
    ]
    return np.concatenate(out) if out else np.zeros((0, model.fc.out_features))


def scene_accuracies(model: nn.Module, scenes, actions: Sequence[str], device: str = "cpu") -> dict:
    """Per-pedestrian vs holistic accuracy over multi-person clips (section 6).

    Per-pedestrian: each skeleton is its own sample (a batch of P). Holistic: the P
    skeletons are one sample with M = P, so one label is given to every pedestrian.
    """
    y, per, hol = [], [], []
    for c in scenes:
        tracks = np.moveaxis(c.keypoints, 1, 0)
        keep = [i for i, a in enumerate(c.actions) if a is not None]
        if not keep:
            continue
        tracks = tracks[keep]
        y += [actions.index(c.actions[i]) for i in keep]
        per += list(predict_proba(model, person_samples(tracks), device=device).argmax(1))
        scene_label = int(predict_proba(model, scene_sample(tracks), device=device).argmax(1)[0])
        hol += [scene_label] * len(keep)
    if not y:
        raise ValueError("no labelled pedestrians in the scene clips")
    return {
        "per_pedestrian": accuracy(y, per),
        "holistic": accuracy(y, hol),
        "n_pedestrians": len(y),
        "y": np.asarray(y),
        "per_pedestrian_pred": np.asarray(per),
        "holistic_pred": np.asarray(hol),
    }
