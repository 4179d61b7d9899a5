"""Where models fail: the statistics of the paper's appendix "Model error correlations".

Given, for each model m and each analysis frame f, the model's multi-view consistency error
``eps[m][f]`` (one metric at a time) and a scene descriptor vector ``x_f``:

* **failure labels** ``D[m][f]``: 1 when ``eps[m][f]`` is in the top 30 % of model m's errors
  (the threshold is chosen per model, by rank, so exactly ``round(0.3 N)`` frames fail);
* **Spearman** rank correlation of each feature with each model's failure label;
* **AUC** of an L1-regularised logistic regression predicting ``D[m]`` from all features,
  **cross-validated** (out-of-fold predictions; folds are contiguous time blocks per session, so
  neighbouring, nearly identical frames never sit on both sides of a split);
* pairwise **Jaccard** similarity of the models' failure sets;
* the **consensus failure count** ``k_f = sum_m D[m][f]`` and its distribution;
* per-frame **Pearson** correlation of the models' error signals;
* **joint-error correlation** matrices (per joint error signals of one model).

The analysis set is the frames every model scored; nothing else is filtered.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Mapping

import numpy as np
from scipy import stats as _st

from caltennis_data._optional import require_package

__all__ = [
    "failure_labels",
    "spearman_table",
    "cross_validated_auc",
    "jaccard_matrix",
    "consensus_failure_counts",
    "pearson_matrix",
    "FailureAnalysis",
    "analyze_failures",
    "roc_auc",
]


def failure_labels(errors: np.ndarray, top_fraction: float = 0.3) -> np.ndarray:
    """Boolean (N,): the ``round(top_fraction * N)`` largest errors (ties broken by order)."""
    e = np.asarray(errors, dtype=float)
    if e.ndim != 1 or e.size == 0:
        raise ValueError(f"errors must be a non-empty 1-D array, got shape {e.shape}")
    if not np.all(np.isfinite(e)):
        raise ValueError(f"errors contain {int((~np.isfinite(e)).sum())} non-finite values; drop those frames first")
    if not 0.0 < top_fraction < 1.0:
        raise ValueError(f"top_fraction must be in (0, 1), got {top_fraction}")
    n_fail = int(round(top_fraction * e.size))
    out = np.zeros(e.size, dtype=bool)
    out[np.argsort(-e, kind="stable")[:n_fail]] = True
    return out


def spearman_table(features: Mapping[str, np.ndarray], labels: np.ndarray) -> dict[str, float]:
    """Spearman r_s of each feature with a binary label (NaN for a constant feature)."""
    out = {}
    for name, x in features.items():
        x = np.asarray(x, float)
        ok = np.isfinite(x)
        if ok.sum() < 3 or np.ptp(x[ok]) == 0 or labels[ok].all() or not labels[ok].any():
            out[name] = float("nan")
            continue
        out[name] = float(_st.spearmanr(x[ok], labels[ok]).statistic)
    return out


def roc_auc(scores: np.ndarray, labels: np.ndarray) -> float:
    """Area under the ROC curve by the Mann-Whitney rank statistic (ties count one half)."""
    y = np.asarray(labels, bool)
    n1, n0 = int(y.sum()), int((~y).sum())
    if n1 == 0 or n0 == 0:
        return float("nan")
    r = _st.rankdata(scores)
    return float((r[y].sum() - n1 * (n1 + 1) / 2) / (n1 * n0))


def cross_validated_auc(
    X: np.ndarray, y: np.ndarray, groups: np.ndarray | None = None, folds: int = 5, C: float = 1.0, seed: int = 0
) -> tuple[float, np.ndarray]:
    """Out-of-fold AUC of an L1-regularised logistic regression, and the mean |coefficient| per feature.

    Features are standardised inside each training fold. ``groups`` (N,) keeps correlated frames
    in one fold (default: 5 contiguous blocks of the frame order).
    """
    sklearn_lm = require_package(
        "sklearn.linear_model", "stats", pip_name="scikit-learn", purpose="the failure analysis' logistic regression"
    )
    X = np.asarray(X, float)
    y = np.asarray(y, bool)
    n = len(y)
    if groups is None:
        groups = np.minimum((np.arange(n) * folds) // max(n, 1), folds - 1)
    uniq = np.unique(groups)
    if len(uniq) < 2 or y.all() or not y.any():
        return float("nan"), np.full(X.shape[1], np.nan)
    rng = np.random.default_rng(seed)
    fold_of_group = dict(zip(uniq, rng.permutation(np.arange(len(uniq)) % min(folds, len(uniq)))))
    fold = np.array([fold_of_group[g] for g in groups])
    oof = np.full(n, np.nan)
    coefs = []
    for k in np.unique(fold):
        tr, te = fold != k, fold == k
        if y[tr].all() or not y[tr].any():
            continue
        mu, sd = X[tr].mean(0), X[tr].std(0)
        sd = np.where(sd > 0, sd, 1.0)
        model = _l1_logistic(sklearn_lm, C, seed)
        model.fit((X[tr] - mu) / sd, y[tr])
        oof[te] = model.decision_function((X[te] - mu) / sd)
        coefs.append(np.abs(model.coef_[0]))
    ok = np.isfinite(oof)
    return roc_auc(oof[ok], y[ok]), (np.mean(coefs, 0) if coefs else np.full(X.shape[1], np.nan))


def _l1_logistic(sklearn_lm, C: float, seed: int):
    """An L1 logistic regression on any scikit-learn >= 1.2 (1.8 replaced ``penalty`` by ``l1_ratio``).

    liblinear shuffles its coordinates; ``random_state`` makes that its own seed, not numpy's global
    state, so the same inputs give the same coefficients on every run."""
    import sklearn

    major, minor = (int(p) for p in sklearn.__version__.split(".")[:2])
    if (major, minor) >= (1, 8):
        return sklearn_lm.LogisticRegression(C=C, l1_ratio=1.0, solver="liblinear", max_iter=1000, random_state=seed)
    return sklearn_lm.LogisticRegression(penalty="l1", C=C, solver="liblinear", max_iter=1000, random_state=seed)


def jaccard_matrix(labels: Mapping[str, np.ndarray]) -> dict[str, dict[str, float]]:
    """Pairwise Jaccard |A ∩ B| / |A ∪ B| of failure sets."""
    names = list(labels)
    out: dict[str, dict[str, float]] = {a: {} for a in names}
    for a in names:
        for b in names:
            inter = np.logical_and(labels[a], labels[b]).sum()
            union = np.logical_or(labels[a], labels[b]).sum()
            out[a][b] = float(inter / union) if union else float("nan")
    return out


def consensus_failure_counts(labels: Mapping[str, np.ndarray]) -> dict[int, float]:
    """Distribution of k_f = number of models failing on a frame: {k: fraction of frames}."""
    stack = np.stack([np.asarray(v, bool) for v in labels.values()])
    k = stack.sum(0)
    return {int(i): float((k == i).mean()) for i in range(stack.shape[0] + 1)}


def pearson_matrix(signals: Mapping[str, np.ndarray]) -> dict[str, dict[str, float]]:
    """Pearson correlation between every pair of equally long signals (NaN when constant)."""
    names = list(signals)
    out: dict[str, dict[str, float]] = {a: {} for a in names}
    for a in names:
        for b in names:
            x, y = np.asarray(signals[a], float), np.asarray(signals[b], float)
            ok = np.isfinite(x) & np.isfinite(y)
            if ok.sum() < 3 or np.ptp(x[ok]) == 0 or np.ptp(y[ok]) == 0:
                out[a][b] = float("nan")
            else:
                out[a][b] = float(np.corrcoef(x[ok], y[ok])[0, 1])
    return out


@dataclass
class FailureAnalysis:
    """Everything :func:`analyze_failures` finds for one metric."""

    metric: str
    n_frames: int
    features: list[str]
    spearman: dict[str, dict[str, float]]  # model -> feature -> r_s
    auc: dict[str, float]  # model -> cross-validated AUC
    l1_weights: dict[str, dict[str, float]]  # model -> feature -> mean |coef|
    jaccard: dict[str, dict[str, float]]
    consensus: dict[int, float]
    pearson: dict[str, dict[str, float]]
    skipped_features: dict[str, str] = field(default_factory=dict)

    def strongest_feature(self, model: str) -> str | None:
        """The feature with the largest |r_s| for ``model``."""
        r = {k: abs(v) for k, v in self.spearman[model].items() if np.isfinite(v)}
        return max(r, key=r.get) if r else None

    def to_dict(self) -> dict:
        return {
            k: getattr(self, k)
            for k in (
                "metric",
                "n_frames",
                "features",
                "spearman",
                "auc",
                "l1_weights",
                "jaccard",
                "consensus",
                "pearson",
                "skipped_features",
            )
        }


def analyze_failures(
    errors: Mapping[str, np.ndarray],
    features: Mapping[str, np.ndarray],
    metric: str = "",
    groups: np.ndarray | None = None,
    top_fraction: float = 0.3,
    seed: int = 0,
) -> FailureAnalysis:
    """The full analysis for one metric.

    Args:
        errors: model -> (N,) error per analysis frame (the same frames, in the same order, for
            every model: the frames every model scored).
        features: feature name -> (N,) value per frame. Features that are all-NaN or constant are
            skipped and reported in ``skipped_features``; remaining NaNs are imputed with the median
            for the regression (not for Spearman).
        groups: (N,) block ids for the cross-validation folds.
    """
    if not errors:
        raise ValueError("no models to analyze")
    sizes = {m: len(e) for m, e in errors.items()}
    if len(set(sizes.values())) != 1:
        raise ValueError(f"every model must be scored on the same frames; got frame counts {sizes}")
    n = next(iter(sizes.values()))
    if n < 10:
        raise ValueError(f"only {n} frames shared by all models; the analysis needs at least 10")
    skipped, kept = {}, {}
    for name, x in features.items():
        x = np.asarray(x, float)
        if x.shape != (n,):
            raise ValueError(f"feature {name!r} has shape {x.shape}, expected ({n},)")
        ok = np.isfinite(x)
        if not ok.any():
            skipped[name] = "no finite values"
        elif np.ptp(x[ok]) == 0:
            skipped[name] = "constant"
        else:
            kept[name] = x
    labels = {m: failure_labels(e, top_fraction) for m, e in errors.items()}
    spear = {m: spearman_table(kept, labels[m]) for m in errors}
    auc, weights = {}, {}
    if kept:
        X = np.stack([np.where(np.isfinite(x), x, np.nanmedian(x)) for x in kept.values()], 1)
        for m in errors:
            a, w = cross_validated_auc(X, labels[m], groups=groups, seed=seed)
            auc[m], weights[m] = a, dict(zip(kept, map(float, w)))
    return FailureAnalysis(
        metric,
        n,
        list(kept),
        spear,
        auc,
        weights,
        jaccard_matrix(labels),
        consensus_failure_counts(labels),
        pearson_matrix(errors),
        skipped,
    )
