"""The experiments' statistics against hand-computed values and scipy; the paper's data; seed derivation."""

from __future__ import annotations

import numpy as np
import pytest
from scipy import stats

from experiments import paper
from experiments.units import derived_seed
from experiments.stats import confidence, proportion_confidence


def test_t_test_confidence_of_two_known_samples():
    # means 3 and 5, pooled variance 2.5, standard error sqrt(2.5 * (1/5 + 1/5)) = 1: t = -2 on 8 df,
    # two-tailed p = 0.0805 (t tables), so the confidence is 91.95 %.
    a, b = [1, 2, 3, 4, 5], [3, 4, 5, 6, 7]
    assert confidence(a, b) == pytest.approx(91.948, abs=1e-3)
    assert confidence(a, b) == pytest.approx(100 * (1 - 2 * stats.t.sf(2.0, 8)), rel=1e-12)
    assert confidence(b, a) == confidence(a, b)


def test_t_test_matches_scipy_on_random_samples():
    g = np.random.default_rng(5)
    for _ in range(5):
        a, b = g.normal(0, 1, 10), g.normal(0.8, 1.5, 12)
        assert confidence(a, b) == pytest.approx(100 * (1 - stats.ttest_ind(a, b, equal_var=True).pvalue))


def test_degenerate_samples():
    assert confidence([100, 100, 100], [100, 100]) == 0.0  # the paper's "00.00" for Z_s 100 vs 100
    assert confidence([1, 1], [2, 2]) == 100.0
    assert confidence([1], [1, 2, 3]) is None
    assert confidence([], []) is None


def test_fisher_exact_confidence_by_hand():
    # 8 of 10 against 1 of 6: hypergeometric tail (C(10,8)C(6,1) + C(10,9) + C(10,3)C(6,6)) / C(16,9) = 400/11440
    assert proportion_confidence(8, 10, 1, 6) == pytest.approx(100 * (1 - 400 / 11440))
    assert proportion_confidence(3, 5, 3, 5) == pytest.approx(0.0)


def test_paper_tables_are_complete_and_consistent():
    for table in (paper.TABLE_6, paper.TABLE_9, paper.TABLE_8):
        assert set(table) == set(paper.SCENARIOS)
        assert all(set(row) == set(paper.MEASURES) for row in table.values())
    for table in (paper.TABLE_7, paper.TABLE_10):
        assert list(table) == list(paper.COMPARISONS)
    assert all(paper.TABLE_6[s]["Z_s"] == 100 for s in ("5x5", "5x8", "5x10"))
    assert paper.TABLE_9["5x10"]["tau"] == 1498 and paper.TABLE_7[("5x5", "5x10")]["Z_s"] == 0.0


def test_derived_seeds_are_stable_distinct_and_depend_on_the_user_seed():
    seeds = {derived_seed(0, "ga", "world1", s, k) for s in paper.SCENARIOS for k in range(10)}
    assert len(seeds) == 60
    assert derived_seed(0, "ga", "world1", "5x5", 3) == derived_seed(0, "ga", "world1", "5x5", 3)
    assert derived_seed(1, "ga", "world1", "5x5", 3) != derived_seed(0, "ga", "world1", "5x5", 3)
    assert all(0 <= s < 2**32 for s in seeds)
