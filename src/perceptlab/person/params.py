"""The knobs of notebook 04, declared once (name, per-profile default, range, help).

The full-profile budget is sized for about 25 minutes on two CPU cores with the bf16
fast path: every DONet single-task run gets ``epochs x steps_per_epoch`` = 500 optimizer
steps. The chosen triple-task configuration gets 1,000 per seed (``triple_epochs``): its
mixed batches hold each part in proportion to the training set (on the full twin 20
orientation, 9 other person and 3 non-person patches of 32), so at 500 steps its orientation
head would see 62.5 % of the orientation patches the orientation-only net sees. At 1,000 it
sees 1.25x as many, about 1.7x the posture-labelled patches of the posture-only net (the
orientation patches count as standing, as in the dataset's loader) and 2x the patches of the
person-only net (which trains on the same mix), and the three single-task nets together
still train 1,500 steps. The loss-weight grids
and the automatic weightings are probes at ``mt_epochs x steps_per_epoch`` = 300 steps
(the weighting runs are compared with the grid run of the same steps); all at
``batch_size`` 32. The torchvision backbones of Table I get a short budget
(``big_epochs``), which is reported beside their numbers.
"""

from __future__ import annotations

from perceptlab.notebook import Param, Params
from perceptlab.person.models import INPUT_SIZES

BACKBONE_NAMES = tuple(INPUT_SIZES)

DECLARED = Params(
    Param(
        "threads",
        {"tiny": 1, "full": 0},
        kind="int",
        lo=0,
        hi=256,
        help="torch CPU threads (0: torch's default)",
    ),
    Param(
        "twin_workers",
        {"tiny": 1, "full": 2},
        kind="int",
        lo=1,
        hi=64,
        help="processes rendering the twin (the result does not depend on it)",
    ),
    Param(
        "depth_mode",
        "relative",
        kind="choice",
        choices=("reference", "relative"),
        help="network input: depth / 18000 (the reference code) or relative to the patch's "
        "median depth (learns orientation ~4x faster on the twin, measured)",
    ),
    Param(
        "precision",
        "auto",
        kind="choice",
        choices=("auto", "fp32", "bf16"),
        help="accel.resolve precision: auto = bf16 autocast on AMX / AVX-512 BF16 CPUs",
    ),
    Param(
        "backbones",
        {"tiny": ["donet", "mobilenet_v2_0.25"], "full": list(BACKBONE_NAMES)},
        kind="list",
        choices=BACKBONE_NAMES,
        help="single-task baselines of Table I",
    ),
    Param(
        "mt_backbone",
        "donet",
        kind="choice",
        choices=BACKBONE_NAMES,
        help="backbone of the loss-weight grids, weighting runs and the exported net",
    ),
    Param(
        "batch_size",
        {"tiny": 16, "full": 32},
        kind="int",
        lo=3,
        hi=1024,
        help="samples per optimizer step",
    ),
    Param(
        "steps_per_epoch",
        {"tiny": 2, "full": 100},
        kind="int",
        lo=1,
        hi=100000,
        help="optimizer steps per epoch (an epoch is also one validation)",
    ),
    Param(
        "epochs",
        {"tiny": 2, "full": 5},
        kind="int",
        lo=1,
        hi=200,
        help="epochs of each single-task run of mt_backbone (full: 500 steps)",
    ),
    Param(
        "mt_epochs",
        {"tiny": 2, "full": 3},
        kind="int",
        lo=1,
        hi=200,
        help="epochs of the dual / triple loss-weight grids (probes; full: 300 steps)",
    ),
    Param(
        "triple_epochs",
        {"tiny": 2, "full": 10},
        kind="int",
        lo=1,
        hi=200,
        help="epochs of the chosen triple-task configuration and its seeds (full: 1,000 "
        "steps, two single-task budgets)",
    ),
    Param(
        "big_epochs",
        {"tiny": 1, "full": 1},
        kind="int",
        lo=1,
        hi=200,
        help="epochs of the other Table I backbones",
    ),
    Param(
        "big_steps",
        {"tiny": 2, "full": 30},
        kind="int",
        lo=1,
        hi=100000,
        help="steps per epoch of the other Table I backbones",
    ),
    Param(
        "tv_input",
        64,
        kind="int",
        lo=64,
        hi=448,
        help="input side of the torchvision nets (>= 64: last feature map >= 2x2)",
    ),
    Param(
        "lr",
        {"tiny": 1e-3, "full": 1e-3},
        kind="float",
        lo=1e-6,
        hi=1.0,
        help="Adam's initial learning rate (polynomial decay per step)",
    ),
    Param(
        "optimizer",
        "adam",
        kind="choice",
        choices=("adam", "sgd"),
        help="optimizer of every run (the paper searched both)",
    ),
    Param(
        "dual_lambdas",
        {"tiny": [0.5, 0.9], "full": [0.5, 0.8, 0.9]},
        kind="list",
        item="float",
        lo=0.0,
        hi=1.0,
        help="lambda_O of the dual-task grid (lambda_P = 1 - lambda_O)",
    ),
    Param(
        "n_triple_pairs",
        2,
        kind="int",
        lo=1,
        hi=20,
        help="best dual-grid (lambda_O, lambda_P) pairs entering Eq. 2 (the paper: 2)",
    ),
    Param(
        "triple_lambdas_i",
        {"tiny": [0.3], "full": [0.05, 0.5]},
        kind="list",
        item="float",
        lo=0.0,
        hi=1.0,
        help="lambda_I values of Eq. 2",
    ),
    Param(
        "n_seeds",
        {"tiny": 2, "full": 3},
        kind="int",
        lo=1,
        hi=20,
        help="seeds of the chosen triple-task configuration (its spread is the noise)",
    ),
    Param(
        "weighting_epochs",
        {"tiny": 1, "full": 3},
        kind="int",
        lo=1,
        hi=200,
        help="epochs of the DWA / uncertainty / GradNorm runs",
    ),
    Param(
        "mc_samples",
        {"tiny": 5, "full": 20},
        kind="int",
        lo=2,
        hi=1000,
        help="dropout samples of the uncertainty estimate",
    ),
    Param(
        "targets",
        {"tiny": [25.0, 0.9, 0.97], "full": [25.0, 0.9, 0.97]},
        kind="list",
        item="float",
        help="targets: orientation MAE (deg), posture bAcc, person F1",
    ),
)


def budget_steps(S) -> dict[str, int]:
    """Optimizer steps of each kind of run under the resolved settings ``S``."""
    return {
        "single": S.epochs * S.steps_per_epoch,
        "multi": S.mt_epochs * S.steps_per_epoch,
        "triple": S.triple_epochs * S.steps_per_epoch,
        "weighting": S.weighting_epochs * S.steps_per_epoch,
        "big": S.big_epochs * S.big_steps,
    }


def budget_note(S) -> str:
    """One sentence on the budget, for the run's notes."""
    st = budget_steps(S)
    return (
        f"budget: {st['single']} steps per single-task run of {S.mt_backbone}, {st['triple']} "
        f"per seed of the chosen triple-task net, {st['multi']} per loss-weight grid "
        f"point, {st['weighting']} per automatic weighting run, {st['big']} per other "
        f"Table I run, batch {S.batch_size}; "
        f"torchvision nets at {S.tv_input}x{S.tv_input} (the paper: 224x224, up to 200 epochs)"
    )
