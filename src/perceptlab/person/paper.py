"""Paper 000's numbers and the checks of its claims on whatever data the notebook ran."""

from __future__ import annotations

import numpy as np

# Table I (test sets): orientation MAE [deg], posture bAcc, person F1
TABLE_I = {
    "donet": (5.211, 0.9242, 0.9962),
    "mobilenet_v2_0.25": (5.256, 0.9201, 0.9983),
    "mobilenet_v2_1.0": (4.601, 0.9488, 0.9990),
    "efficientnet_b0": (4.729, 0.9483, 0.9986),
    "resnet18": (5.344, 0.9347, 0.9970),
    "resnet34": (5.031, 0.9422, 0.9969),
    "resnet50": (4.771, 0.9433, 0.9978),
    "resnext50": (4.728, 0.9485, 0.9982),
}
# Table I's asterisks: (backbone, task) whose best run used SGD rather than Adam
TABLE_I_SGD = {
    ("donet", "orientation"),
    ("donet", "posture"),
    ("donet", "person"),
    ("resnet34", "posture"),
    ("resnext50", "posture"),
}
# section V-E: the selected triple-task networks (person F1 only in Fig. 8, not in the text)
TRIPLE = {
    "donet": {"orientation_mae_deg": 5.625, "posture_bacc": 0.9487},
    "mobilenet_v2_0.25": {"orientation_mae_deg": 5.608, "posture_bacc": 0.9509},
    "mobilenet_v2_1.0": {"posture_bacc": 0.9624},
}
KEYS = ("orientation_mae_deg", "posture_bacc", "person_f1")
HIGHER_BETTER = {"orientation_mae_deg": False, "posture_bacc": True, "person_f1": True}


def ranks(table: dict, key: str) -> dict[str, int]:
    """1 = best backbone on ``key`` (Table I's per-task ranking)."""
    names = [n for n in table if table[n].get(key) is not None]
    vals = np.array([table[n][key] for n in names], float)
    order = np.argsort(-vals if HIGHER_BETTER[key] else vals, kind="stable")
    return {names[i]: r + 1 for r, i in enumerate(order)}


def gain_claim(single: dict, triple: dict, key: str, claim: str) -> dict:
    """'multi-task improves <task>': reproduced if it improves for most compared backbones."""
    both = [b for b in triple if b in single and triple[b].get(key) is not None]
    better = [
        b
        for b in both
        if (triple[b][key] > single[b][key]) == HIGHER_BETTER[key]
        and triple[b][key] != single[b][key]
    ]
    ev = "; ".join(f"{b}: single {single[b][key]:.4g} -> triple {triple[b][key]:.4g}" for b in both)
    return {
        "claim": claim,
        "reproduced": (len(better) * 2 > len(both)) if both else None,
        "evidence": ev or "no backbone trained both ways",
    }


def on_par_claim(single: dict, triple: dict, rel_tol: float = 0.1) -> dict:
    """'orientation stays on par (no clear gain)': every triple MAE within rel_tol of single."""
    key = "orientation_mae_deg"
    both = [b for b in triple if b in single]
    rel = {b: (triple[b][key] - single[b][key]) / single[b][key] for b in both}
    ev = "; ".join(
        f"{b}: {single[b][key]:.1f} -> {triple[b][key]:.1f} deg ({100 * r:+.0f}%)"
        for b, r in rel.items()
    )
    return {
        "claim": "triple-task orientation estimation stays on par with the single-task "
        f"baseline (within {100 * rel_tol:.0f}%), without a clear improvement",
        "reproduced": all(abs(r) <= rel_tol for r in rel.values()) if rel else None,
        "evidence": ev,
    }


def rank_sum_of(rows: dict) -> dict[str, float]:
    """Sum of per-task ranks of a few candidate results (e.g. the epoch choices)."""
    total = {k: 0.0 for k in rows}
    for key in KEYS:
        r = ranks({k: v for k, v in rows.items()}, key)
        for k in total:
            total[k] += r.get(k, len(rows))
    return total
