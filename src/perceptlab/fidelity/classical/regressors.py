"""The regression baseline of paper 003 (section 3.2, Figures 6 and 7), with scikit-learn.

MATLAB's Regression Learner models the paper compared, and how each is rebuilt:

- ``linear``: intercept + linear terms, least squares (``fitlm``'s "linear").
- ``quadratic``: intercept + linear + squared terms, no cross terms (``fitlm``'s
  "purequadratic"), least squares.
- ``stepwise_linear``: ``stepwiselm`` from the constant model over linear terms, adding the
  term with the smallest F-test p-value below 0.05 and removing any above 0.10 (MATLAB's
  PEnter / PRemove; its default upper model with interactions is too large here).
- ``svm_linear`` / ``svm_gaussian``: ``fitrsvm`` with standardised inputs, box constraint
  iqr(y)/1.349 and epsilon iqr(y)/13.49 (MATLAB's defaults); the Gaussian kernel uses
  scikit-learn's ``gamma="scale"`` (MATLAB: KernelScale "auto", also a data-scaled width).
- ``gpr``: ``fitrgp`` -- standardised inputs, constant x squared-exponential kernel plus a
  noise term, hyper-parameters by maximum marginal likelihood (at most ``gpr_max_train``
  training points, a random subset, since exact GPR costs O(n^3)).
"""

from __future__ import annotations

import numpy as np
from scipy import stats
from sklearn.base import BaseEstimator, RegressorMixin, clone
from sklearn.gaussian_process import GaussianProcessRegressor
from sklearn.gaussian_process.kernels import RBF, ConstantKernel, WhiteKernel
from sklearn.linear_model import LinearRegression
from sklearn.pipeline import make_pipeline
from sklearn.preprocessing import FunctionTransformer, StandardScaler
from sklearn.svm import SVR

from perceptlab.metrics import correlation_eq4, pearson_r, relative_rmse, rmse

REGRESSORS = ("linear", "quadratic", "stepwise_linear", "svm_linear", "svm_gaussian", "gpr")


def _pure_quadratic(X):
    return np.hstack([X, X**2])


class StepwiseLinearRegression(RegressorMixin, BaseEstimator):
    """Forward-backward stepwise least squares with F-test p-values (MATLAB ``stepwiselm``).

    ``p_enter`` / ``p_remove``: thresholds to add / drop a term; ``max_steps`` bounds the loop.
    After fit: ``selected_`` (indices of the kept columns), ``coef_``, ``intercept_``.
    """

    def __init__(self, p_enter: float = 0.05, p_remove: float = 0.10, max_steps: int = 200):
        self.p_enter, self.p_remove, self.max_steps = p_enter, p_remove, max_steps

    @staticmethod
    def _rss(X, y, cols):
        A = np.hstack([np.ones((len(y), 1)), X[:, cols]])
        coef, *_ = np.linalg.lstsq(A, y, rcond=None)
        r = y - A @ coef
        return float(r @ r), coef

    def _p_value(self, rss_small, rss_big, n, k_big):
        dof = n - k_big - 1
        if dof <= 0 or rss_big <= 0:
            return 1.0
        F = (rss_small - rss_big) / (rss_big / dof)
        return float(stats.f.sf(max(F, 0.0), 1, dof))

    def fit(self, X, y):
        X, y = np.asarray(X, float), np.asarray(y, float)
        n, d = X.shape
        sel: list[int] = []
        rss, _ = self._rss(X, y, sel)
        for _ in range(self.max_steps):
            changed = False
            cands = [j for j in range(d) if j not in sel]
            if cands and len(sel) + 2 < n:
                trials = [(self._rss(X, y, sel + [j])[0], j) for j in cands]
                best_rss, best_j = min(trials)
                if self._p_value(rss, best_rss, n, len(sel) + 1) < self.p_enter:
                    sel.append(best_j)
                    rss, changed = best_rss, True
            if len(sel) > 1:  # drop the worst term if it is no longer significant
                drops = [(self._rss(X, y, [c for c in sel if c != j])[0], j) for j in sel]
                worst_rss, worst_j = min(drops)
                if self._p_value(worst_rss, rss, n, len(sel)) > self.p_remove:
                    sel.remove(worst_j)
                    rss, changed = worst_rss, True
            if not changed:
                break
        _, coef = self._rss(X, y, sel)
        self.selected_ = np.array(sel, int)
        self.intercept_, self.coef_ = float(coef[0]), coef[1:]
        return self

    def predict(self, X):
        X = np.asarray(X, float)
        return self.intercept_ + X[:, self.selected_] @ self.coef_


class SubsampledRegressor(RegressorMixin, BaseEstimator):
    """Fit ``estimator`` on at most ``max_train`` rows drawn with ``seed`` (for exact GPR)."""

    def __init__(self, estimator, max_train: int = 1500, seed: int = 0):
        self.estimator, self.max_train, self.seed = estimator, max_train, seed

    def fit(self, X, y):
        X, y = np.asarray(X), np.asarray(y)
        idx = np.arange(len(y))
        if len(y) > self.max_train:
            idx = np.sort(
                np.random.default_rng(self.seed).choice(len(y), self.max_train, replace=False)
            )
        self.estimator_ = clone(self.estimator).fit(X[idx], y[idx])
        return self

    def predict(self, X):
        return self.estimator_.predict(X)


def make_regressor(name: str, y_train=None, seed: int = 0, gpr_max_train: int = 1500):
    """A fresh scikit-learn estimator for one of ``REGRESSORS`` (see the module docstring)."""
    if name not in REGRESSORS:
        raise ValueError(f"parameter 'name' must be one of {REGRESSORS}, got {name!r}")
    if name == "linear":
        return LinearRegression()
    if name == "quadratic":
        return make_pipeline(FunctionTransformer(_pure_quadratic), LinearRegression())
    if name == "stepwise_linear":
        return StepwiseLinearRegression()
    if name in ("svm_linear", "svm_gaussian"):
        iqr = float(np.subtract(*np.percentile(y_train, [75, 25]))) if y_train is not None else 1.0
        iqr = iqr if iqr > 0 else 1.0
        kernel = "linear" if name == "svm_linear" else "rbf"
        return make_pipeline(
            StandardScaler(),
            SVR(kernel=kernel, C=iqr / 1.349, epsilon=iqr / 13.49, gamma="scale", max_iter=200000),
        )
    kernel = ConstantKernel(1.0) * RBF(length_scale=10.0) + WhiteKernel(1.0)
    gpr = GaussianProcessRegressor(kernel=kernel, normalize_y=True, random_state=seed)
    return SubsampledRegressor(make_pipeline(StandardScaler(), gpr), gpr_max_train, seed)


def compare_regressors(
    X_train, y_train, X_val, y_val, names=REGRESSORS, seed: int = 0, progress: bool = False
) -> dict:
    """Fit each model on the training split; validation RMSE (Eq. 2) per name (Figure 7)."""
    out = {}
    it = names
    if progress:
        from tqdm.auto import tqdm

        it = tqdm(names, desc="regressors")
    for name in it:
        model = make_regressor(name, y_train, seed).fit(X_train, y_train)
        out[name] = rmse(y_val, model.predict(X_val))
    return out


def score_predictions(y, y_hat) -> dict:
    """RMSE (Eq. 2), relative RMSE (Eq. 3), correlation as printed (Eq. 4) and Pearson's r.

    The two correlations are NaN when either signal is constant (they are undefined).
    """
    out = {"rmse": rmse(y, y_hat), "rmse_rel": relative_rmse(y, y_hat)}
    constant = np.ptp(np.asarray(y, float)) == 0 or np.ptp(np.asarray(y_hat, float)) == 0
    out["correlation_eq4"] = float("nan") if constant else correlation_eq4(y, y_hat)
    out["pearson"] = float("nan") if constant else pearson_r(y, y_hat)
    return out


def contiguous_splits(flight_id, val_frac: float = 0.2, test_frac: float = 0.2):
    """Boolean masks (train, val, test) that never interleave neighbouring frames.

    With 3 or more flights: whole flights (the last for test, the one before for
    validation, the rest for training). With fewer: each flight is cut into three
    contiguous blocks of time, first ``1 - val - test`` train, then validation, then test.
    ``flight_id`` (N,) int, frames of a flight in time order.
    """
    fid = np.asarray(flight_id)
    ids = np.unique(fid)
    if len(ids) >= 3:
        return ~np.isin(fid, ids[-2:]), fid == ids[-2], fid == ids[-1]
    train, val, test = (np.zeros(len(fid), bool) for _ in range(3))
    for f in ids:
        idx = np.flatnonzero(fid == f)
        a = int(round(len(idx) * (1 - val_frac - test_frac)))
        b = int(round(len(idx) * (1 - test_frac)))
        train[idx[:a]], val[idx[a:b]], test[idx[b:]] = True, True, True
    return train, val, test
