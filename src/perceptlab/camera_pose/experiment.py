"""Section 3 of paper 004: training sets 1-3, training, and the scores.

Targets are the 7 pose parameters [w, p, q, r, X, Y, Z]: the w-first quaternion (sign made
canonical, w >= 0) and the camera centre (metres), standardised with the mean and std of
the training split. The paper's score is Eq. 1's RMSE of the 4 rotation and of the 3
translation parameters, averaged (:func:`perceptlab.metrics.pose_rmse_eq1`), here on the
standardised targets of the combined training set of the set being scored, so every model
of a set is scored in the same units. Physical errors are the camera-centre distance (m)
and 2 arccos|<q, q_hat>| (degrees) of the normalised predicted quaternion.
"""

from __future__ import annotations

import hashlib
import json
from contextlib import contextmanager
from pathlib import Path

import numpy as np
import torch

from perceptlab.geometry import quat_canonical
from perceptlab.metrics import pose_rmse_eq1, rotation_error_deg, translation_error
from perceptlab.train import fit

DOMAINS = ("indoor", "outdoor")
SET_RATIOS = {"set1": (1, 1), "set2": (3, 1), "set3": (1, 3)}  # indoor : outdoor (section 3.1)
PAPER_TRAIN, PAPER_TEST_PER_DOMAIN = 2000, 578
PAPER_TABLE1 = {  # minimum average RMSE of the combined-domain single model, Table 1
    "set1": {
        "tanh+linear/4": 0.616,
        "tanh+linear/2": 0.655,
        "tanh+relu+linear/4": 0.474,
        "tanh+relu+linear/2": 0.602,
    },
    "set2": {
        "tanh+linear/4": 0.675,
        "tanh+linear/2": 0.548,
        "tanh+relu+linear/4": 0.551,
        "tanh+relu+linear/2": 0.697,
    },
    "set3": {
        "tanh+linear/4": 0.620,
        "tanh+linear/2": 0.684,
        "tanh+relu+linear/4": 0.495,
        "tanh+relu+linear/2": 0.548,
    },
}
PAPER_TABLE2 = {  # Table 2: combined-domain single model, ensemble Method A, Method B
    "set1": (0.474, 0.495, 0.131),
    "set2": (0.548, 0.391, 0.137),
    "set3": (0.495, 0.686, 0.112),
}
PAPER_REFERENCE_33 = 2.501  # Table 2, [33], set 1


def pose_targets(split) -> np.ndarray:
    """(N, 7) = [quaternion w-first canonical, camera centre XYZ] of a CambridgeSplit."""
    return np.concatenate([quat_canonical(split.wpqr), split.xyz], axis=1).astype(np.float64)


def set_counts(n_train: int, ratio: tuple[int, int]) -> tuple[int, int]:
    """Indoor and outdoor training counts for ``n_train`` images at ``ratio`` (e.g. 3:1)."""
    n_in = round(n_train * ratio[0] / sum(ratio))
    return n_in, n_train - n_in


def make_sets(n_indoor: int, n_outdoor: int, n_train: int, rng: np.random.Generator) -> dict:
    """Training indices of Sets 1-3 into the indoor and outdoor training pools.

    Each domain's pool is shuffled once and every set takes a prefix, so the sets are
    nested (Set 1's indoor images are among Set 2's): they differ only in the ratio.
    """
    perm = {"indoor": rng.permutation(n_indoor), "outdoor": rng.permutation(n_outdoor)}
    out = {}
    for name, ratio in SET_RATIOS.items():
        k_in, k_out = set_counts(n_train, ratio)
        if k_in > n_indoor or k_out > n_outdoor:
            raise ValueError(
                f"{name} needs {k_in} indoor and {k_out} outdoor training images, "
                f"the pools hold {n_indoor} and {n_outdoor}; lower 'scale'"
            )
        out[name] = {
            "indoor": np.sort(perm["indoor"][:k_in]),
            "outdoor": np.sort(perm["outdoor"][:k_out]),
        }
    return out


def split_validation(domains: np.ndarray, frac: float, rng: np.random.Generator):
    """Boolean mask of a validation part, ``frac`` of each domain (at least 1 image each)."""
    val = np.zeros(len(domains), bool)
    for d in np.unique(domains):
        idx = np.flatnonzero(domains == d)
        val[rng.choice(idx, size=max(1, round(frac * len(idx))), replace=False)] = True
    return val


class TargetScaler:
    """Column-wise standardisation fitted on training targets (std 0 -> 1)."""

    def fit(self, y) -> TargetScaler:
        y = np.asarray(y, np.float64)
        self.mean_, std = y.mean(0), y.std(0)
        self.std_ = np.where(std > 1e-12, std, 1.0)
        return self

    def transform(self, y) -> np.ndarray:
        return ((np.asarray(y, np.float64) - self.mean_) / self.std_).astype(np.float32)

    def inverse(self, z) -> np.ndarray:
        return np.asarray(z, np.float64) * self.std_ + self.mean_


def make_optimizer(name: str, params, lr: float | None = None):
    """Adam (lr 1e-3) or Adadelta (lr 1.0), the paper's two optimisers."""
    if name == "adam":
        return torch.optim.Adam(params, lr=lr or 1e-3)
    if name == "adadelta":
        return torch.optim.Adadelta(params, lr=lr or 1.0)
    raise ValueError(f"optimizer must be 'adam' or 'adadelta', got {name!r}")


def _pose_loss(model, batch, device):
    x, y = (b.to(device) for b in batch)
    out = model(x)
    lr = torch.mean((out[:, :4] - y[:, :4]) ** 2)
    lt = torch.mean((out[:, 4:] - y[:, 4:]) ** 2)
    return lr + lt, {"rot_mse": float(lr.detach()), "trans_mse": float(lt.detach())}


def predict(model, X, batch: int = 1024) -> np.ndarray:
    model.eval()
    with torch.no_grad():
        return np.concatenate(
            [model(torch.as_tensor(X[i : i + batch])).numpy() for i in range(0, len(X), batch)]
        )


def train_regressor(
    model,
    X,
    y,
    X_val,
    y_val,
    *,
    epochs: int,
    batch_size: int,
    optimizer: str,
    seed: int = 0,
    lr=None,
    checkpoint_dir=None,
    progress: bool = False,
    desc: str = "train",
):
    """Fit ``model`` on (X, y) with the MSE of rotation plus that of translation.

    The epoch kept is the one with the lowest validation Eq. 1 average RMSE. Returns the
    FitResult of :func:`perceptlab.train.fit` (its ``model`` holds the kept weights).
    """
    X, y = torch.as_tensor(X, dtype=torch.float32), torch.as_tensor(y, dtype=torch.float32)
    gen = torch.Generator().manual_seed(seed)
    loader = torch.utils.data.DataLoader(
        torch.utils.data.TensorDataset(X, y), batch_size=batch_size, shuffle=True, generator=gen
    )
    Xv, yv = np.asarray(X_val, np.float32), np.asarray(y_val)

    def evaluate(m, _loader, _device):
        p = predict(m, Xv)
        return {"val_rmse": pose_rmse_eq1(yv[:, :4], p[:, :4], yv[:, 4:], p[:, 4:])["average_rmse"]}

    return fit(
        model,
        loader,
        loss_fn=_pose_loss,
        optimizer=make_optimizer(optimizer, model.parameters(), lr),
        epochs=epochs,
        evaluate=evaluate,
        select=("val_rmse", "min"),
        checkpoint_dir=checkpoint_dir,
        seed=seed,
        progress=progress,
        desc=desc,
    )


def physical_errors(y, y_hat) -> tuple[np.ndarray, np.ndarray]:
    """Per image: camera-centre error (m) and rotation error (deg) from (N, 7) poses."""
    q_hat = y_hat[:, :4] / np.maximum(np.linalg.norm(y_hat[:, :4], axis=1, keepdims=True), 1e-12)
    return translation_error(y[:, 4:], y_hat[:, 4:]), rotation_error_deg(y[:, :4], q_hat)


def physical_rmse(y, y_hat) -> dict:
    """Eq. 1 in physical units: RMSE of the 4 quaternion components as predicted (unitless),
    of the 3 camera-centre coordinates (metres), and their mean (mixed units: a summary)."""
    eq1 = pose_rmse_eq1(y[:, :4], y_hat[:, :4], y[:, 4:], y_hat[:, 4:])
    return {
        "rotation_rmse": eq1["rotation_rmse"],
        "translation_rmse_m": eq1["translation_rmse"],
        "average_rmse": eq1["average_rmse"],
    }


def score(y_std, y_hat_std, y, y_hat, domains, locations) -> dict:
    """Eq. 1 on standardised targets (the paper's score) and in physical units (``physical``,
    overall and per domain), and median errors per domain and per location."""
    eq1 = pose_rmse_eq1(y_std[:, :4], y_hat_std[:, :4], y_std[:, 4:], y_hat_std[:, 4:])
    terr, rerr = physical_errors(y, y_hat)
    out = {
        "rmse": eq1["average_rmse"],
        "rotation_rmse": eq1["rotation_rmse"],
        "translation_rmse": eq1["translation_rmse"],
        "physical": physical_rmse(y, y_hat),
        "domains": {},
        "locations": {},
    }
    for key, labels in (("domains", np.asarray(domains)), ("locations", np.asarray(locations))):
        for lab in dict.fromkeys(labels.tolist()):
            m = labels == lab
            out[key][lab] = {
                "median_translation_error_m": float(np.median(terr[m])),
                "median_rotation_error_deg": float(np.median(rerr[m])),
                "n": int(m.sum()),
            }
            if key == "domains":
                out[key][lab]["physical"] = physical_rmse(y[m], y_hat[m])
    out["errors"] = {"translation_m": terr, "rotation_deg": rerr}
    return out


def config_tag(**cfg) -> str:
    """A short stable hash of a configuration, used in checkpoint folder names."""
    return hashlib.sha256(json.dumps(cfg, sort_keys=True, default=str).encode()).hexdigest()[:12]


def config_name(cfg: dict) -> str:
    """'tanh+relu+linear/4' style label (activation / number of dense layers)."""
    return f"{cfg.get('activation')}/{cfg.get('n_dense')}"


def ckpt(root, *parts) -> Path | None:
    return None if root is None else Path(root).joinpath(*parts)


@contextmanager
def torch_threads(n: int | None):
    """Run a block with ``n`` torch threads (None: unchanged), then restore the old count.

    The pose CNNs are so small that on a busy 2-core machine a second thread costs far
    more in contention than it gains (10-20x slower steps measured), so training uses 1.
    """
    old = torch.get_num_threads()
    if n is not None:
        torch.set_num_threads(n)
    try:
        yield
    finally:
        torch.set_num_threads(old)
