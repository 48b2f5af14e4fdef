"""Scores, windows and figures for the deep models of paper 003 (sections 3.1, 3.4, 4).

* :func:`regression_scores`: RMSE (Eq. 2), relative RMSE (Eq. 3), correlation as printed
  (Eq. 4) and Pearson's r of predicted against true error rates.
* :func:`classifier_scores`: accuracy (Eq. 5), within-one-bin accuracy, chance 1/K and
  how much better than chance, plus :func:`regression_scores` of the classes mapped back
  to error rates.
* :func:`first_window` / :func:`burst_window`: the 10 s windows of Figures 9 and 11,
  chosen by rule (the first 10 s of validation data, as the paper; the 10 s around the
  largest error burst).
* Figures in the style of Figures 9, 10 and 11.
"""

from __future__ import annotations

import numpy as np

from perceptlab.fidelity.deep.classes import EqualFrequencyBins, expected_rate
from perceptlab.metrics import (
    accuracy,
    correlation_eq4,
    pearson_r,
    relative_rmse,
    rmse,
    within_k_accuracy,
)

__all__ = [
    "regression_scores",
    "classifier_scores",
    "first_window",
    "burst_window",
    "cumulative",
    "plot_training_curves",
    "plot_cumulative_error",
    "plot_burst_trace",
    "train_val_gap",
]


def _or_nan(fn, y, y_hat) -> float:
    """A correlation, or NaN when it is undefined (a constant prediction)."""
    try:
        return fn(y, y_hat)
    except ValueError:
        return float("nan")


def regression_scores(y, y_hat) -> dict[str, float]:
    """``rmse`` (m/s), ``rmse_rel`` (Eq. 3, 1 = as good as predicting zero),
    ``correlation_eq4`` (Eq. 4 as printed, never negative) and ``pearson``; a correlation is
    NaN when the prediction is constant."""
    y, y_hat = np.asarray(y, float), np.asarray(y_hat, float)
    return {
        "rmse": rmse(y, y_hat),
        "rmse_rel": relative_rmse(y, y_hat),
        "correlation_eq4": _or_nan(correlation_eq4, y, y_hat),
        "pearson": _or_nan(pearson_r, y, y_hat),
    }


def classifier_scores(bins: EqualFrequencyBins, logits, y) -> dict[str, float]:
    """Scores of logits (N, K) against true error rates ``y`` (N,) m/s.

    ``accuracy`` (Eq. 5), ``within_one_accuracy`` (|predicted - true bin| <= 1, section
    3.5.1), ``chance_accuracy`` = 1/K, ``better_than_chance`` = accuracy / chance - 1 (the
    paper's "47% better than random guessing"), and the regression scores of the
    predicted classes mapped back to their representative error rates; the same scores with
    the suffix ``_expected`` for the probability-weighted rate (softmax x representatives).
    """
    c_true = bins.transform(y)
    c_hat = np.asarray(logits).argmax(axis=1)
    acc = accuracy(c_true, c_hat)
    out = {
        "accuracy": acc,
        "within_one_accuracy": within_k_accuracy(c_true, c_hat, 1),
        "chance_accuracy": bins.chance_accuracy,
        "better_than_chance": acc / bins.chance_accuracy - 1.0,
    }
    out.update(regression_scores(y, bins.inverse_transform(c_hat)))
    # not in the paper: the probability-weighted rate, a smoother read-out of the same logits
    z = np.asarray(logits, float)
    p = np.exp(z - z.max(axis=1, keepdims=True))
    soft = regression_scores(
        y, expected_rate(p / p.sum(axis=1, keepdims=True), bins.representatives_)
    )
    out.update({f"{k}_expected": v for k, v in soft.items()})
    return out


def train_val_gap(train_accuracy: float, val_accuracy: float) -> float:
    """Training minus validation accuracy: how much a model overfits (section 4)."""
    return float(train_accuracy - val_accuracy)


def first_window(t, seconds: float = 10.0) -> np.ndarray:
    """Indices of the first ``seconds`` of a time series ``t`` (N,) s (Figure 9's rule)."""
    t = np.asarray(t, float)
    return np.flatnonzero(t < t[0] + seconds)


def burst_window(t, y, seconds: float = 10.0) -> np.ndarray:
    """Indices of the ``seconds`` window centred on the largest |y| (Figure 11's rule),
    shifted to stay inside the series and inside the burst's own run of time (no gap of
    more than 1 s)."""
    t, y = np.asarray(t, float), np.asarray(y, float)
    k = int(np.argmax(np.abs(y)))
    gaps = np.flatnonzero(np.diff(t) > 1.0)
    lo = gaps[gaps < k].max() + 1 if np.any(gaps < k) else 0
    hi = gaps[gaps >= k].min() + 1 if np.any(gaps >= k) else len(t)
    tt = t[lo:hi]
    start = np.clip(t[k] - seconds / 2, tt[0], max(tt[0], tt[-1] - seconds))
    i0 = int(np.searchsorted(tt, start - 1e-9))  # tolerate rounding in the timestamps
    return lo + i0 + np.flatnonzero(tt[i0:] < tt[i0] + seconds - 1e-9)


def cumulative(t, rate) -> np.ndarray:
    """Cumulative error change (m) from integrating an error rate (m/s) over time,
    trapezoidal, starting at 0 (Figure 9's "cumulative error")."""
    t, rate = np.asarray(t, float), np.asarray(rate, float)
    inc = 0.5 * (rate[1:] + rate[:-1]) * np.diff(t)
    return np.r_[0.0, np.cumsum(inc)]


def plot_training_curves(history, nominal_accuracy: float, chance: float):
    """Figure 10: accuracy against iteration (training batches, training subset,
    validation, nominal) and the loss. Returns the figure."""
    import matplotlib.pyplot as plt

    it = np.array([h["iteration"] for h in history])
    fig, (a, b) = plt.subplots(1, 2, figsize=(11, 3.6))
    a.plot(
        it,
        [h["batch_accuracy"] for h in history],
        color="tab:blue",
        alpha=0.6,
        label="training (batches)",
    )
    a.plot(it, [h["train_accuracy"] for h in history], color="tab:red", label="training")
    a.plot(it, [h["val_accuracy"] for h in history], color="gold", label="validation")
    a.axhline(nominal_accuracy, color="tab:green", label="nominal (constant)")
    a.axhline(chance, color="grey", ls=":", label="chance 1/K")
    a.set(xlabel="training iteration", ylabel="accuracy", title="Accuracy")
    a.legend(fontsize=8)
    b.plot(it, [h["train_loss"] for h in history], label="training")
    b.plot(it, [h["val_loss"] for h in history], label="validation")
    b.set(xlabel="training iteration", ylabel="cross-entropy", title="Loss")
    b.legend(fontsize=8)
    fig.tight_layout()
    return fig


def plot_cumulative_error(t, y, y_hat, title="Figure 9"):
    """Figure 9: predicted (blue) against actual (yellow) cumulative error change."""
    import matplotlib.pyplot as plt

    t = np.asarray(t, float)
    fig, ax = plt.subplots(figsize=(8, 3.2))
    ax.plot(t - t[0], cumulative(t, y), color="gold", lw=2, label="actual")
    ax.plot(t - t[0], cumulative(t, y_hat), color="tab:blue", label="predicted")
    ax.set(xlabel="time in window (s)", ylabel="cumulative error change (m)", title=title)
    ax.legend()
    fig.tight_layout()
    return fig


def plot_burst_trace(t, y, y_hat, title="Figure 11"):
    """Figure 11: actual and predicted error rates over time; colour and size show the
    error rate (m/s)."""
    import matplotlib.pyplot as plt

    t = np.asarray(t, float) - np.asarray(t, float)[0]
    y, y_hat = np.asarray(y, float), np.asarray(y_hat, float)
    top = max(np.abs(y).max(), np.abs(y_hat).max(), 1e-12)
    fig, ax = plt.subplots(figsize=(8, 3.2))
    for row, v, name in ((1, y, "actual"), (0, y_hat, "predicted")):
        sc = ax.scatter(
            t,
            np.full_like(t, row),
            c=np.abs(v),
            s=5 + 60 * np.abs(v) / top,
            cmap="viridis",
            vmin=0,
            vmax=top,
        )
        ax.text(t[0], row + 0.18, name)
    fig.colorbar(sc, ax=ax, label="|error rate| (m/s)")
    ax.set(xlabel="time in window (s)", yticks=[], ylim=(-0.5, 1.5), title=title)
    fig.tight_layout()
    return fig


def plot_flow_examples(pairs, titles):
    """Section 2.2 inputs: for each (previous RGB, RGB) pair, the frame, its Farneback
    flow as the HSV picture, and the two 64x48 inputs (downsampled, centre-cropped)."""
    import matplotlib.pyplot as plt

    from perceptlab.fidelity.deep.flow import farneback_flow, flow_to_hsv, reduce_to_input

    fig, axes = plt.subplots(len(pairs), 4, figsize=(12, 2.6 * len(pairs)), squeeze=False)
    for row, ((prev, cur), title) in enumerate(zip(pairs, titles)):
        flow = farneback_flow(prev, cur)
        top = max(float(np.linalg.norm(flow, axis=2).max()), 1e-6)
        pics = [
            cur,
            flow_to_hsv(flow, top),
            flow_to_hsv(reduce_to_input(flow, "downsample"), top),
            flow_to_hsv(reduce_to_input(flow, "crop"), top),
        ]
        names = [title, "Farneback flow (HSV)", "flow downsampled 64x48", "flow centre crop 64x48"]
        for ax, pic, name in zip(axes[row], pics, names):
            ax.imshow(pic)
            ax.set_title(name, fontsize=9)
            ax.axis("off")
    fig.tight_layout()
    return fig


def plot_label_classes(y_train, bins: EqualFrequencyBins):
    """The K equal-frequency levels on the training labels: a histogram with the edges and
    the representative (median) error rate of each level."""
    import matplotlib.pyplot as plt

    y = np.asarray(y_train, float)
    fig, (a, b) = plt.subplots(1, 2, figsize=(11, 3.3))
    lo, hi = np.quantile(y, [0.005, 0.995])
    a.hist(np.clip(y, lo, hi), bins=80, color="lightgrey")
    for e in bins.edges_:
        a.axvline(e, color="tab:red", lw=0.6)
    a.set(
        xlabel="error rate (m/s), clipped to the 0.5-99.5% range",
        ylabel="training images",
        title=f"{bins.n_bins} equal-frequency levels",
    )
    k = np.arange(bins.n_bins)
    b.bar(k, bins.counts_, color="tab:blue")
    b2 = b.twinx()
    b2.plot(k, bins.representatives_, "k.-")
    b.set(xlabel="level", ylabel="training images per level")
    b2.set_ylabel("representative rate (m/s)")
    fig.tight_layout()
    return fig
