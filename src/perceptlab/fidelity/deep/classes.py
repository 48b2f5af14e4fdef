"""Error rates as classes: equal-frequency levels chosen on the training split (003 §3.4).

The paper posed error-rate prediction as classification, "discretizing the error rates
into levels that were selected in order to balance the number of training datapoints in
each level", with 3 to 128 levels (16 for its best SqueezeNet). :class:`EqualFrequencyBins`
does exactly that and maps each level back to a representative error rate (the median of
its training labels), so a class prediction can be scored with the regression metrics of
section 3.1 (RMSE, relative RMSE, correlation) as well as with accuracy (Eq. 5).
"""

from __future__ import annotations

import numpy as np

__all__ = ["EqualFrequencyBins", "N_BINS_RANGE", "expected_rate"]

N_BINS_RANGE = (3, 128)  # the range the paper tried


class EqualFrequencyBins:
    """K error-rate levels holding about the same number of training labels each.

    Parameters
    ----------
    n_bins : int
        K, in [3, 128] (section 3.4); ``allow_any=True`` lifts the range (the CNN-LSTM
        baseline of section 3.5.1 uses 100 bins, which is inside it anyway).

    Attributes after ``fit(y_train)``
    ---------------------------------
    edges_ : (K - 1,) float64, increasing inner edges; class k is
        ``edges_[k-1] <= y < edges_[k]`` (class 0 and K-1 are open-ended).
    representatives_ : (K,) float64, the median training label of each class (a class with
        no training label, possible only under heavy ties, gets the mean of its edges).
    counts_ : (K,) int, training labels per class.
    """

    def __init__(self, n_bins: int = 16, allow_any: bool = False):
        lo, hi = (2, None) if allow_any else N_BINS_RANGE
        if (
            isinstance(n_bins, bool)
            or not isinstance(n_bins, int | np.integer)
            or n_bins < lo
            or (hi is not None and n_bins > hi)
        ):
            raise ValueError(
                f"parameter 'n_bins' must be an integer in [{lo}, {hi}], got {n_bins!r}"
            )
        self.n_bins = int(n_bins)

    def fit(self, y_train) -> EqualFrequencyBins:
        """Choose the edges from training labels ``y_train`` (N,) (m/s); needs N >= K."""
        y = np.sort(np.asarray(y_train, dtype=np.float64).ravel())
        if not np.all(np.isfinite(y)):
            raise ValueError("training labels contain NaN or inf")
        K, n = self.n_bins, len(y)
        if n < K:
            raise ValueError(f"parameter 'n_bins'={K} needs at least {K} training labels, got {n}")
        # edge k sits between the (k n / K)-th and the next sorted label: k/K of the data below
        cut = (np.arange(1, K) * n) // K
        self.edges_ = 0.5 * (y[cut - 1] + y[cut])
        cls = self.transform(y)
        self.counts_ = np.bincount(cls, minlength=K)
        reps = np.empty(K)
        padded = np.concatenate([[y[0]], self.edges_, [y[-1]]])
        for k in range(K):
            members = y[cls == k]
            reps[k] = np.median(members) if len(members) else 0.5 * (padded[k] + padded[k + 1])
        self.representatives_ = reps
        return self

    def _check(self):
        if not hasattr(self, "edges_"):
            raise RuntimeError("EqualFrequencyBins used before fit")

    def transform(self, y) -> np.ndarray:
        """Class index (N,) int64 in [0, K) of each error rate ``y`` (N,)."""
        self._check()
        return np.searchsorted(self.edges_, np.asarray(y, dtype=np.float64), side="right")

    def inverse_transform(self, classes) -> np.ndarray:
        """Representative error rate (N,) float64 of each class index."""
        self._check()
        c = np.asarray(classes)
        if c.size and (c.min() < 0 or c.max() >= self.n_bins):
            raise ValueError(
                f"class indices must lie in [0, {self.n_bins}), got [{c.min()}, {c.max()}]"
            )
        return self.representatives_[c]

    @property
    def chance_accuracy(self) -> float:
        """1/K: the accuracy of guessing a class uniformly at random."""
        return 1.0 / self.n_bins


def expected_rate(probabilities, representatives) -> np.ndarray:
    """Probability-weighted error rate ``sum_k p_k r_k``, (N, K) x (K,) -> (N,).

    An alternative to the arg-max class for mapping a classifier back to m/s; smoother,
    and not in the paper (which scored class predictions).
    """
    p = np.asarray(probabilities, dtype=np.float64)
    return p @ np.asarray(representatives, dtype=np.float64)
