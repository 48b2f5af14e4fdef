"""Figures of notebook 07, in the manner of the thesis's Figures 4.9, 5.3, 5.4 and 5.9."""

from __future__ import annotations

import numpy as np

from perceptlab.pedestrians.graph import EDGES, REFERENCE_EDGES, SUBSETS, partitions
from perceptlab.pedestrians.headpose import gaze_segment
from perceptlab.sim.body import OPENPOSE18, BodyPose, BodyShape, body_joints, keypoints

_SUBSET_COLORS = ("tab:green", "tab:blue", "tab:red")


def template_skeleton() -> np.ndarray:
    """A standing OpenPose-18 skeleton seen from the front, (18, 2), y down, metres."""
    # arms and legs a little away from the body, so every bone is visible
    pose = BodyPose(shoulder_abd=(0.5, 0.5), elbow_flex=(0.4, 0.4), hip_abd=(0.12, 0.12))
    kp = keypoints(body_joints(BodyShape(), pose), OPENPOSE18)
    return np.stack([kp[:, 1], -kp[:, 2]], 1)


def draw_skeleton(ax, xy: np.ndarray, conf=None, color="0.3", lw=1.5, ms=3, edges=EDGES):
    """Bones and joints of one OpenPose-18 skeleton (18, 2); joints with conf 0 are skipped."""
    seen = np.ones(18, bool) if conf is None else np.asarray(conf) > 0
    for a, b in edges:
        if seen[a] and seen[b]:
            ax.plot(xy[[a, b], 0], xy[[a, b], 1], "-", color=color, lw=lw)
    ax.plot(xy[seen, 0], xy[seen, 1], "o", color=color, ms=ms)


def plot_partitions(roots=(3, 12), layout: str = "yan"):
    """Figure 4.9 (spatial configuration partitioning): the skeleton with the neck as
    centre and the three subsets around example roots, and the three normalised
    adjacency matrices of ``layout`` (see :mod:`.graph`)."""
    import matplotlib.pyplot as plt

    A = partitions(layout)
    names = SUBSETS if layout == "yan" else ("root", "as far or farther", "nearer")
    xy = template_skeleton()
    fig = plt.figure(figsize=(12, 4.2))
    ax = fig.add_subplot(1, 4, 1)
    draw_skeleton(ax, xy, color="0.75", edges=EDGES if layout == "yan" else REFERENCE_EDGES)
    ax.plot(*xy[1], "*", color="k", ms=16, label="centre (neck)")
    for r in roots:
        for k in range(3):
            for v in np.flatnonzero(A[k, :, r]):
                ax.plot(
                    *xy[v],
                    "o",
                    ms=10 if v != r else 13,
                    color=_SUBSET_COLORS[k],
                    mfc="none" if v != r else _SUBSET_COLORS[k],
                    mew=2,
                )
    for k in range(3):
        ax.plot([], [], "o", color=_SUBSET_COLORS[k], label=names[k])
    ax.set_aspect("equal")
    ax.invert_yaxis()  # image-like: y down
    ax.axis("off")
    ax.legend(loc="lower center", fontsize=8, ncol=2, bbox_to_anchor=(0.5, -0.2))
    ax.set_title(f"{layout} graph\n(roots: r_elb, l_knee)", fontsize=9)
    for k in range(3):
        ax = fig.add_subplot(1, 4, k + 2)
        ax.imshow(A[k], cmap="viridis", vmin=0, vmax=A.max())
        ax.set_title(f"A[{k}]: {names[k]} ({int((A[k] > 0).sum())} non-zeros)", fontsize=9)
        ax.set_xlabel("root w")
        ax.set_ylabel("neighbour v")
        ax.set_xticks(range(0, 18, 3))
        ax.set_yticks(range(0, 18, 3))
    fig.tight_layout()
    return fig


def plot_curves(history: list[dict]):
    """Figure 5.3: accuracy (left) and loss (right) of training and validation per epoch."""
    import matplotlib.pyplot as plt

    ep = [h["epoch"] + 1 for h in history]
    fig, axes = plt.subplots(1, 2, figsize=(10, 3.6))
    axes[0].plot(ep, [h["train_accuracy"] for h in history], "o-", label="train")
    axes[0].plot(ep, [h["val_accuracy"] for h in history], "s-", label="validation")
    axes[0].set_ylabel("accuracy")
    axes[0].set_ylim(0, 1)
    axes[1].plot(ep, [h["train_loss"] for h in history], "o-", label="train")
    axes[1].plot(ep, [h["val_loss"] for h in history], "s-", label="validation")
    axes[1].set_ylabel("cross-entropy loss")
    for ax in axes:
        ax.set_xlabel("epoch")
        ax.grid(alpha=0.3)
        ax.legend()
    fig.tight_layout()
    return fig


def plot_confusion(C: np.ndarray, names):
    """Row-normalised confusion matrix with counts written in the cells."""
    import matplotlib.pyplot as plt

    fig, ax = plt.subplots(figsize=(5.2, 4.5))
    rows = np.maximum(C.sum(1, keepdims=True), 1)
    ax.imshow(C / rows, cmap="Blues", vmin=0, vmax=1)
    for i in range(len(names)):
        for j in range(len(names)):
            ax.text(
                j,
                i,
                int(C[i, j]),
                ha="center",
                va="center",
                fontsize=8,
                color="white" if C[i, j] / rows[i, 0] > 0.5 else "black",
            )
    ax.set_xticks(range(len(names)), names, rotation=40, ha="right")
    ax.set_yticks(range(len(names)), names)
    ax.set_xlabel("predicted")
    ax.set_ylabel("true")
    fig.tight_layout()
    return fig


def plot_annotated_frame(
    people: np.ndarray, records: list[dict], image_size, head_poses, K: np.ndarray, title: str = ""
):
    """Figure 5.4/5.9 in one: the frame's skeletons (P, 18, 3) with id and action, the gaze
    direction where the head pose is known, and the distances between centroids."""
    import matplotlib.pyplot as plt

    from perceptlab.pedestrians.formats import centroid

    w, h = image_size
    fig, ax = plt.subplots(figsize=(8, 6))
    ax.set_facecolor("0.12")
    cols = plt.cm.tab10(np.arange(max(len(people), 1)) % 10)
    cen = centroid(people) if len(people) else np.zeros((0, 2))
    by_id = {r["id"]: i for i, r in enumerate(records)}
    for r in records:
        for d in r["distances"]:
            j = by_id[d["to"]]
            i = by_id[r["id"]]
            if j < i or not np.all(np.isfinite(cen[[i, j]])):
                continue
            ax.plot(cen[[i, j], 0], cen[[i, j], 1], ":", color="w", lw=1)
            mid = cen[[i, j]].mean(0)
            txt = "?" if d["metric_m"] is None else f"{d['metric_m']:.2f} m"
            ax.text(*mid, txt, color="w", fontsize=8, ha="center")
    for i, (kp, r) in enumerate(zip(people, records)):
        draw_skeleton(ax, kp[:, :2], kp[:, 2], color=cols[i])
        top = kp[kp[:, 2] > 0, :2]
        if len(top):
            ax.text(
                top[:, 0].min(),
                top[:, 1].min() - 8,
                f"ID {r['id']}: {r['action']}",
                color=cols[i],
                fontsize=9,
                weight="bold",
            )
        if head_poses[i] is not None:
            seg = gaze_segment(head_poses[i], K)
            ax.annotate(
                "",
                xy=seg[1],
                xytext=seg[0],
                arrowprops={"arrowstyle": "->", "color": "yellow", "lw": 1.8},
            )
    seen = people[..., 2] > 0 if len(people) else np.zeros((0, 18), bool)
    if seen.any():  # zoom on the people, keeping the image's aspect ratio
        pts = people[seen][:, :2]
        lo, hi = pts.min(0), pts.max(0)
        half = max((hi - lo).max() * 0.65, 40.0)
        mid = (lo + hi) / 2
        ax.set_xlim(mid[0] - half * w / h, mid[0] + half * w / h)
        ax.set_ylim(mid[1] + half, mid[1] - half)
    else:
        ax.set_xlim(0, w)
        ax.set_ylim(h, 0)
    ax.set_aspect("equal")
    ax.set_xlabel("u (px)")
    ax.set_ylabel("v (px)")
    ax.set_title(title, fontsize=10)
    fig.tight_layout()
    return fig


def plot_proximity(result: dict):
    """Predicted vs true distance for each method (metres)."""
    import matplotlib.pyplot as plt

    fig, ax = plt.subplots(figsize=(5, 4.5))
    gt = result["gt"]
    for key, mk in (("image_plane", "o"), ("metric", "s"), ("ground_plane", "^")):
        if key in result and len(result[key]):
            ax.plot(gt, result[key], mk, ms=4, alpha=0.6, label=key.replace("_", " "))
    lim = [0, max(float(np.max(gt)) if len(gt) else 1.0, 1.0) * 1.2]
    ax.plot(lim, lim, "k--", lw=1)
    ax.set_xlabel("true distance on the floor (m)")
    ax.set_ylabel("estimated distance (m)")
    ax.legend()
    ax.grid(alpha=0.3)
    fig.tight_layout()
    return fig


def plot_action_gallery(clips, actions, frames_shown: int = 5):
    """One clip per action as the detector saw it: skeletons of evenly spaced frames
    drawn over each other, later frames darker (Figure 4.3's actions, as skeletons)."""
    import matplotlib.pyplot as plt

    fig, axes = plt.subplots(1, len(actions), figsize=(2.4 * len(actions), 3.4))
    for ax, act in zip(np.atleast_1d(axes), actions):
        clip = next(
            (c for c in clips if c.actions and c.actions[0] == act and c.keypoints.shape[1] == 1),
            None,
        )
        ax.set_title(act, fontsize=9)
        ax.axis("off")
        if clip is None:
            continue
        kp = clip.keypoints[:, 0]
        T = kp.shape[0]
        for n, t in enumerate(np.linspace(0, T - 1, frames_shown).astype(int)):
            shade = str(0.75 - 0.6 * n / max(frames_shown - 1, 1))
            draw_skeleton(ax, kp[t, :, :2], kp[t, :, 2], color=shade, lw=1.2, ms=2)
        seen = kp[..., 2] > 0
        if seen.any():
            pts = kp[seen][:, :2]
            pad = 0.1 * max(np.ptp(pts[:, 1]), 1.0)
            ax.set_xlim(pts[:, 0].min() - pad, pts[:, 0].max() + pad)
            ax.set_ylim(pts[:, 1].max() + pad, pts[:, 1].min() - pad)
        ax.set_aspect("equal")
    fig.tight_layout()
    return fig
