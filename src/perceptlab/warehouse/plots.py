"""Figures of notebook 06 in the style of paper 001's figures (1, 3, 5, 8, 9, 10, 11)."""

from __future__ import annotations

import matplotlib.pyplot as plt
import numpy as np

from perceptlab.warehouse.depth import CONFIDENCE_THRESHOLD

SKELETON = (
    (0, 1),
    (0, 2),
    (1, 3),
    (2, 4),
    (5, 6),
    (5, 7),
    (7, 9),
    (6, 8),
    (8, 10),
    (5, 11),
    (6, 12),
    (11, 12),
    (11, 13),
    (13, 15),
    (12, 14),
    (14, 16),
)


def draw_person(ax, kp, box, color="lime"):
    """Box and COCO-17 skeleton of one detection (keypoints above 20 % confidence)."""
    x0, y0, x1, y1 = box
    ax.add_patch(plt.Rectangle((x0, y0), x1 - x0, y1 - y0, fill=False, ec="red", lw=1))
    ok = kp[:, 2] > CONFIDENCE_THRESHOLD
    for a, b in SKELETON:
        if ok[a] and ok[b]:
            ax.plot(kp[[a, b], 0], kp[[a, b], 1], color=color, lw=1)
    has_d = ok & (kp[:, 3] > 0) if kp.shape[1] > 3 else np.zeros(len(kp), bool)
    ax.scatter(kp[ok & ~has_d, 0], kp[ok & ~has_d, 1], s=8, c="yellow", zorder=3)
    ax.scatter(kp[has_d, 0], kp[has_d, 1], s=10, c="cyan", zorder=3)


def figure_examples(rgb, depth, people, title=""):
    """Figures 1 and 3: RGB with boxes and keypoints (cyan = validated depth), depth map."""
    fig, axes = plt.subplots(1, 2, figsize=(10, 3.8))
    axes[0].imshow(rgb)
    for kp, box in people:
        draw_person(axes[0], kp, box)
    axes[0].set_title(title or "detections: box, keypoints (cyan: with depth)")
    im = axes[1].imshow(np.where(depth > 0, depth, np.nan), cmap="viridis")
    axes[1].set_title("depth map (white: no return)")
    fig.colorbar(im, ax=axes[1], label="m")
    for a in axes:
        a.axis("off")
    fig.tight_layout()
    return fig


def figure_dataset(distance, position, n_visible, n_depth):
    """Figure 5: distance histogram, top-down positions, keypoints above 20 %, with depth."""
    fig, ax = plt.subplots(1, 4, figsize=(15, 3.2))
    ax[0].hist(distance, bins=24, color="tab:blue")
    ax[0].set(xlabel="ground-truth distance (m)", ylabel="detections", title="(A)")
    ax[1].scatter(position[:, 0], position[:, 1], s=6)
    ax[1].set(xlabel="x (m)", ylabel="y forward (m)", title="(B) positions", aspect="equal")
    for a, v, t in ((ax[2], n_visible, "(C) keypoints > 20 %"), (ax[3], n_depth, "(D) with depth")):
        a.bar(np.arange(18), np.bincount(v, minlength=18)[:18], color="tab:green")
        a.set(xlabel="number of keypoints", ylabel="detections", title=t)
    fig.tight_layout()
    return fig


def figure_fit(d_gt, preds: dict, stats: dict):
    """Figure 8: predicted against true distance with the least-squares lines."""
    fig, axes = plt.subplots(1, len(preds), figsize=(5 * len(preds), 4.2), squeeze=False)
    lim = [0, max(float(np.max(d_gt)), max(float(np.max(p)) for p in preds.values())) + 0.5]
    for ax, (name, p) in zip(axes[0], preds.items()):
        s = stats[name]
        ax.scatter(d_gt, p, s=8, alpha=0.6)
        ax.plot(lim, lim, "k--", lw=1, label="ideal")
        ax.plot(
            lim,
            s["slope"] * np.array(lim) + s["offset"],
            "r",
            lw=1.5,
            label=f"fit: slope {s['slope']:.3f}, offset {s['offset']:.3f}, R² {s['r2']:.3f}",
        )
        ax.set(xlim=lim, ylim=lim, xlabel="ground truth (m)", ylabel="predicted (m)", title=name)
        ax.legend(fontsize=8, loc="upper left")
    fig.tight_layout()
    return fig


def _boxes_by(ax, counts, err, title, xlabel):
    keys = sorted(set(int(c) for c in counts))
    ax.boxplot([err[counts == k] for k in keys], positions=keys, widths=0.6, showfliers=True)
    ax.set(title=title, xlabel=xlabel, ylabel="absolute error (m)")


def figure_errors(err_mono, err_ours, n_visible, n_depth):
    """Figure 9: absolute error against visible keypoints (A: MonoLoco, B: ours) and against
    the number of auxiliary depth points (C: ours)."""
    fig, ax = plt.subplots(1, 3, figsize=(15, 3.6), sharey=True)
    _boxes_by(ax[0], n_visible, err_mono, "(A) MonoLoco-like", "keypoints > 20 %")
    _boxes_by(ax[1], n_visible, err_ours, "(B) ours", "keypoints > 20 %")
    _boxes_by(ax[2], n_depth, err_ours, "(C) ours", "auxiliary depth points")
    fig.tight_layout()
    return fig


def overlay(rgb, pred, true):
    """Figure 10 colours: grey true positives (free called free), green false negatives
    (free called obstacle), red false positives (obstacle called free)."""
    out = rgb.astype(float).copy()
    for sel, col in (
        ((pred == 1) & (true == 1), (128, 128, 128)),
        ((pred == 0) & (true == 1), (0, 200, 0)),
        ((pred == 1) & (true == 0), (230, 0, 0)),
    ):
        out[sel] = 0.45 * out[sel] + 0.55 * np.array(col)
    return out.astype(np.uint8)


def figure_overlays(rgbs, preds, trues, ious):
    """Figure 10: images and the overlays of the worst, a middle and the best test image."""
    order = np.argsort(ious)
    pick = [order[0], order[len(order) // 2], order[-1]]
    fig, ax = plt.subplots(2, 3, figsize=(12, 6))
    for j, i in enumerate(pick):
        ax[0, j].imshow(rgbs[i])
        ax[1, j].imshow(overlay(rgbs[i], preds[i], trues[i]))
        ax[1, j].set_title(f"mIoU {ious[i]:.3f}")
    for a in ax.ravel():
        a.axis("off")
    fig.suptitle("grey: free space found, green: free called obstacle, red: obstacle called free")
    fig.tight_layout()
    return fig


def figure_fusion(rgb, grid, extent, people_xy, truth_xy=None):
    """Figure 11: the image and the top-down map (grey: free space, red: people)."""
    fig, ax = plt.subplots(1, 2, figsize=(11, 4.5))
    ax[0].imshow(rgb)
    ax[0].axis("off")
    ax[1].imshow(np.where(grid, 0.6, 1.0), cmap="gray", vmin=0, vmax=1, extent=extent)
    if truth_xy is not None and len(truth_xy):
        ax[1].scatter(
            truth_xy[:, 0],
            truth_xy[:, 1],
            s=50,
            facecolors="none",
            edgecolors="blue",
            label="ground truth",
        )
    if len(people_xy):
        ax[1].scatter(people_xy[:, 0], people_xy[:, 1], s=30, c="red", label="localized")
    ax[1].scatter([0], [0], marker="^", c="k", s=60, label="robot")
    ax[1].set(xlabel="x (m)", ylabel="y forward (m)", title="top-down map")
    ax[1].legend(fontsize=8, loc="upper right")
    fig.tight_layout()
    return fig


def figure_curves(results: dict, methods, seeds, steps_per_epoch: int):
    """Training curves of Table 3: train loss per epoch of the single-task keypoint and
    free-space networks (one line per seed), and the keypoint and free-space losses of
    every multi-task network (mean over seeds). ``results``: job key -> run result."""
    fig, axes = plt.subplots(1, 3, figsize=(14, 3.6))
    for s in seeds:
        for ax, task in zip(axes[:2], ("keypoints", "free_space")):
            c = results[f"{task}_s{s}"]["curve"]
            ax.plot(steps_per_epoch * (1 + np.arange(len(c))), c, marker="o", label=f"seed {s}")
    for ax, title in zip(axes[:2], ("single-task keypoint loss", "single-task free-space loss")):
        ax.set(title=title, xlabel="step", ylabel="train loss (epoch mean)")
        ax.legend(fontsize=7)
    cmap = plt.get_cmap("tab10")
    for i, m in enumerate(methods):
        kp = np.mean([results[f"multi_{m}_s{s}"]["curve_keypoints"] for s in seeds], 0)
        axes[2].plot(steps_per_epoch * (1 + np.arange(len(kp))), kp, color=cmap(i), label=m)
    kp1 = np.mean([results[f"keypoints_s{s}"]["curve"] for s in seeds], 0)
    x = steps_per_epoch * (1 + np.arange(len(kp1)))
    axes[2].plot(x, kp1, "k--", lw=2, label="single-task")
    axes[2].set(title="keypoint loss, mean over seeds", xlabel="step", ylabel="train loss")
    axes[2].legend(fontsize=6, ncol=2)
    fig.tight_layout()
    return fig


def figure_table3(summary: dict, methods, paper_delta: dict):
    """Delta_MTL (%) per method: our mean over seeds with +- one standard deviation and
    every seed's value, beside the paper's number."""
    fig, ax = plt.subplots(figsize=(9, 3.4))
    x = np.arange(len(methods))
    d = [summary[m]["delta_mtl"] for m in methods]
    ax.bar(x - 0.2, [v["mean"] for v in d], 0.4, yerr=[v["sd"] for v in d], capsize=3,
           color="tab:blue", label="ours: mean +- sd over seeds")  # fmt: skip
    for i, v in enumerate(d):
        ax.plot(np.full(len(v["values"]), i - 0.2), v["values"], "k.", ms=4)
    ax.bar(x + 0.2, [paper_delta[m] for m in methods], 0.4, color="tab:gray", label="paper")
    ax.axhline(0, color="k", lw=0.8)
    ax.set_xticks(x, methods, rotation=30)
    ax.set(ylabel="Delta_MTL (%)", title="Table 3: Delta_MTL against the single-task networks")
    ax.legend(fontsize=8)
    fig.tight_layout()
    return fig
