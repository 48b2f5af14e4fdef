"""Human 3D localization from 2D keypoints and auxiliary depth (paper 001, sections 3.1.1, 3.4,
Figure 6B): the MonoLoco-like baseline and the keypoint-token transformer refinement.

Distances are Euclidean ranges from the camera centre in metres (the LiDAR ground truth
of section 3.2 is a range); keypoint depths from the depth map are z values and are
turned into ranges along their pixel rays before they enter the refinement.
"""

from __future__ import annotations

import numpy as np
import torch
from torch import nn

from perceptlab.metrics import linear_fit_stats, mae, max_ae
from perceptlab.warehouse.depth import CONFIDENCE_THRESHOLD, depth_to_range

DEPTH_NORM = 10.0  # m: token depths are divided by this to keep inputs near unit scale


def monoloco_inputs(keypoints: np.ndarray, boxes: np.ndarray, camera) -> np.ndarray:
    """MonoLoco inputs (N, 34): keypoints in normalised camera coordinates ``K^-1 [u, v, 1]``,
    centred on the box centre; keypoints at or below 20 % confidence are zeroed (section 4.1).

    keypoints (N, 17, >=3) px + confidence; boxes (N, 4) x0, y0, x1, y1 px.
    """
    kp = np.asarray(keypoints, float)
    b = np.asarray(boxes, float)
    if kp.ndim != 3 or kp.shape[1:2] != (17,) or kp.shape[2] < 3:
        raise ValueError(f"keypoints must be (N, 17, 3+), got {kp.shape}")
    if b.shape != (len(kp), 4):
        raise ValueError(f"boxes must be ({len(kp)}, 4), got {b.shape}")
    cu, cv = (b[:, 0] + b[:, 2]) / 2, (b[:, 1] + b[:, 3]) / 2
    x = (kp[..., 0] - cu[:, None]) / camera.fx
    y = (kp[..., 1] - cv[:, None]) / camera.fy
    ok = kp[..., 2] > CONFIDENCE_THRESHOLD
    out = np.stack([np.where(ok, x, 0.0), np.where(ok, y, 0.0)], -1)
    return out.reshape(len(kp), 34).astype(np.float32)


class _ResidualBlock(nn.Module):
    def __init__(self, width: int, dropout: float):
        super().__init__()
        self.body = nn.Sequential(
            nn.Linear(width, width),
            nn.BatchNorm1d(width),
            nn.ReLU(),
            nn.Dropout(dropout),
            nn.Linear(width, width),
            nn.BatchNorm1d(width),
            nn.ReLU(),
            nn.Dropout(dropout),
        )

    def forward(self, x):
        return x + self.body(x)


class MonoLocoBaseline(nn.Module):
    """MonoLoco-like MLP (Bertoni et al. 2019): 34 inputs, ``hidden`` units, ``n_blocks``
    residual blocks, two outputs per person: distance mu (m) and log spread log b.

    forward(x (N, 34)) -> (N, 2).
    """

    def __init__(self, hidden: int = 256, n_blocks: int = 3, dropout: float = 0.2):
        super().__init__()
        self.inp = nn.Sequential(
            nn.Linear(34, hidden), nn.BatchNorm1d(hidden), nn.ReLU(), nn.Dropout(dropout)
        )
        self.blocks = nn.Sequential(*[_ResidualBlock(hidden, dropout) for _ in range(n_blocks)])
        self.out = nn.Linear(hidden, 2)

    def forward(self, x):
        return self.out(self.blocks(self.inp(x)))


def laplacian_loss(pred: torch.Tensor, target: torch.Tensor) -> torch.Tensor:
    """MonoLoco's Laplacian loss on the relative error (Bertoni et al. 2019, Eq. 3):
    ``|1 - mu / d| / b + log b``, mean over the batch; pred (N, 2) = (mu, log b), target (N,)."""
    mu, log_b = pred[:, 0], pred[:, 1]
    return (torch.abs(1 - mu / target) * torch.exp(-log_b) + log_b).mean()


def refinement_tokens(
    keypoints: np.ndarray, boxes: np.ndarray, camera, d_mono: np.ndarray
) -> np.ndarray:
    """Keypoint tokens (N, 17, 3): x, y as in :func:`monoloco_inputs` and the keypoint's range
    (m / 10) from its validated depth, or the baseline distance ``d_mono`` (N,) where the
    depth is missing (section 3.4: "this prediction assists in substituting absent depth")."""
    kp = np.asarray(keypoints, float)
    xy = monoloco_inputs(kp, boxes, camera).reshape(len(kp), 17, 2)
    rng = np.stack([depth_to_range(camera, k[:, :2], k[:, 3]) for k in kp])
    has = (kp[..., 3] > 0) & (kp[..., 2] > CONFIDENCE_THRESHOLD)
    filled = np.where(has, rng, np.asarray(d_mono, float)[:, None])
    return np.concatenate([xy, filled[..., None] / DEPTH_NORM], -1).astype(np.float32)


class KeypointRefiner(nn.Module):
    """Transformer over the 17 keypoint tokens (x, y, depth) of one person -> refined
    distance (mu, log b), predicted as a correction of the mean token depth.

    ``attention="person"`` attends among the 17 tokens of each person, so a prediction
    never depends on the other samples of its batch. ``attention="batch"`` reproduces the
    behaviour of the paper's public code, whose encoder treats the batch axis as the
    sequence axis: each keypoint attends to the same keypoint of the other people in the
    batch, and a prediction changes with its batch.

    forward(tokens (N, 17, 3)) -> (N, 2).
    """

    def __init__(
        self,
        d_model: int = 64,
        n_heads: int = 4,
        n_layers: int = 2,
        dropout: float = 0.1,
        attention: str = "person",
    ):
        super().__init__()
        if attention not in ("person", "batch"):
            raise ValueError(f"attention must be 'person' or 'batch', got {attention!r}")
        self.attention = attention
        self.embed = nn.Linear(3, d_model)
        self.keypoint_id = nn.Parameter(torch.randn(17, d_model) * 0.02)
        layer = nn.TransformerEncoderLayer(d_model, n_heads, 2 * d_model, dropout, batch_first=True)
        self.encoder = nn.TransformerEncoder(layer, n_layers, enable_nested_tensor=False)
        self.head = nn.Sequential(nn.Linear(d_model, d_model), nn.ReLU(), nn.Linear(d_model, 2))

    def forward(self, tokens):
        h = self.embed(tokens) + self.keypoint_id
        if self.attention == "batch":
            h = self.encoder(h.transpose(0, 1)).transpose(0, 1)  # sequence axis = batch
        else:
            h = self.encoder(h)
        out = self.head(h.mean(1))
        base = tokens[..., 2].mean(1) * DEPTH_NORM
        return torch.stack([base + out[:, 0], out[:, 1]], 1)


def _loader(tensors, batch_size, shuffle, seed):
    ds = torch.utils.data.TensorDataset(*[torch.as_tensor(t) for t in tensors])
    g = torch.Generator().manual_seed(seed)
    return torch.utils.data.DataLoader(
        ds,
        batch_size=batch_size,
        shuffle=shuffle,
        generator=g,
        drop_last=shuffle and len(ds) > batch_size,
    )


def train_regressor(
    model: nn.Module,
    inputs: np.ndarray,
    target: np.ndarray,
    *,
    epochs: int,
    lr: float = 1e-3,
    batch_size: int = 32,
    seed: int = 0,
    checkpoint_dir=None,
    checkpoint_every: int = 10,
    progress: bool = False,
    desc: str = "train",
):
    """Fit a (mu, log b) regressor with the Laplacian loss via perceptlab.train.fit.

    ``checkpoint_every`` epochs: an epoch of these fits takes about 0.1 s on one core, and
    writing ``last.pt`` after each one took a third of a 60-epoch fit.
    """
    from perceptlab.train import fit

    torch.manual_seed(seed)
    loader = _loader([inputs, np.asarray(target, np.float32)], batch_size, True, seed)
    # foreach: one kernel per op over all parameters; the per-tensor loop dominated these
    # small MLP steps on a CPU
    opt = torch.optim.Adam(model.parameters(), lr=lr, foreach=True)
    sched = torch.optim.lr_scheduler.StepLR(opt, step_size=max(1, epochs // 3), gamma=0.5)

    def loss_fn(m, batch, device):
        x, y = (t.to(device) for t in batch)
        return laplacian_loss(m(x), y)

    return fit(
        model,
        loader,
        loss_fn=loss_fn,
        optimizer=opt,
        scheduler=sched,
        epochs=epochs,
        seed=seed,
        checkpoint_dir=checkpoint_dir,
        checkpoint_every=checkpoint_every,
        progress=progress,
        desc=desc,
    ).model


@torch.no_grad()
def predict(model: nn.Module, inputs: np.ndarray, batch_size: int = 256) -> np.ndarray:
    """Distances mu (N,) of a (mu, log b) model in eval mode."""
    model.eval()
    x = torch.as_tensor(inputs)
    return torch.cat(
        [model(x[i : i + batch_size])[:, 0] for i in range(0, len(x), batch_size)]
    ).numpy()


def localization_metrics(d_gt, d_pred, split_m: float = 3.0) -> dict:
    """Table 1 and Figure 8 numbers: mAE / maxAE (Eqs. 1, 2) for all distances, 0-3 m and
    beyond 3 m, and the slope, offset and R^2 of predicted against true distance."""
    d_gt, d_pred = np.asarray(d_gt, float), np.asarray(d_pred, float)
    near = d_gt <= split_m
    out = {"mae": mae(d_gt, d_pred), "max_ae": max_ae(d_gt, d_pred)}
    for name, sel in (("0_3m", near), ("3m_plus", ~near)):
        ok = sel.any()
        out[f"mae_{name}"] = mae(d_gt[sel], d_pred[sel]) if ok else float("nan")
        out[f"max_ae_{name}"] = max_ae(d_gt[sel], d_pred[sel]) if ok else float("nan")
    fit_ = linear_fit_stats(d_gt, d_pred)
    out.update(r2=fit_["r2"], slope=fit_["slope"], offset=fit_["offset"])
    out["n"] = int(len(d_gt))
    return out


def person_points(
    keypoints: np.ndarray, boxes: np.ndarray, distance: np.ndarray, camera
) -> np.ndarray:
    """Camera-frame 3D points (N, 3) m of each person (section 3.4).

    The person's image position is the mean of its confident keypoints (the box centre
    when none); the (refined) distance is laid along that pixel's ray.
    """
    kp = np.asarray(keypoints, float)
    b = np.asarray(boxes, float)
    ok = kp[..., 2] > CONFIDENCE_THRESHOLD
    n = np.maximum(ok.sum(1), 1)
    u = np.where(ok.any(1), (kp[..., 0] * ok).sum(1) / n, (b[:, 0] + b[:, 2]) / 2)
    v = np.where(ok.any(1), (kp[..., 1] * ok).sum(1) / n, (b[:, 1] + b[:, 3]) / 2)
    ray = np.stack([(u - camera.cx) / camera.fx, (v - camera.cy) / camera.fy, np.ones_like(u)], 1)
    return ray / np.linalg.norm(ray, axis=1, keepdims=True) * np.asarray(distance, float)[:, None]


def top_down_location(keypoints, boxes, distance, camera) -> np.ndarray:
    """Camera-frame ground position (N, 2) = (x right, z forward) m of each person."""
    p = person_points(keypoints, boxes, distance, camera)
    return np.stack([p[:, 0], p[:, 2]], 1)


COCO_FLIP = (0, 2, 1, 4, 3, 6, 5, 8, 7, 10, 9, 12, 11, 14, 13, 16, 15)


def mirror(keypoints: np.ndarray, boxes: np.ndarray, camera) -> tuple[np.ndarray, np.ndarray]:
    """Left-right mirror about the principal point (training augmentation; the distance
    is unchanged): u -> 2 cx - u, left and right keypoints swapped."""
    kp = np.asarray(keypoints, float)[:, COCO_FLIP].copy()
    kp[..., 0] = 2 * camera.cx - kp[..., 0]
    b = np.asarray(boxes, float)
    b = np.stack([2 * camera.cx - b[:, 2], b[:, 1], 2 * camera.cx - b[:, 0], b[:, 3]], 1)
    return kp, b


def errors_by_range(d_gt, preds: dict, n_depth, edges=(0.0, 3.0, 6.0, 9.0, np.inf)) -> list:
    """mAE per true-distance bin (a finer cut of Table 1): one row per bin ``(lo, hi]`` with
    ``n``, ``with_depth`` (share of detections with at least one validated depth point,
    from ``n_depth`` (N,)) and ``mae_<name>`` for every prediction in ``preds``
    (name -> (N,)). Empty bins are left out."""
    d_gt, n_depth = np.asarray(d_gt, float), np.asarray(n_depth)
    rows = []
    for lo, hi in zip(edges[:-1], edges[1:]):
        sel = (d_gt > lo) & (d_gt <= hi)
        if not sel.any():
            continue
        row = {"lo": float(lo), "hi": float(hi), "n": int(sel.sum()),
               "with_depth": float((n_depth[sel] > 0).mean())}  # fmt: skip
        for name, p in preds.items():
            row[f"mae_{name}"] = mae(d_gt[sel], np.asarray(p, float)[sel])
        rows.append(row)
    return rows


def group_folds(groups, k: int, seed: int = 0) -> list[np.ndarray]:
    """k folds of sample indices that never split a group (e.g. one frame's detections and
    their mirrored copies): the distinct groups are shuffled with ``seed`` and dealt round
    robin. groups (N,) hashable labels -> k arrays of indices, disjoint, covering 0..N-1."""
    groups = np.asarray(groups)
    labels = np.unique(groups)
    if not isinstance(k, int | np.integer) or k < 2:
        raise ValueError(f"k must be an integer >= 2, got {k!r}")
    if len(labels) < k:
        raise ValueError(f"k={k} folds need at least {k} groups, got {len(labels)}")
    order = np.random.default_rng(seed).permutation(len(labels))
    fold_of = {labels[j]: i % k for i, j in enumerate(order)}
    which = np.array([fold_of[g] for g in groups])
    return [np.flatnonzero(which == f) for f in range(k)]


def out_of_fold(fit_predict, folds: list[np.ndarray], n: int) -> np.ndarray:
    """Predictions (n,) where sample i's value comes from a model that never saw it.

    ``fit_predict(train_idx, held_idx) -> (len(held_idx),)`` trains on ``train_idx`` and
    predicts ``held_idx``; it is called once per fold. Stacking (Wolpert 1992) uses such
    predictions to train a second stage on inputs as noisy as those it meets at test time.
    """
    out = np.full(n, np.nan)
    every = np.arange(n)
    for held in folds:
        out[held] = fit_predict(np.setdiff1d(every, held), held)
    if np.isnan(out).any():
        raise ValueError("out_of_fold: the folds do not cover every sample")
    return out
