"""Latent Semantic Analysis by truncated SVD (paper 004, section 2.1, after [52], [36]).

The fc7 matrix X (N, 4096) of the *training* images is factorised X = U S V^T; the LSA
vector of any image x is its projection x V_k onto the first k right singular vectors, the
directions that hold most of the signal energy sum(S^2). As in classic LSA (and
scikit-learn's TruncatedSVD) X is not centred. The retained energy of k components is
sum_{i<=k} s_i^2 / sum_i s_i^2.
"""

from __future__ import annotations

import numpy as np


class LSA:
    """Truncated-SVD projection fitted on training features only.

    Parameters: ``n_components`` k. After :meth:`fit`: ``components_`` (k, D),
    ``singular_values_`` (min(N, D),) all of them, for the energy curve, and
    ``scale_`` (k,) the training std of each projected coordinate, used by
    :meth:`transform` with ``standardise=True`` to give the CNNs unit-scale inputs.
    """

    def __init__(self, n_components: int):
        if int(n_components) < 1:
            raise ValueError(f"n_components must be >= 1, got {n_components}")
        self.n_components = int(n_components)

    def fit(self, X) -> LSA:
        X = np.asarray(X, np.float64)
        if X.ndim != 2:
            raise ValueError(f"X must be (N, D), got {X.shape}")
        if self.n_components > min(X.shape):
            raise ValueError(
                f"n_components={self.n_components} exceeds min(N, D)={min(X.shape)}"
                " of the training features; lower it"
            )
        _, s, vt = np.linalg.svd(X, full_matrices=False)
        # sign convention: the largest-magnitude loading of each component is positive
        signs = np.sign(vt[np.arange(len(vt)), np.argmax(np.abs(vt), axis=1)])
        vt = vt * signs[:, None]
        self.components_ = vt[: self.n_components]
        self.singular_values_ = s
        proj = X @ self.components_.T
        self.mean_ = proj.mean(0)
        self.scale_ = np.where(proj.std(0) > 0, proj.std(0), 1.0)
        return self

    def transform(self, X, standardise: bool = True) -> np.ndarray:
        """(N, D) -> (N, k) LSA coordinates (standardised by the training mean and std)."""
        proj = np.asarray(X, np.float64) @ self.components_.T
        return ((proj - self.mean_) / self.scale_ if standardise else proj).astype(np.float32)

    def energy(self) -> np.ndarray:
        """Cumulative retained energy for 1..min(N, D) components, in [0, 1]."""
        e = self.singular_values_**2
        return np.minimum(np.cumsum(e) / e.sum(), 1.0)  # rounding can overshoot 1

    @property
    def retained_energy(self) -> float:
        return float(self.energy()[self.n_components - 1])

    @property
    def retained_energy_beyond_first(self) -> float:
        """Share of the energy outside component 1 (about the mean feature) that k keep."""
        e = self.energy()
        return float((e[self.n_components - 1] - e[0]) / max(1.0 - e[0], 1e-12))
