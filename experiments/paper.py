"""The seed paper's published figures (sections 5.1 and 6, Tables 6-10) as named data.

Every number here is quoted from /work/shared/paper/seed-paper.md once; the report prints them
beside ours. Scenario names are the GA's scheme names (`ga.population.parse_scheme`).
"""

from __future__ import annotations

SCENARIOS = ("single-25", "single-40", "single-50", "5x5", "5x8", "5x10")  # section 5.1
REPEATS = 10  # section 5.1: "For each scenario, ten repeats are performed"
HAND_RUNS = 240  # section 5.1: "when 240 repeats are performed in each world using a hand-designed controller"
SIGNIFICANCE = 99.0  # section 5.1: "differences are accepted as significant at the 99% level only"
MEASURES = ("tau", "q", "Z_t", "Z_s")  # Tables 6-10 columns: tau (s), q, Z_t (%), Z_s (%)

# Tables 7 and 10: "The schemes that are compared use the same number of robots ... In addition, the
# smallest and largest population sizes are compared for both single and multiple populations."
COMPARISONS = (
    ("single-25", "5x5"),
    ("single-40", "5x8"),
    ("single-50", "5x10"),
    ("single-25", "single-50"),
    ("5x5", "5x10"),
)


def _table(rows: dict[str, tuple[float, float, float, float]]) -> dict[str, dict[str, float]]:
    return {k: dict(zip(MEASURES, v)) for k, v in rows.items()}


# Table 6: World 1 means (tau s, q, Z_t %, Z_s %).
TABLE_6 = _table({
    "single-25": (417, 220, 40, 86),
    "single-40": (530, 216, 53, 95),
    "single-50": (811, 191, 49, 90),
    "5x5": (508, 155, 55, 100),
    "5x8": (590, 146, 54, 100),
    "5x10": (628, 144, 58, 100),
})

# Table 9: World 2 means.
TABLE_9 = _table({
    "single-25": (972, 314, 37, 85),
    "single-40": (1292, 266, 51, 89),
    "single-50": (1414, 250, 56, 94),
    "5x5": (1211, 258, 58, 100),
    "5x8": (1325, 225, 55, 100),
    "5x10": (1498, 208, 57, 100),
})

# Table 7: World 1 confidence levels (%) of the two-tailed t-tests, per comparison.
TABLE_7 = {k: dict(zip(MEASURES, v)) for k, v in zip(COMPARISONS, (
    (77.40, 99.94, 99.90, 99.99),
    (72.58, 99.97, 43.07, 99.97),
    (97.13, 99.80, 98.36, 99.96),
    (99.99, 91.76, 96.10, 75.81),
    (88.41, 58.13, 60.40, 0.00),
))}

# Table 10: World 2 confidence levels (%).
TABLE_10 = {k: dict(zip(MEASURES, v)) for k, v in zip(COMPARISONS, (
    (88.47, 84.51, 99.96, 99.63),
    (20.91, 94.09, 61.19, 99.28),
    (40.78, 97.31, 18.34, 99.87),
    (98.79, 90.17, 99.50, 93.43),
    (94.36, 97.97, 22.16, 0.00),
))}

# Table 8: World 1 against World 2, confidence levels (%) per scenario.
TABLE_8 = _table({
    "single-25": (99.99, 97.61, 50.34, 11.19),
    "single-40": (99.99, 96.61, 24.70, 84.41),
    "single-50": (99.93, 99.97, 80.09, 87.67),
    "5x5": (99.99, 99.99, 57.16, 66.94),
    "5x8": (100.00, 99.99, 14.38, 0.00),
    "5x10": (100.00, 99.86, 27.51, 66.94),
})

# Section 6: the hand-designed controller's mean q over its completed runs, and its failures of 240.
HAND = {
    "world1": {"q": 336, "failed": 49},
    "world2": {"q": 623, "failed": 109},
}

# Section 3: "average simulation speeds of approximately 200-times real-time for World 1 and 100-times
# real-time for World 2"; with tau (Tables 6 and 9) they give the simulated seconds of a paper's run.
SIM_SPEED = {"world1": 200, "world2": 100}

MEANS = {"world1": TABLE_6, "world2": TABLE_9}
CONFIDENCES = {"world1": TABLE_7, "world2": TABLE_10}
CITE_MEANS = {"world1": "Table 6", "world2": "Table 9"}
CITE_CONFIDENCES = {"world1": "Table 7", "world2": "Table 10"}
