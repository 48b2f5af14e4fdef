"""Figures of notebook 03, in the style of paper 004's Figures 3-4, 6 and 7."""

from __future__ import annotations

import cv2
import matplotlib.pyplot as plt
import numpy as np

from perceptlab.camera_pose.paper import MODEL_NAMES, MODELS


def sample_images(domains: dict, per_row: int = 6, scenes=("Dome", "Map")):
    """Figures 3 and 4: a row of Dome images, then one row per Map location."""
    rows = []
    dome = domains["indoor"]["train"]
    rows.append((scenes[0], dome.paths()[:per_row]))
    mp = domains["outdoor"]["train"]
    locs = mp.locations()
    for loc in dict.fromkeys(locs):
        rows.append((loc, [p for p, lo in zip(mp.paths(), locs) if lo == loc][:per_row]))
    fig, axes = plt.subplots(
        len(rows), per_row, figsize=(1.6 * per_row, 1.7 * len(rows)), squeeze=False
    )
    for r, (label, paths) in enumerate(rows):
        for c in range(per_row):
            ax = axes[r, c]
            ax.axis("off")
            if c < len(paths):
                ax.imshow(cv2.imread(str(paths[c]))[..., ::-1])
            if c == 0:
                ax.set_title(label, fontsize=8, loc="left")
    fig.tight_layout()
    return fig


def energy_curve(lsa, label: str = ""):
    """Retained signal energy of LSA against the number of components."""
    e = lsa.energy()
    k = lsa.n_components
    rest = (e - e[0]) / max(1 - e[0], 1e-12)  # share of the energy left after component 1
    fig, ax = plt.subplots(figsize=(5.5, 3.4))
    n = np.arange(1, len(e) + 1)
    ax.plot(n, e, lw=1.5, label="all energy")
    ax.plot(n, rest, lw=1.5, label="energy beyond component 1 (about the mean feature)")
    ax.axvline(k, color="C3", ls="--", lw=1)
    ax.annotate(
        f"k = {k}: {e[k - 1]:.1%} / {rest[k - 1]:.1%}",
        (k, rest[k - 1]),
        xytext=(8, -14),
        textcoords="offset points",
        fontsize=8,
        color="C3",
    )
    ax.legend(fontsize=7, loc="lower right")
    ax.set_xscale("log")
    ax.set_xlabel("number of LSA components")
    ax.set_ylabel("retained energy  sum s_i^2 / sum s^2")
    ax.set_title(f"LSA of VGG19 fc7 training features {label}", fontsize=9)
    ax.grid(alpha=0.3)
    fig.tight_layout()
    return fig


def rmse_by_set(results: dict, paper: dict):
    """Figure 6 / Table 2 as bars: Eq. 1 average RMSE per set and approach, paper hatched."""
    sets = list(results)
    fig, ax = plt.subplots(figsize=(6.5, 3.2))
    w = 0.13
    for j, m in enumerate(MODELS):
        ours = [results[s][m]["score"]["rmse"] for s in sets]
        theirs = [paper[s][j] for s in sets]
        x = np.arange(len(sets)) + (j - 1) * 2.2 * w
        ax.bar(x - w / 2, ours, w, color=f"C{j}", label=f"{MODEL_NAMES[m]} (ours)")
        ax.bar(
            x + w / 2,
            theirs,
            w,
            color=f"C{j}",
            alpha=0.35,
            hatch="//",
            label=f"{MODEL_NAMES[m]} (paper)",
        )
    for i, s in enumerate(sets):  # the yardsticks: training-mean predictor, ridge read-out
        if "baselines" in results[s]:
            b = results[s]["baselines"]
            ax.hlines(
                b["mean"]["rmse"],
                i - 0.45,
                i + 0.45,
                colors="k",
                linestyles="--",
                lw=1,
                label="training-mean predictor" if i == 0 else None,
            )
            ax.hlines(
                b["ridge"]["rmse"],
                i - 0.45,
                i + 0.45,
                colors="0.4",
                linestyles=":",
                lw=1.2,
                label="ridge on LSA vectors" if i == 0 else None,
            )
    ax.set_xticks(np.arange(len(sets)), [s.replace("set", "Set ") for s in sets])
    ax.set_ylabel("average RMSE (Eq. 1)")
    ax.legend(fontsize=6, ncol=3, loc="upper center", bbox_to_anchor=(0.5, -0.12))
    ax.grid(axis="y", alpha=0.3)
    fig.tight_layout()
    return fig


def cumulative_errors(by_location: dict, title: str = ""):
    """Figure 7: cumulative histograms of translation (m) and rotation (deg) errors."""
    fig, axes = plt.subplots(1, 2, figsize=(9, 3.3))
    for loc, (t, r) in by_location.items():
        for ax, e in zip(axes, (t, r)):
            e = np.sort(e)
            ax.step(
                e,
                np.arange(1, len(e) + 1) / len(e),
                where="post",
                label=f"{loc} (median {np.median(e):.2f})",
            )
    axes[0].set_xlabel("translation error (m)")
    axes[1].set_xlabel("rotation error (deg)")
    for ax in axes:
        ax.set_xscale("symlog", linthresh=1.0)
        ax.set_ylabel("fraction of test images")
        ax.grid(alpha=0.3)
        ax.legend(fontsize=7)
    fig.suptitle(title, fontsize=9)
    fig.tight_layout()
    return fig


def training_curves(curves: dict, yardsticks: dict | None = None, title: str = ""):
    """Per model: training loss (rotation + translation MSE on standardised targets) and
    validation Eq. 1 RMSE against the epoch; ``curves``: label -> fit history,
    ``yardsticks``: label -> a validation-free horizontal reference (e.g. the test RMSE of
    the mean predictor, 1 on standardised targets)."""
    fig, axes = plt.subplots(1, 2, figsize=(9.5, 3.3))
    for j, (label, hist) in enumerate(curves.items()):
        ep = np.arange(len(hist))
        axes[0].plot(ep, [h["train_loss"] / 2 for h in hist], color=f"C{j}", label=label)
        axes[1].plot(ep, [h["val_rmse"] for h in hist], color=f"C{j}", label=label)
    for k, (label, v) in enumerate((yardsticks or {}).items()):
        for ax in axes:
            ax.axhline(v, color="k", ls=("--", ":", "-.")[k % 3], lw=1, label=label)
    axes[0].set_ylabel("training loss / 2 (mean of the two MSEs)")
    axes[1].set_ylabel("validation Eq. 1 RMSE")
    for ax in axes:
        ax.set_xlabel("epoch")
        ax.grid(alpha=0.3)
    axes[1].legend(fontsize=6)
    fig.suptitle(title, fontsize=9)
    fig.tight_layout()
    return fig
