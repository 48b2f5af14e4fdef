"""Figures of notebook 05, in the style of the papers' runtime figures.

- :func:`plot_runtime_vs_ranking`: paper 000 Fig. 5, runtime of each person-net backbone
  against its single-task ranking, circle size = parameter count, the 5 Hz line.
- :func:`plot_stage_shares`: paper 002 Figs. 7.2/7.3 as numbers, share of run time per stage.
- :func:`plot_fps_vs_people`: paper 002 Figs. 5.2/5.8, FPS against pedestrians in the frame.
- :func:`plot_speedups`: speed-up of each inference variant over eager fp32.

Each takes plain dicts (what metrics.json holds) and returns the matplotlib Figure.
"""

from __future__ import annotations

from collections.abc import Mapping

import matplotlib.pyplot as plt  # noqa: E402
import numpy as np  # noqa: E402

__all__ = ["plot_fps_vs_people", "plot_runtime_vs_ranking", "plot_speedups", "plot_stage_shares"]


def plot_runtime_vs_ranking(
    runtimes_ms: Mapping[str, Mapping[str, float]],
    ranking: Mapping[str, float],
    params: Mapping[str, int],
    *,
    labels: Mapping[str, str] | None = None,
    realtime_hz: float = 5.0,
    batch: int = 20,
):
    """Paper 000 Fig. 5: x = runtime for a batch (ms, log), y = single-task ranking.

    ``runtimes_ms`` maps a setting ("CPU 1 thread", "CPU 2 threads", "CUDA") to
    ``{backbone: ms}``; ``ranking`` maps a backbone to its mean single-task rank (1 =
    best), ``params`` to its parameter count (circle area), ``labels`` to the text beside
    it (e.g. "DONet (6-7-8)"). The dashed line is 1000 / ``realtime_hz`` ms.
    """
    fig, ax = plt.subplots(figsize=(7.5, 4.8))
    pmax = max(params.values())
    colours = plt.rcParams["axes.prop_cycle"].by_key()["color"]
    for i, (setting, row) in enumerate(runtimes_ms.items()):
        names = [n for n in row if n in ranking]
        x = np.array([row[n] for n in names])
        y = np.array([ranking[n] for n in names])
        size = np.array([40 + 1400 * params[n] / pmax for n in names])
        ax.scatter(
            x,
            y,
            s=size,
            alpha=0.45,
            color=colours[i % len(colours)],
            label=setting,
            edgecolors="k",
            linewidths=0.5,
        )
        if i == 0:
            seen: dict[float, int] = {}
            for n, xi, yi in zip(names, x, y):
                k = seen[round(yi, 2)] = seen.get(round(yi, 2), -1) + 1  # equal ranks: stack
                ax.annotate(
                    (labels or {}).get(n, n),
                    (xi, yi),
                    fontsize=7,
                    xytext=(4, 4 - 11 * k),
                    textcoords="offset points",
                )
    ax.axvline(1000.0 / realtime_hz, ls="--", color="r", lw=1)
    ax.text(
        1000.0 / realtime_hz,
        0.99,
        f" {realtime_hz:g} Hz",
        color="r",
        va="top",
        fontsize=8,
        transform=ax.get_xaxis_transform(),
    )
    ax.set_xscale("log")
    ax.invert_yaxis()  # rank 1 at the top, as "better" reads upwards
    ax.set_xlabel(f"runtime for a batch of {batch} patches (ms, log scale)")
    ax.set_ylabel("mean single-task rank (paper 000 Table I)")
    ax.set_title("Runtime vs. single-task ranking; circle area = parameters")
    ax.legend(fontsize=8, loc="lower right", markerscale=0.5)
    fig.tight_layout()
    return fig


def plot_stage_shares(breakdown: Mapping, *, title: str = "Share of run time per stage"):
    """Horizontal bars of ``breakdown["stages"][name]["share"]`` plus the remainder ("other")."""
    names = list(breakdown["stages"]) + ["other"]
    shares = [breakdown["stages"][n]["share"] for n in names[:-1]] + [breakdown["other_share"]]
    fig, ax = plt.subplots(figsize=(6.5, 0.45 * len(names) + 1.2))
    ax.barh(names, np.array(shares) * 100, color="tab:orange")
    for i, s in enumerate(shares):
        ax.text(s * 100 + 0.5, i, f"{100 * s:.1f} %", va="center", fontsize=8)
    ax.invert_yaxis()
    ax.set_xlim(0, max(100.0, 100 * max(shares) + 10))
    ax.set_xlabel(f"% of profiled time ({1e3 * breakdown['total_s']:.1f} ms per run)")
    ax.set_title(title)
    fig.tight_layout()
    return fig


def plot_fps_vs_people(fps: Mapping[str, Mapping], paper: Mapping[str, Mapping] | None = None):
    """Paper 002 Figs. 5.2/5.8: FPS against people in the frame.

    ``fps`` maps a series name ("ours, one by one") to ``{n_people: fps}``; ``paper`` the
    thesis's series (drawn dashed; they are a GPU's numbers, not this machine's).
    """
    fig, ax = plt.subplots(figsize=(6, 4))
    for name, series in fps.items():
        n = sorted(series, key=int)
        ax.plot([int(k) for k in n], [series[k] for k in n], "o-", label=name)
    for name, series in (paper or {}).items():
        n = sorted(series, key=int)
        ax.plot([int(k) for k in n], [series[k] for k in n], "s--", alpha=0.6, label=name)
    ax.set_xlabel("pedestrians in the frame")
    ax.set_ylabel("frames per second")
    ax.set_ylim(bottom=0)
    ax.legend(fontsize=8)
    ax.set_title("FPS against the number of pedestrians")
    fig.tight_layout()
    return fig


def plot_speedups(optimisations: Mapping[str, Mapping[str, Mapping]]):
    """Grouped bars: speed-up over eager fp32 per model and variant; failed ones marked 'x'."""
    models = list(optimisations)
    variants = [
        v for v in dict.fromkeys(k for m in models for k in optimisations[m]) if v != "eager_fp32"
    ]
    fig, ax = plt.subplots(figsize=(max(6.0, 1.2 * len(models) * max(1, len(variants)) / 2), 4))
    width = 0.8 / max(1, len(variants))
    for j, v in enumerate(variants):
        xs = np.arange(len(models)) + (j - (len(variants) - 1) / 2) * width
        vals = [optimisations[m].get(v, {}).get("speedup", np.nan) for m in models]
        ax.bar(xs, vals, width, label=v)
        for x, val in zip(xs, vals):
            if not np.isfinite(val):
                ax.text(x, 0.05, "x", ha="center", color="r", fontsize=9)
    ax.axhline(1.0, color="k", lw=0.8)
    ax.set_xlim(-0.6, len(models) - 0.4)
    ax.set_xticks(np.arange(len(models)), models, rotation=15, fontsize=8)
    ax.set_ylabel("speed-up over eager fp32 (x)")
    ax.set_title("Inference variants on this machine (x = failed or not available)")
    ax.legend(fontsize=7, ncol=2)
    fig.tight_layout()
    return fig
