"""Two-tailed standard t-tests (section 5.1) reported as confidence levels, as Tables 7, 8 and 10 do."""

from __future__ import annotations

import math
import warnings
from collections.abc import Sequence

import numpy as np
from scipy import stats


def confidence(a: Sequence[float], b: Sequence[float]) -> float | None:
    """100 * (1 - p) of Student's two-sample, two-tailed t-test with pooled variance ("standard").

    Two samples with no variance at all and equal means give 0 (the paper's "00.00" for Z_s of 100
    against 100); different constant samples give 100. None when a sample has fewer than two values.
    """
    x, y = np.asarray(a, dtype=float), np.asarray(b, dtype=float)
    if x.size < 2 or y.size < 2:
        return None
    if np.ptp(x) == 0 and np.ptp(y) == 0:
        return 0.0 if x[0] == y[0] else 100.0
    with warnings.catch_warnings():  # nearly identical samples: scipy warns of precision loss, p stays valid
        warnings.simplefilter("ignore", RuntimeWarning)
        p = stats.ttest_ind(x, y, equal_var=True).pvalue
    return 100.0 * (1.0 - float(p))


def significant(level: float | None, threshold: float) -> bool:
    return level is not None and level >= threshold


def mean(values: Sequence[float]) -> float | None:
    return float(np.mean(values)) if len(values) else None


def sd(values: Sequence[float]) -> float | None:
    return float(np.std(values, ddof=1)) if len(values) > 1 else None


def fmt(value: float | None, digits: int = 1) -> str:
    return "-" if value is None or (isinstance(value, float) and math.isnan(value)) else f"{value:.{digits}f}"


def proportion_confidence(k1: int, n1: int, k2: int, n2: int) -> float | None:
    """100 * (1 - p) of Fisher's exact two-sided test of k1/n1 against k2/n2 (completion rates)."""
    if n1 < 1 or n2 < 1:
        return None
    p = stats.fisher_exact([[k1, n1 - k1], [k2, n2 - k2]]).pvalue
    return 100.0 * (1.0 - float(p))


def welch_confidence(a: Sequence[float], b: Sequence[float]) -> float | None:
    """100 * (1 - p) of Welch's two-tailed t-test (unequal variances); the constant cases as `confidence`."""
    x, y = np.asarray(a, dtype=float), np.asarray(b, dtype=float)
    if x.size < 2 or y.size < 2:
        return None
    if np.ptp(x) == 0 and np.ptp(y) == 0:
        return 0.0 if x[0] == y[0] else 100.0
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", RuntimeWarning)
        p = stats.ttest_ind(x, y, equal_var=False).pvalue
    return 100.0 * (1.0 - float(p))


def mann_whitney_confidence(a: Sequence[float], b: Sequence[float]) -> float | None:
    """100 * (1 - p) of the two-sided Mann-Whitney U test; 0 for two identical constant samples."""
    x, y = np.asarray(a, dtype=float), np.asarray(b, dtype=float)
    if x.size < 1 or y.size < 1:
        return None
    if np.ptp(np.concatenate([x, y])) == 0:
        return 0.0
    p = stats.mannwhitneyu(x, y, alternative="two-sided").pvalue
    return 100.0 * (1.0 - float(p))


def median(values: Sequence[float]) -> float | None:
    return float(np.median(values)) if len(values) else None
