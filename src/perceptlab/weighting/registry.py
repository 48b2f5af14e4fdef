"""The one list of balancing methods: name -> class, and :func:`make_weighting`."""

from __future__ import annotations

from perceptlab.weighting.base import GradientFamily, LossWeighting
from perceptlab.weighting.gradient_methods import CAGrad, GradDrop, GradNorm, GradVac, PCGrad
from perceptlab.weighting.loss_methods import DWA, GLS, RLW, Equal, Fixed, Uncertainty

REGISTRY: dict[str, type[LossWeighting]] = {
    cls.name: cls
    for cls in (
        Equal,
        Fixed,
        DWA,
        GLS,
        RLW,
        Uncertainty,
        GradNorm,
        CAGrad,
        GradDrop,
        GradVac,
        PCGrad,
    )  # fmt: skip
}
METHODS = tuple(REGISTRY)
GRADIENT_METHODS = tuple(n for n, c in REGISTRY.items() if issubclass(c, GradientFamily))


def make_weighting(name: str, n_tasks: int, **hyper) -> LossWeighting:
    """Build a balancing method by name (one of :data:`METHODS`).

    Hyper-parameters (defaults follow paper 001 section 3.5): ``fixed``: ``weights``;
    ``dwa``: ``T=2``; ``gradnorm``: ``alpha=1.5``; ``cagrad``: ``c=0.5``; ``gradvac``:
    ``beta=0.01``; ``graddrop``: ``leak=0``; ``rlw``, ``pcgrad``, ``graddrop``, ``gradvac``:
    ``seed=0``. An argument a method does not use is rejected.
    """
    if name not in REGISTRY:
        raise ValueError(f"unknown weighting method {name!r}; choose one of {METHODS}")
    cls = REGISTRY[name]
    extra = set(hyper) - set(cls.hyper)
    if extra:
        raise ValueError(f"{name!r} does not take {sorted(extra)}")
    return cls(n_tasks, **hyper)
