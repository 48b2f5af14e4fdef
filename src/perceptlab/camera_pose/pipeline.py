"""One training set of paper 004 end to end: LSA, the combined-domain model, the two
domain-specific agents and the domain-relationship agent on Methods A and B (sections
2.1-3.3). Every model keeps the epoch, and every sweep the configuration, with the lowest
Eq. 1 RMSE on a validation part of the training set (the paper picked its minima on the
test set; we do not, so our numbers are not optimistic in that way).
"""

from __future__ import annotations

import numpy as np
import torch
from sklearn.linear_model import RidgeCV

from perceptlab.camera_pose.experiment import (
    DOMAINS,
    TargetScaler,
    ckpt,
    config_name,
    config_tag,
    predict,
    score,
    split_validation,
    torch_threads,
    train_regressor,
)
from perceptlab.camera_pose.lsa import LSA
from perceptlab.camera_pose.models import (
    CombinedDomainModel,
    DomainRelationshipAgent,
    DomainSpecificAgent,
    arrange_method_a,
    arrange_method_b,
    input_grid,
)
from perceptlab.metrics import pose_rmse_eq1


def _agent_features(agent, X):
    agent.eval()
    with torch.no_grad():
        out, hid = agent(torch.as_tensor(X), return_hidden=True)
    return out.numpy(), hid.numpy()


def _standardise(train, *others):
    mu, sd = train.mean(0), train.std(0)
    sd = np.where(sd > 1e-6, sd, 1.0)
    return [((a - mu) / sd).astype(np.float32) for a in (train, *others)]


def run_set(
    name,
    F_tr,
    y_tr,
    d_tr,
    F_te,
    y_te,
    d_te,
    loc_te,
    *,
    n_components: int,
    combined_sweep,
    agent_sweep,
    relation_cfg: dict,
    train_cfg: dict,
    seed: int = 0,
    val_frac: float = 0.15,
    checkpoint_root=None,
    data_tag: str = "",
    progress: bool = False,
    threads: int | None = 1,
    stacking: str = "in_sample",
    layout: str = "grid",
    pooling: str = "max",
    agent_configs: dict | None = None,
) -> dict:
    """Train and score every model of one training set.

    F_* (N, 4096) fc7 features, y_* (N, 7) physical pose targets, d_* (N,) domain labels
    ('indoor'/'outdoor'), loc_te (N_test,) location labels. ``combined_sweep`` /
    ``agent_sweep``: lists of keyword dicts for CombinedDomainModel / DomainSpecificAgent;
    ``train_cfg``: epochs, batch_size, optimizer and optionally lr, weight_decay,
    input_noise (see :func:`experiment.train_regressor`). ``layout`` ("grid" | "row") and
    ``pooling`` ("max" | "none"): how every network reads its input (see
    :mod:`.models`). ``stacking``: ``"in_sample"`` (the paper's reading: agents and
    relationship agent learn from the same images, so the relationship agent sees the
    agents' over-confident training-set outputs) or ``"holdout"`` (each domain's training
    images are halved: the agents learn from one half, the relationship agent from the
    agents' outputs on the other half). ``agent_configs``: one agent configuration per
    domain instead of ``agent_sweep``. ``seed`` sets the validation part, the initial
    weights, the batch order and the input noise. Returns LSA, per-config and per-model
    scores (see :func:`experiment.score`), the yardsticks, the training curves of the
    chosen models (``curves``) and the best model's name.
    """
    kw = dict(locals())
    del kw["threads"]
    with torch_threads(threads):
        return _run_set(**kw)


def _run_set(
    name,
    F_tr,
    y_tr,
    d_tr,
    F_te,
    y_te,
    d_te,
    loc_te,
    *,
    n_components,
    combined_sweep,
    agent_sweep,
    relation_cfg,
    train_cfg,
    seed,
    val_frac,
    checkpoint_root,
    data_tag,
    progress,
    stacking,
    layout,
    pooling,
    agent_configs,
):
    if stacking not in ("in_sample", "holdout"):
        raise ValueError(f"stacking must be 'in_sample' or 'holdout', got {stacking!r}")
    d_tr, d_te = np.asarray(d_tr), np.asarray(d_te)
    rng = np.random.default_rng(seed)
    val = split_validation(d_tr, val_frac, rng)
    fit_ = ~val
    lsa = LSA(n_components).fit(F_tr[fit_])
    grid = input_grid(n_components, layout)
    X_fit, X_val, X_te = (lsa.transform(F) for F in (F_tr[fit_], F_tr[val], F_te))
    scaler = TargetScaler().fit(y_tr[fit_])
    s_fit, s_val, s_te = (scaler.transform(y) for y in (y_tr[fit_], y_tr[val], y_te))
    tag = dict(set=name, data=data_tag, k=n_components, layout=layout, seed=seed, **train_cfg)
    # rows of the fit part the agents learn from; the relationship agent learns from `rel`
    if stacking == "holdout":
        agent_rows = split_validation(d_tr[fit_], 0.5, np.random.default_rng(seed + 7))
        rel_rows = ~agent_rows
        tag["stacking"] = stacking
    else:
        agent_rows = rel_rows = np.ones(int(fit_.sum()), bool)

    def train(model_cls, args, X, y, Xv, yv, label, cfg):
        torch.manual_seed(seed)  # the initial weights depend on the seed only
        cfg = {"pooling": pooling, **cfg}
        model = model_cls(*args, **cfg)
        cdir = ckpt(checkpoint_root, name, f"{label}_{config_tag(**tag, label=label, **cfg)}")
        return train_regressor(
            model,
            X,
            y,
            Xv,
            yv,
            seed=seed,
            checkpoint_dir=cdir,
            progress=progress,
            desc=f"{name} {label}",
            **train_cfg,
        )

    def scored(pred_std):
        return score(s_te, pred_std, y_te, scaler.inverse(pred_std), d_te, loc_te)

    res = {
        "lsa": lsa,
        "grid": grid,
        "n_train": int(len(y_tr)),
        "n_val": int(val.sum()),
        "stacking": stacking,
        "seed": seed,
        "combined": [],
        "agents": {},
        "curves": {},
    }
    # --- yardsticks, not in the paper: the pooled training mean (RMSE near 1 on
    # standardised targets), each domain's own training mean (a constant that knows the
    # domain: what a combined model must beat indoors), and a ridge regression on the
    # same LSA vectors (a linear read-out of the features)
    ridge = RidgeCV(alphas=np.logspace(-2, 4, 13)).fit(X_fit, s_fit)
    dom_mean = np.zeros_like(s_te)
    for dom in DOMAINS:
        dom_mean[d_te == dom] = s_fit[d_tr[fit_] == dom].mean(0)
    res["baselines"] = {
        "mean": scored(np.zeros_like(s_te)),
        "domain_mean": scored(dom_mean),
        "ridge": scored(ridge.predict(X_te).astype(np.float32)),
    }
    # --- combined-domain single model (section 2.1.1), one run per configuration
    best_val = np.inf
    for cfg in combined_sweep:
        r = train(CombinedDomainModel, (grid,), X_fit, s_fit, X_val, s_val, "combined", cfg)
        entry = {
            "config": cfg,
            "name": config_name(cfg),
            "val_rmse": r.val_rmse,
            "best_epoch": r.best_epoch,
            "epochs": {"rotation": r.rotation_epoch, "translation": r.translation_epoch},
            "history": r.history,
            "score": scored(predict(r.model, X_te)),
        }
        res["combined"].append(entry)
        if entry["val_rmse"] < best_val:
            best_val, res["single"] = entry["val_rmse"], entry
    res["curves"]["single"] = res["single"]["history"]
    # --- domain-specific agents (section 2.1.2), each on its own domain only
    agents = {}
    for dom in DOMAINS:
        m_fit, m_val = (d_tr[fit_] == dom) & agent_rows, d_tr[val] == dom
        dscale = TargetScaler().fit(y_tr[fit_][m_fit])
        best = None
        for cfg in agent_sweep if agent_configs is None else [agent_configs[dom]]:
            r = train(
                DomainSpecificAgent,
                (grid,),
                X_fit[m_fit],
                dscale.transform(y_tr[fit_][m_fit]),
                X_val[m_val],
                dscale.transform(y_tr[val][m_val]),
                f"agent_{dom}",
                cfg,
            )
            if best is None or r.val_rmse < best[0]:
                best = (r.val_rmse, r.model, cfg, r)
        agents[dom] = best[1]
        res["agents"][dom] = {
            "config": best[2],
            "name": config_name(best[2]),
            "val_rmse": best[0],
            "epochs": {
                "rotation": best[3].rotation_epoch,
                "translation": best[3].translation_epoch,
            },
        }
        res["curves"][f"agent_{dom}"] = best[3].history
    # --- domain-relationship agent on Methods A and B
    feats = {
        k: [_agent_features(agents[d], X) for d in DOMAINS]
        for k, X in (("fit", X_fit[rel_rows]), ("val", X_val), ("test", X_te))
    }
    for method, arrange, idx in (
        ("ensemble_a", arrange_method_a, 0),
        ("ensemble_b", arrange_method_b, 1),
    ):
        A = [arrange([f[idx] for f in feats[k]]).numpy() for k in ("fit", "val", "test")]
        A_fit, A_val, A_te = _standardise(*A)
        r = train(
            DomainRelationshipAgent,
            (len(DOMAINS), A_fit.shape[2]),
            A_fit,
            s_fit[rel_rows],
            A_val,
            s_val,
            method,
            relation_cfg,
        )
        res[method] = {
            "val_rmse": r.val_rmse,
            "best_epoch": r.best_epoch,
            "epochs": {"rotation": r.rotation_epoch, "translation": r.translation_epoch},
            "score": scored(predict(r.model, A_te)),
        }
        res["curves"][method] = r.history
    vals = {
        "single": res["single"]["val_rmse"],
        "ensemble_a": res["ensemble_a"]["val_rmse"],
        "ensemble_b": res["ensemble_b"]["val_rmse"],
    }
    res["best_model"] = min(vals, key=vals.get)
    return res


def run_seeds(name, *args, seeds: int, combined_sweep, agent_sweep, seed: int = 0, **kw):
    """:func:`run_set` for ``seeds`` training seeds (seed, seed + 1, ...): the first runs
    the sweeps and picks the configurations on validation, the others retrain only the
    chosen combined-model and agent configurations with their own seed (initial weights,
    batch order, input noise; the data, the sets and the validation part stay the same).
    Returns the list of results, the sweeping run first."""
    first = run_set(
        name, *args, combined_sweep=combined_sweep, agent_sweep=agent_sweep, seed=seed, **kw
    )
    runs = [first]
    chosen = [first["single"]["config"]]
    agents = {d: first["agents"][d]["config"] for d in DOMAINS}
    for s in range(seed + 1, seed + seeds):
        # one agent configuration per domain: pass both and keep each domain's own
        r = run_set(
            name, *args, combined_sweep=chosen, agent_sweep=None, seed=s, agent_configs=agents, **kw
        )
        runs.append(r)
    return runs


def compare_layouts(
    F_tr,
    y_tr,
    d_tr,
    F_te,
    y_te,
    *,
    n_components,
    config,
    train_cfg,
    variants,
    seed=0,
    val_frac=0.15,
    threads: int | None = 1,
) -> dict:
    """The combined-domain model of one configuration trained once per input variant, on
    the same LSA vectors, validation part and seed as :func:`run_set`: ``variants`` maps a
    label to ``{"layout", "pooling"}`` and optionally train_cfg overrides. Returns label ->
    ``{"history", "test_rmse", "val_rmse", "epochs"}``: the training curves that show what
    keeps a network at the mean predictor."""
    d_tr = np.asarray(d_tr)
    val = split_validation(d_tr, val_frac, np.random.default_rng(seed))
    lsa = LSA(n_components).fit(F_tr[~val])
    X_fit, X_val, X_te = (lsa.transform(F) for F in (F_tr[~val], F_tr[val], F_te))
    scaler = TargetScaler().fit(y_tr[~val])
    s_fit, s_val, s_te = (scaler.transform(y) for y in (y_tr[~val], y_tr[val], y_te))
    out = {}
    with torch_threads(threads):
        for label, v in variants.items():
            v = dict(v)
            grid = input_grid(n_components, v.pop("layout"))
            torch.manual_seed(seed)
            model = CombinedDomainModel(grid, **{**config, "pooling": v.pop("pooling")})
            r = train_regressor(model, X_fit, s_fit, X_val, s_val, seed=seed, **{**train_cfg, **v})
            p = predict(r.model, X_te)
            out[label] = {
                "history": r.history,
                "val_rmse": r.val_rmse,
                "test_rmse": pose_rmse_eq1(s_te[:, :4], p[:, :4], s_te[:, 4:], p[:, 4:])[
                    "average_rmse"
                ],
                "epochs": {"rotation": r.rotation_epoch, "translation": r.translation_epoch},
            }
    return out
