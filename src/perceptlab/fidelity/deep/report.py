"""Notebook 02's metrics record, results table and claims (paper 003, sections 3.3-3.5).

Models are scored on the validation and the test flight. ``baselines`` below maps a
baseline's name to the list of its runs (one per seed; the cheap models run several seeds,
and their spread is the yardstick a margin must clear).
"""

from __future__ import annotations

import numpy as np

from perceptlab.fidelity import paper
from perceptlab.fidelity.paper import PAPER_02

SPLITS = ("val", "test")


def _num(x):
    return None if x is None or not np.isfinite(x) else float(x)


def seed_summary(runs) -> dict:
    """{split: {"pearson", "pearson_spread", "rmse_rel", "rmse_rel_spread"}} over a
    baseline's runs (one per seed): means and max - min."""
    out = {}
    for s in SPLITS:
        r = [b.scores[s]["pearson"] for b in runs]
        e = [b.scores[s]["rmse_rel"] for b in runs]
        finite = [x for x in r if np.isfinite(x)]
        out[s] = {
            "pearson": _num(np.mean(finite)) if finite else None,
            "pearson_spread": _num(paper.seed_spread(r)),
            "rmse_rel": _num(np.mean(e)),
            "rmse_rel_spread": _num(paper.seed_spread(e)),
            "seeds": len(runs),
        }
    return out


def squeezenet_block(sq) -> dict:
    """The SqueezeNet's scores per split (accuracy, within-one, chance, relative RMSE,
    Pearson of the arg-max and of the probability-weighted rate)."""
    keys = (
        "accuracy",
        "within_one_accuracy",
        "chance_accuracy",
        "better_than_chance",
        "rmse",
        "rmse_rel",
        "pearson",
        "correlation_eq4",
        "rmse_rel_expected",
        "pearson_expected",
    )
    return {s: {k: _num(sq.scores[s][k]) for k in keys} for s in ("train", *SPLITS)}


def largest_spread(summaries: dict) -> float:
    """The largest seed spread of Pearson's r over every baseline and split (0 if none
    ran more than one seed)."""
    v = [
        d[s]["pearson_spread"]
        for d in summaries.values()
        for s in SPLITS
        if d[s]["seeds"] > 1 and d[s]["pearson_spread"] is not None
    ]
    return float(max(v)) if v else 0.0


def claims_02(sq, summaries: dict, gap_rows: list, testable: bool, label: str) -> list[dict]:
    """The paper's claims judged on this run: the CNN beats every baseline in correlation
    (validation and test, margin against the largest seed spread), the CNN overfits
    without regularisation, the SVR baseline is weak."""
    cnn = {s: sq.scores[s]["pearson"] for s in SPLITS}
    base = {k: {s: v[s]["pearson"] for s in SPLITS} for k, v in summaries.items()}
    spread = largest_spread(summaries)
    beats = paper.claim_cnn_beats_baselines(cnn, base, spread, testable)
    beats["claim"] += f" (label: {label})"
    reg = next((r["gap"] for r in gap_rows if r["run"] == "regularised"), None)
    over = paper.claim_cnn_overfits(
        sq.scores["train"]["accuracy"], sq.scores["val"]["accuracy"], reg, testable=testable
    )
    out = [beats, over]
    if "svr" in summaries:
        svr = summaries["svr"]
        out.append(
            paper.claim_baseline_weak(
                {s: svr[s]["rmse_rel"] for s in SPLITS},
                {s: svr[s]["pearson"] for s in SPLITS},
                spread=0.0,
                testable=testable,
                name="SVR",
            )
        )
    return out


def metrics_02(S, sq, summaries, other, gap_rows, splits, samples_per_s) -> dict:
    """metrics.json: settings that shape the numbers, the SqueezeNet's scores per split,
    each baseline's seed summary, the other label's results (``other``: {"label",
    "squeezenet": SqueezeNetResult, "baselines": {name: [runs]}}), the train-validation
    gaps and the training speed."""
    sqb = squeezenet_block(sq)
    m = {
        "label": S.label,
        "n_bins": S.n_bins,
        "n_train": len(splits["train"]),
        "n_val": len(splits["val"]),
        "n_test": len(splits["test"]),
        "iterations": S.iterations,
        "batch_size": S.batch_size,
        "fast_path": sq.fast,
        "train_samples_per_s": samples_per_s,
        "squeezenet": sqb,
        "train_accuracy": sqb["train"]["accuracy"],
        "val_accuracy": sqb["val"]["accuracy"],
        "val_within_one_accuracy": sqb["val"]["within_one_accuracy"],
        "chance_accuracy": sqb["val"]["chance_accuracy"],
        "chance_within_one_accuracy": _num(min(1.0, 3.0 / S.n_bins)),
        "val_pearson": sqb["val"]["pearson"],
        "test_pearson": sqb["test"]["pearson"],
        "val_rmse_rel": sqb["val"]["rmse_rel"],
        "test_rmse_rel": sqb["test"]["rmse_rel"],
        "nominal_accuracy": _num(sq.nominal_accuracy),
        "baselines": summaries,
        "largest_seed_spread": largest_spread(summaries),
        "train_val_gap": {r["run"]: r["gap"] for r in gap_rows},
    }
    if other is not None:
        m["other_label"] = {
            "label": other["label"],
            "squeezenet": squeezenet_block(other["squeezenet"]),
            "baselines": {k: seed_summary(v) for k, v in other["baselines"].items()},
        }
    return m


def table_02(m: dict, data_label: str) -> list[dict]:
    """Rows {quantity, paper, ours, note} of notebook 02's final table."""
    note = f"{data_label}; label {m['label']}; not the paper's data"
    sq, base = m["squeezenet"], m["baselines"]
    rows = [
        ("SqueezeNet training accuracy", PAPER_02["train_accuracy"], sq["train"]["accuracy"], note),
        ("SqueezeNet validation accuracy", PAPER_02["val_accuracy"], sq["val"]["accuracy"], note),
        ("chance level 1/K", 1 / PAPER_02["n_bins"], m["chance_accuracy"], f"K = {m['n_bins']}"),
        (
            "SqueezeNet accuracy better than chance",
            PAPER_02["val_better_than_chance"],
            sq["val"]["better_than_chance"],
            "accuracy x K - 1; paper: '47% better than random'",
        ),
        (
            "SqueezeNet within-one accuracy (val / test)",
            None,
            f"{sq['val']['within_one_accuracy']:.3f} / {sq['test']['within_one_accuracy']:.3f}",
            f"chance about {m['chance_within_one_accuracy']:.3f} (3/K)",
        ),
        (
            "SqueezeNet relative RMSE (Eq. 3), val",
            PAPER_02["val_rmse_rel"],
            sq["val"]["rmse_rel"],
            note,
        ),
        (
            "SqueezeNet Pearson r, val",
            PAPER_02["val_pearson"],
            sq["val"]["pearson"],
            note + "; the paper's 'correlation'",
        ),
        ("SqueezeNet Pearson r, test", None, sq["test"]["pearson"], "the paper reports none"),
        (
            "SqueezeNet Pearson r, probability-weighted (val / test)",
            None,
            f"{_fmt(sq['val']['pearson_expected'])} / {_fmt(sq['test']['pearson_expected'])}",
            "beyond the paper",
        ),
    ]
    names = {
        "rnn_imu": "IMU LSTM",
        "cnn_lstm": "CNN+LSTM",
        "squeezenet_lstm": "SqueezeNet+LSTM",
        "squeezenet_lstm_pretrained": "SqueezeNet+LSTM (pre-trained)",
        "svr": "SVR",
    }
    for k, d in base.items():
        p = PAPER_02.get(k, {})
        seeds = d["val"]["seeds"]
        spread = f"; spread over {seeds} seeds {_fmt(d['val']['pearson_spread'])} / " + _fmt(
            d["test"]["pearson_spread"]
        )
        rows.append(
            (
                f"{names.get(k, k)} Pearson r (val / test)",
                p.get("pearson"),
                f"{_fmt(d['val']['pearson'])} / {_fmt(d['test']['pearson'])}",
                note + (spread if seeds > 1 else ""),
            )
        )
        rows.append(
            (
                f"{names.get(k, k)} relative RMSE (val / test)",
                p.get("rmse_rel"),
                f"{_fmt(d['val']['rmse_rel'])} / {_fmt(d['test']['rmse_rel'])}",
                note,
            )
        )
    o = m.get("other_label")
    if o is not None:
        osq = o["squeezenet"]
        rows.append(
            (
                f"SqueezeNet Pearson r on the {o['label']} label (val / test)",
                None,
                f"{_fmt(osq['val']['pearson'])} / {_fmt(osq['test']['pearson'])}",
                "the other label, shorter training",
            )
        )
        for k, d in o["baselines"].items():
            rows.append(
                (
                    f"{names.get(k, k)} Pearson r on the {o['label']} label (val / test)",
                    None,
                    f"{_fmt(d['val']['pearson'])} / {_fmt(d['test']['pearson'])}",
                    "the other label",
                )
            )
    for run, gap in m["train_val_gap"].items():
        paper_gap = round(PAPER_02["train_accuracy"] - PAPER_02["val_accuracy"], 3)
        rows.append(
            (
                f"train-validation accuracy gap: {run}",
                paper_gap if run.startswith("paper") else None,
                gap,
                note,
            )
        )
    return [{"quantity": q, "paper": p, "ours": o, "note": n} for q, p, o, n in rows]


def _fmt(x) -> str:
    return "–" if x is None or not np.isfinite(x) else f"{x:.3f}"
