"""Tables 1 and 2 of paper 004 rebuilt from :func:`pipeline.run_set` results, and the
paper's claims checked on them."""

from __future__ import annotations

import numpy as np

from perceptlab.camera_pose.experiment import DOMAINS, PAPER_TABLE1, PAPER_TABLE2

MODELS = ("single", "ensemble_a", "ensemble_b")
MODEL_NAMES = {
    "single": "combined-domain single model",
    "ensemble_a": "ensemble CNN (Method A)",
    "ensemble_b": "ensemble CNN (Method B)",
}
IMBALANCE_TOLERANCE = 1.25  # "keeps its accuracy": worst imbalanced set within 25% of Set 1


def set_metrics(res: dict) -> dict:
    """The metrics.json block of one set: the three RMSEs, per-domain medians of the best
    model (chosen on validation), and every model's scores without the raw errors."""
    best = res[res["best_model"]]["score"]
    out = {
        "single_model_rmse": res["single"]["score"]["rmse"],
        "ensemble_a_rmse": res["ensemble_a"]["score"]["rmse"],
        "ensemble_b_rmse": res["ensemble_b"]["score"]["rmse"],
        "mean_baseline_rmse": res["baselines"]["mean"],
        "ridge_baseline_rmse": res["baselines"]["ridge"],
        "best_model": res["best_model"],
        "n_train": res["n_train"],
        "n_val": res["n_val"],
        "lsa_energy": res["lsa"].retained_energy,
        "lsa_energy_beyond_first": res["lsa"].retained_energy_beyond_first,
        "combined_config": res["single"]["name"],
        "agent_configs": {d: res["agents"][d]["name"] for d in DOMAINS},
    }
    for dom in DOMAINS:
        out[dom] = {
            k: best["domains"][dom][k]
            for k in ("median_translation_error_m", "median_rotation_error_deg")
        }
    out["locations"] = {loc: {k: v for k, v in s.items()} for loc, s in best["locations"].items()}
    out["models"] = {
        m: {
            k: res[m]["score"][k]
            for k in ("rmse", "rotation_rmse", "translation_rmse", "physical", "domains")
        }
        for m in MODELS
    }
    out["physical_rmse"] = {m: res[m]["score"]["physical"] for m in MODELS}
    return out


def table1_rows(results: dict) -> list[dict]:
    """Table 1: combined-domain model, test Eq. 1 RMSE per set and configuration."""
    rows = []
    for name, res in results.items():
        seen = set()
        for entry in res["combined"]:
            cfg, label = entry["config"], entry["name"]
            if label in seen:  # a sweep variant of a configuration already listed: say which
                label += (
                    f" filters {'-'.join(map(str, cfg.get('rot_filters', ())))}/"
                    f"{'-'.join(map(str, cfg.get('trans_filters', ())))} size "
                    f"{'x'.join(map(str, cfg.get('filter_size', (2, 2))))}"
                )
            seen.add(entry["name"])
            rows.append(
                {
                    "quantity": f"Table 1 {name} {label} (combined, test RMSE)",
                    "paper": PAPER_TABLE1[name].get(entry["name"]),
                    "ours": round(entry["score"]["rmse"], 3),
                    "note": f"val RMSE {entry['val_rmse']:.3f}; filter size "
                    f"{list(entry['config'].get('filter_size', (2, 2)))}, counts rot "
                    f"{list(entry['config'].get('rot_filters', ()))} / trans "
                    f"{list(entry['config'].get('trans_filters', ()))}",
                }
            )
    return rows


def table2_rows(results: dict, note: str) -> list[dict]:
    """Table 2: minimum average RMSE of the three approaches per set."""
    rows = []
    for name, res in results.items():
        for model, paper in zip(MODELS, PAPER_TABLE2[name]):
            rows.append(
                {
                    "quantity": f"Table 2 {name} {MODEL_NAMES[model]} (Eq. 1 avg RMSE)",
                    "paper": paper,
                    "ours": round(res[model]["score"]["rmse"], 3),
                    "note": note,
                }
            )
    return rows


def check_claims(results: dict) -> list[dict]:
    """The paper's three claims of section 3.3 tested on our results."""
    r = {s: {m: results[s][m]["score"]["rmse"] for m in MODELS} for s in results}
    sets = list(r)
    b_vs_single = [r[s]["ensemble_b"] < r[s]["single"] for s in sets]
    b_vs_a = [r[s]["ensemble_b"] < r[s]["ensemble_a"] for s in sets]
    claims = [
        {
            "claim": "Method B beats the combined-domain single model on every set",
            "reproduced": bool(all(b_vs_single)),
            "evidence": "; ".join(
                f"{s}: B {r[s]['ensemble_b']:.3f} vs single {r[s]['single']:.3f}" for s in sets
            ),
        },
        {
            "claim": "Method B beats Method A on every set",
            "reproduced": bool(all(b_vs_a)),
            "evidence": "; ".join(
                f"{s}: B {r[s]['ensemble_b']:.3f} vs A {r[s]['ensemble_a']:.3f}" for s in sets
            ),
        },
    ]
    if {"set1", "set2", "set3"} <= set(r):
        worst = max(r["set2"]["ensemble_b"], r["set3"]["ensemble_b"]) / r["set1"]["ensemble_b"]
        worst_single = max(r["set2"]["single"], r["set3"]["single"]) / r["set1"]["single"]
        # a model as poor as the training mean is "stable" for free: ask for skill as well
        skill = [r[s]["ensemble_b"] < results[s]["baselines"]["mean"] for s in sets]
        claims.append(
            {
                "claim": "the ensemble keeps its accuracy when the domains are imbalanced "
                f"(Method B's worst of Sets 2/3 within {IMBALANCE_TOLERANCE:.2f}x of Set 1, "
                "and better than the training-mean predictor on every set)",
                "reproduced": bool(worst <= IMBALANCE_TOLERANCE and all(skill)),
                "evidence": f"Method B worst/Set 1 = {worst:.2f} (paper 0.137/0.131 = 1.05); "
                f"single model {worst_single:.2f} (paper 0.548/0.474 = 1.16); "
                "B vs mean predictor: "
                + ", ".join(
                    f"{s} {r[s]['ensemble_b']:.3f}/{results[s]['baselines']['mean']:.3f}"
                    for s in sets
                ),
            }
        )
    return claims


def errors_by_location(res: dict, model: str, locations) -> dict:
    """Location -> (translation errors m, rotation errors deg) of one model on the test set."""
    e = res[model]["score"]["errors"]
    locs = np.asarray(locations)
    return {
        loc: (e["translation_m"][locs == loc], e["rotation_deg"][locs == loc])
        for loc in dict.fromkeys(locs.tolist())
    }
