"""Multi-task loss weighting and gradient surgery: one small class per method over one
interface.

Paper 001 (section 3.5, Table 3) compares ten ways of balancing its two tasks; paper 000
uses fixed weights and learned uncertainties. All of them are a :class:`LossWeighting`:

>>> w = make_weighting("pcgrad", n_tasks=2, seed=0)
>>> optimizer.zero_grad()
>>> used = w.backward([loss_a, loss_b], shared_params)   # fills every .grad
>>> optimizer.step()

Layout (after LibMTL's ``weighting/``, one class per method):

* :mod:`.base`              the interface: :class:`LossWeighting`, and the two families
  :class:`LossFamily` (a total loss, one backward pass) and :class:`GradientFamily`
  (one backward pass per task; a rule combines the rows ``G`` (n_tasks, P) of the shared
  parameters' gradients);
* :mod:`.loss_methods`      Equal, Fixed, DWA, GLS, RLW, Uncertainty;
* :mod:`.gradient_methods`  GradNorm, CAGrad, GradDrop, GradVac, PCGrad;
* :mod:`.rules`             the formulas as pure functions (tested against known answers);
* :mod:`.registry`          the one name -> class table and :func:`make_weighting`;
* :mod:`.step`              :func:`weighting_step_fn`, the ``step_fn`` for ``train.fit``.

Learnable weighting parameters ("uncertainty" log-variances, "gradnorm" weights) live in
the module: add ``weighting.parameters()`` to the optimizer, or attach the weighting to
the model as a submodule (``model.weighting = w``), which also puts its buffers (DWA's
loss history, GradNorm's initial losses, GradVac's targets, the step counter that seeds
the random methods) into the model's ``state_dict``, so ``perceptlab.train.fit``
checkpoints and resumes it exactly.

Scale convention: with equal weights every method reduces to the *sum* of the task
gradients (the "equal" baseline); CAGrad's update is scaled by ``n_tasks`` accordingly.
"""

from __future__ import annotations

from perceptlab.weighting.base import GradientFamily, LossFamily, LossWeighting
from perceptlab.weighting.registry import GRADIENT_METHODS, METHODS, REGISTRY, make_weighting
from perceptlab.weighting.rules import (
    cagrad,
    dwa_weights,
    graddrop,
    gradnorm_weight_grad,
    gradvac,
    pcgrad,
)
from perceptlab.weighting.step import weighting_step_fn

__all__ = [
    "METHODS",
    "GRADIENT_METHODS",
    "REGISTRY",
    "LossWeighting",
    "LossFamily",
    "GradientFamily",
    "make_weighting",
    "weighting_step_fn",
    "dwa_weights",
    "pcgrad",
    "cagrad",
    "graddrop",
    "gradvac",
    "gradnorm_weight_grad",
]
