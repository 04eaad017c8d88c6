"""The experiments' statistics (docs/experiments.md, *Statistics*): the paper's t-tests as confidence
levels (section 5.1; the GA report's Tables 7, 8 and 10), and for every other report paired and
unpaired tests, the interval of every difference, power and sample size, and Holm's correction.

Every test returns a `Result`: the estimate (the first sample minus the second), its interval, p,
and once `holm` has seen the table the Holm-adjusted p. `Result.verdict` reads "better", "worse" or
"no difference shown" from the interval and the adjusted p together.
"""

from __future__ import annotations

import math
import warnings
from collections.abc import Callable, Sequence
from dataclasses import dataclass, field, replace
from functools import lru_cache

import numpy as np
from scipy import stats

from experiments.paper import SIGNIFICANCE

ALPHA = (100.0 - SIGNIFICANCE) / 100.0  # section 5.1: significant at the 99 % level only
POWER = 0.8  # issue 19: comparisons sized for 80 % power

IDENTICAL = "identical by construction"
BETTER, WORSE, NO_DIFFERENCE, NOT_TESTED = "better", "worse", "no difference shown", "not tested"
MCNEMAR = "McNemar exact"
WILCOXON = "Wilcoxon signed-rank"
FISHER = "Fisher exact"
WELCH = "Welch t"
MANN_WHITNEY = "Mann-Whitney U"
KS = "Kolmogorov-Smirnov"


# --- the paper's t-tests (the GA report) -----------------------------------------------------------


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


def mean(values: Sequence[float]) -> float | None:
    return float(np.mean(values)) if len(values) else None


def median(values: Sequence[float]) -> float | None:
    return float(np.median(values)) if len(values) else None


def sd(values: Sequence[float]) -> float | None:
    return float(np.std(values, ddof=1)) if len(values) > 1 else None


def fmt(value: float | None, digits: int = 1) -> str:
    return "-" if value is None or (isinstance(value, float) and math.isnan(value)) else f"{value:.{digits}f}"


# --- the result of a test --------------------------------------------------------------------------


Interval = tuple[float, float]


@dataclass(frozen=True)
class Result:
    """One comparison: `estimate` is the first sample minus the second, `interval` its confidence
    interval at `level`; p None: not tested (too few values, or identical by construction)."""

    test: str
    n: int  # pairs (paired tests) or values of both samples together (unpaired)
    estimate: float | None = None
    interval: Interval | None = None
    p: float | None = None
    p_holm: float | None = None
    level: float = 1.0 - ALPHA
    note: str = ""
    at: Callable[[float], Interval] | None = field(default=None, repr=False, compare=False)  # the interval at a level

    def verdict(self, higher_is_better: bool, alpha: float = ALPHA) -> str:
        """better / worse (the first sample against the second) when the adjusted p (p, outside a
        family) is at most alpha and the interval lies on one side of zero; else no difference shown."""
        if self.test == IDENTICAL:
            return IDENTICAL
        if self.p is None:
            return NOT_TESTED
        if (self.p if self.p_holm is None else self.p_holm) > alpha:
            return NO_DIFFERENCE
        if self.interval is None:  # a test of distributions (KS): no direction
            return "differ"
        lo, hi = self.interval
        if lo > 0 or hi < 0:
            return BETTER if (lo > 0) == higher_is_better else WORSE
        return NO_DIFFERENCE

    def shown(self, scale: float = 1.0, digits: int = 1) -> str:
        """"+12.0 [+3.1, +20.5]": the estimate and its interval, times scale."""
        if self.test == IDENTICAL:
            return IDENTICAL
        if self.estimate is None:
            return "-"
        text = _signed(self.estimate * scale, digits)
        if self.interval is not None:
            text += " [" + ", ".join(_signed(v * scale, digits) for v in self.interval) + "]"
        return text


def _signed(x: float, digits: int) -> str:
    return ("+inf" if x > 0 else "-inf") if math.isinf(x) else f"{x:+.{digits}f}"


def identical(n: int, why: str) -> Result:
    """Two conditions that cannot differ (`why`): reported as such and left out of every test and family."""
    return Result(IDENTICAL, n, 0.0, (0.0, 0.0), note=why)


def z_score(level: float) -> float:
    """The two-sided normal quantile of a confidence level (0.99 -> 2.576)."""
    return float(stats.norm.ppf(0.5 + level / 2.0))


# --- intervals -------------------------------------------------------------------------------------


def wilson(k: int, n: int, level: float = 1.0 - ALPHA) -> Interval:
    """Wilson's score interval for a proportion k/n (Wilson 1927; Newcombe 1998, method 3)."""
    if n < 1:
        return (0.0, 1.0)
    z = z_score(level)
    centre = (k + z * z / 2) / (n + z * z)
    half = z * math.sqrt(k * (n - k) / n + z * z / 4) / (n + z * z)
    return (max(0.0, centre - half), min(1.0, centre + half))


def newcombe(k1: int, n1: int, k2: int, n2: int, level: float = 1.0 - ALPHA) -> Interval:
    """k1/n1 - k2/n2 of two independent samples: Newcombe's hybrid score interval (Newcombe 1998,
    Statistics in Medicine 17:873, method 10), the two Wilson intervals squared and added."""
    p1, p2 = k1 / n1, k2 / n2
    (l1, u1), (l2, u2) = wilson(k1, n1, level), wilson(k2, n2, level)
    d = p1 - p2
    return (max(-1.0, d - math.hypot(p1 - l1, u2 - p2)), min(1.0, d + math.hypot(u1 - p1, p2 - l2)))


def newcombe_paired(both: int, first: int, second: int, neither: int, level: float = 1.0 - ALPHA) -> Interval:
    """The difference of two paired proportions (pairs where both, only the first, only the second,
    neither succeeded): Newcombe's hybrid score interval for paired data (Newcombe 1998, Statistics in
    Medicine 17:2635, method 10), the Wilson intervals of the two margins combined through their
    correlation phi (continuity-corrected towards 0 when positive, as there)."""
    n = both + first + second + neither
    p1, p2 = (both + first) / n, (both + second) / n
    (l1, u1), (l2, u2) = wilson(both + first, n, level), wilson(both + second, n, level)
    margins = (both + first) * (second + neither) * (both + second) * (first + neither)
    a = both * neither - first * second
    c = a - n / 2 if a > n / 2 else (a if a < 0 else 0.0)
    phi = c / math.sqrt(margins) if margins else 0.0
    d = p1 - p2
    lo = d - math.sqrt(max(0.0, (p1 - l1) ** 2 - 2 * phi * (p1 - l1) * (u2 - p2) + (u2 - p2) ** 2))
    hi = d + math.sqrt(max(0.0, (p2 - l2) ** 2 - 2 * phi * (p2 - l2) * (u1 - p1) + (u1 - p1) ** 2))
    return (max(-1.0, lo), min(1.0, hi))


@lru_cache(maxsize=64)
def _signed_rank_cdf(n: int) -> np.ndarray:
    """P(T+ <= t), t = 0 .. n(n+1)/2: the exact null distribution of Wilcoxon's signed-rank statistic
    for n untied non-zero differences (each rank's sign a fair coin)."""
    f = np.zeros(n * (n + 1) // 2 + 1)
    f[0] = 1.0
    for k in range(1, n + 1):
        g = f.copy()
        g[k:] += f[:-k]
        f = g / 2.0
    cdf = np.cumsum(f)
    cdf.flags.writeable = False
    return cdf


def _cut(sorted_values: np.ndarray, c: int) -> Interval:
    """[the c-th smallest, the c-th largest] (1-based); the whole line when c < 1."""
    if c < 1:
        return (-math.inf, math.inf)
    return (float(sorted_values[c - 1]), float(sorted_values[-c]))


def hodges_lehmann(d: Sequence[float], level: float = 1.0 - ALPHA) -> tuple[float, Interval]:
    """The Hodges-Lehmann estimate of paired differences d (the median of the Walsh averages) and the
    distribution-free interval that inverts the signed-rank test (Hollander & Wolfe 1999, section 3.3:
    [W_(C), W_(M+1-C)], C - 1 the largest t with P(T+ <= t) <= (1 - level)/2; the exact null
    distribution, as for untied data, at every n). Zero differences count."""
    x = np.asarray(d, dtype=float)
    i, j = np.triu_indices(x.size)
    walsh = np.sort((x[i] + x[j]) / 2.0)
    cdf = _signed_rank_cdf(x.size)
    c = int(np.searchsorted(cdf, (1.0 - level) / 2.0 * (1 + 1e-9), side="right"))
    return float(np.median(walsh)), _cut(walsh, c)


def shift(a: Sequence[float], b: Sequence[float], level: float = 1.0 - ALPHA) -> tuple[float, Interval]:
    """The Hodges-Lehmann shift of two independent samples (the median of all a_i - b_j) and the
    interval that inverts the Mann-Whitney test, its critical value from the normal approximation to
    U's null distribution without continuity correction (Hollander & Wolfe 1999, section 4.3)."""
    x, y = np.asarray(a, dtype=float), np.asarray(b, dtype=float)
    diffs = np.sort(np.subtract.outer(x, y).ravel())
    mn = x.size * y.size
    c = math.floor(mn / 2 - z_score(level) * math.sqrt(mn * (x.size + y.size + 1) / 12)) + 1
    return float(np.median(diffs)), _cut(diffs, c)


# --- paired tests ----------------------------------------------------------------------------------


def _pairs(a: Sequence, b: Sequence, dtype) -> tuple[np.ndarray, np.ndarray]:
    x, y = np.asarray(a, dtype=dtype), np.asarray(b, dtype=dtype)
    if x.shape != y.shape or x.ndim != 1:
        raise ValueError(f"paired samples of different lengths ({x.size} and {y.size})")
    return x, y


def mcnemar(a: Sequence[bool], b: Sequence[bool], level: float = 1.0 - ALPHA) -> Result:
    """Paired successes (a[i], b[i]): McNemar's exact test (the binomial test of the discordant pairs
    at 1/2); estimate the difference of the two success rates, Newcombe's paired interval."""
    x, y = _pairs(a, b, bool)
    if not x.size:
        return Result(MCNEMAR, 0)
    both, first, second = int((x & y).sum()), int((x & ~y).sum()), int((~x & y).sum())
    neither = x.size - both - first - second
    p = float(stats.binomtest(first, first + second).pvalue) if first + second else 1.0

    def at(lv: float) -> Interval:
        return newcombe_paired(both, first, second, neither, lv)

    return Result(MCNEMAR, int(x.size), (first - second) / x.size, at(level), p, level=level,
                  note=f"{first} vs {second} discordant", at=at)


def wilcoxon(a: Sequence[float], b: Sequence[float], level: float = 1.0 - ALPHA) -> Result:
    """Paired values: Wilcoxon's signed-rank test of a - b (scipy.stats.wilcoxon: zero differences
    dropped, exact p for up to 50 untied differences); the Hodges-Lehmann estimate and interval."""
    x, y = _pairs(a, b, float)
    if not x.size:
        return Result(WILCOXON, 0)
    d = x - y
    zeros = int((d == 0).sum())
    p = float(stats.wilcoxon(d).pvalue) if zeros < d.size else 1.0
    estimate, interval = hodges_lehmann(d, level)
    return Result(WILCOXON, int(d.size), estimate, interval, p, level=level,
                  note=f"{zeros} zero differences" if zeros else "", at=lambda lv: hodges_lehmann(d, lv)[1])


# --- unpaired tests --------------------------------------------------------------------------------


def fisher(k1: int, n1: int, k2: int, n2: int, level: float = 1.0 - ALPHA) -> Result:
    """k1 of n1 against k2 of n2, independent: Fisher's exact test (two-sided); estimate k1/n1 - k2/n2,
    Newcombe's hybrid score interval."""
    if n1 < 1 or n2 < 1:
        return Result(FISHER, n1 + n2)
    p = float(stats.fisher_exact([[k1, n1 - k1], [k2, n2 - k2]]).pvalue)

    def at(lv: float) -> Interval:
        return newcombe(k1, n1, k2, n2, lv)

    return Result(FISHER, n1 + n2, k1 / n1 - k2 / n2, at(level), p, level=level, at=at)


def welch(a: Sequence[float], b: Sequence[float], level: float = 1.0 - ALPHA) -> Result:
    """Welch's t-test (two-sided, unequal variances); estimate the difference of the means, Welch's
    interval. Two constant samples: p 1 if equal, 0 if not, the interval the difference itself."""
    x, y = np.asarray(a, dtype=float), np.asarray(b, dtype=float)
    n = int(x.size + y.size)
    if x.size < 2 or y.size < 2:
        return Result(WELCH, n)
    d = float(x.mean() - y.mean())
    if np.ptp(x) == 0 and np.ptp(y) == 0:
        return Result(WELCH, n, d, (d, d), 1.0 if d == 0 else 0.0, level=level, at=lambda lv: (d, d))
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", RuntimeWarning)
        r = stats.ttest_ind(x, y, equal_var=False)

    def at(lv: float) -> Interval:
        ci = r.confidence_interval(lv)
        return (float(ci.low), float(ci.high))

    return Result(WELCH, n, d, at(level), float(r.pvalue), level=level, at=at)


def mann_whitney(a: Sequence[float], b: Sequence[float], level: float = 1.0 - ALPHA) -> Result:
    """The Mann-Whitney U test (two-sided, scipy.stats.mannwhitneyu); the Hodges-Lehmann shift and its
    interval (`shift`)."""
    x, y = np.asarray(a, dtype=float), np.asarray(b, dtype=float)
    n = int(x.size + y.size)
    if not x.size or not y.size:
        return Result(MANN_WHITNEY, n)
    p = 1.0 if np.ptp(np.concatenate([x, y])) == 0 else float(stats.mannwhitneyu(x, y, alternative="two-sided").pvalue)
    estimate, interval = shift(x, y, level)
    return Result(MANN_WHITNEY, n, estimate, interval, p, level=level, at=lambda lv: shift(x, y, lv)[1])


def ks(a: Sequence[float], b: Sequence[float]) -> Result:
    """The two-sample Kolmogorov-Smirnov test (scipy.stats.ks_2samp); estimate the statistic D, the
    largest distance of the two empirical distributions (no direction, no interval)."""
    x, y = np.asarray(a, dtype=float), np.asarray(b, dtype=float)
    if not x.size or not y.size:
        return Result(KS, int(x.size + y.size))
    r = stats.ks_2samp(x, y)
    return Result(KS, int(x.size + y.size), float(r.statistic), None, float(r.pvalue))


# --- Holm's step-down correction -------------------------------------------------------------------


def holm_adjust(p: Sequence[float]) -> list[float]:
    """Holm's (1979) adjusted p-values, in the given order: the j-th smallest is
    max over i <= j of min(1, (m - i + 1) p_(i)) (Wright 1992)."""
    order = np.argsort(np.asarray(p, dtype=float), kind="stable")
    m = len(order)
    adjusted = np.empty(m)
    running = 0.0
    for rank, i in enumerate(order):
        running = max(running, min(1.0, (m - rank) * float(p[i])))
        adjusted[i] = running
    return adjusted.tolist()


def holm(results: Sequence[Result], alpha: float = ALPHA) -> list[Result]:
    """One family (a table): every tested result gets its Holm-adjusted p and its interval at the level
    Holm's step tests it at: 1 - alpha/(m - j + 1) for the j-th smallest p while the steps reject, the
    level of the step that stopped for the rest (so an interval clear of zero agrees with a rejection).
    Untested and identical results stay as they are and do not count in m."""
    tested = [i for i, r in enumerate(results) if r.p is not None]
    ps = [results[i].p for i in tested]
    adjusted = holm_adjust(ps)
    m = len(tested)
    rejected = sum(a <= alpha for a in adjusted)  # the first `rejected` in p order: adjusted p is monotone
    out = list(results)
    for rank, t in enumerate(np.argsort(ps, kind="stable")):
        r = results[tested[t]]
        level = 1.0 - alpha / (m - min(rank, rejected))
        out[tested[t]] = replace(r, p_holm=adjusted[t], level=level,
                                 interval=r.at(level) if r.at is not None else r.interval)
    return out


# --- power and sample size -------------------------------------------------------------------------


def _mcnemar_cells(difference: float, discordance: float) -> tuple[float, float]:
    """(P(only the first succeeds), P(only the second)) of a pair: ValueError when impossible."""
    p10, p01 = (discordance + difference) / 2, (discordance - difference) / 2
    if not (0 < discordance <= 1 and p10 >= 0 and p01 >= 0):
        raise ValueError(f"discordance {discordance} must lie in (0, 1] and be at least |difference| = {abs(difference)}")
    return p10, p01


def mcnemar_power(n: int, difference: float, discordance: float, alpha: float = ALPHA) -> float:
    """The exact power of the two-sided exact McNemar test (`mcnemar`) on n pairs, when the success
    rates differ by `difference` and a pair is discordant with probability `discordance`: the number
    of discordant pairs is binomial(n, discordance), the first's share of them binomial at
    (discordance + difference) / (2 discordance)."""
    p10, _ = _mcnemar_cells(difference, discordance)
    d = np.arange(n + 1)
    c = stats.binom.ppf(alpha / 2, d, 0.5)  # the largest count with two-sided p <= alpha ...
    c = np.where(stats.binom.cdf(c, d, 0.5) <= alpha / 2 * (1 + 1e-9), c, c - 1)  # ... rejects
    share = p10 / discordance
    reject = np.where(c >= 0, stats.binom.cdf(c, d, share) + stats.binom.sf(d - c - 1, d, share), 0.0)
    return float(np.sum(stats.binom.pmf(d, n, discordance) * reject))


def mcnemar_pairs(difference: float, discordance: float, alpha: float = ALPHA, power: float = POWER) -> int:
    """Pairs needed to detect `difference` between paired success rates with the given discordance
    (two-sided alpha, the given power): Connor's (1987, Biometrics 43:207) normal approximation,
    n = (z_{alpha/2} sqrt(psi) + z_power sqrt(psi - delta^2))^2 / delta^2. `mcnemar_power` checks it."""
    _mcnemar_cells(difference, discordance)
    za, zb = z_score(1 - alpha), float(stats.norm.ppf(power))
    d2 = difference * difference
    return math.ceil((za * math.sqrt(discordance) + zb * math.sqrt(discordance - d2)) ** 2 / d2)


def two_proportions_power(n: int, p1: float, p2: float, alpha: float = ALPHA) -> float:
    """Power of the two-sided pooled z-test (chi-square without correction) of p1 against p2 with n
    independent episodes an arm (normal approximation; Fleiss, Levin & Paik 2003, section 4.2)."""
    pbar = (p1 + p2) / 2
    spread = math.sqrt(p1 * (1 - p1) + p2 * (1 - p2))
    return float(stats.norm.cdf((abs(p1 - p2) * math.sqrt(n) - z_score(1 - alpha) * math.sqrt(2 * pbar * (1 - pbar))) / spread))


def two_proportions_n(p1: float, p2: float, alpha: float = ALPHA, power: float = POWER, continuity: bool = True) -> int:
    """Episodes an arm to detect p1 against p2 (two-sided alpha, the given power), independent arms:
    Fleiss, Levin & Paik (2003, section 4.2), with their continuity correction by default (it sizes
    for Fisher's exact test, which `fisher` runs)."""
    pbar = (p1 + p2) / 2
    d = abs(p1 - p2)
    za, zb = z_score(1 - alpha), float(stats.norm.ppf(power))
    n = (za * math.sqrt(2 * pbar * (1 - pbar)) + zb * math.sqrt(p1 * (1 - p1) + p2 * (1 - p2))) ** 2 / (d * d)
    if continuity:
        n = n / 4 * (1 + math.sqrt(1 + 4 / (n * d))) ** 2
    return math.ceil(n)
