"""Population schemes, relative fitness (eq. (1)), the five fittest and the stopping criteria (Table 3).

A robot of the GA is its array B_j of eight behaviours (None = antigen never met) with each
behaviour's cumulative reinforcement score L (section 4.2). Plain-data codecs turn them into the
small dicts that cross process boundaries and go into checkpoints.
"""

from __future__ import annotations

import re
from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np

from seeds.antigens import N_ANTIGENS
from seeds.behaviours import ATTRIBUTES, Behaviour, BehaviourType, Side
from seeds.errors import UserError
from seeds.metrics import GROUP_SIZE

MIN_SINGLE = 5  # section 4.2: "x is the number of robots in the population (x >= 5)"
MIN_PER_POPULATION = 2  # our choice: two *different* parents (section 4.3) need two robots
FINAL_FIVE = GROUP_SIZE  # section 4.2: "The five fittest robots in the population are selected"
MAX_ROBOTS = 1000  # our choice: robots per generation, all populations together (the paper's largest scheme has 50)

Genome = tuple[Behaviour | None, ...]  # B_j, j = 0..7


@dataclass(frozen=True)
class Scheme:
    """K autonomous populations of `size` robots each (K = 1: a single population)."""

    populations: int
    size: int

    @property
    def name(self) -> str:
        return f"single-{self.size}" if self.populations == 1 else f"{self.populations}x{self.size}"


PAPER_SCHEMES = ("single-25", "single-40", "single-50", "5x5", "5x8", "5x10")  # section 5.1


def parse_scheme(text: str) -> Scheme:
    """'single-X' (X >= 5) or 'KxX' (K >= 5 populations of X >= 2 robots), at most MAX_ROBOTS robots."""
    shown = repr(text) if not text.strip() else text if len(text) <= 40 else text[:40] + "..."
    single = re.fullmatch(r"single-(\d{1,9})", text.strip())
    multi = re.fullmatch(r"(\d{1,9})x(\d{1,9})", text.strip())
    if single:
        scheme = Scheme(1, int(single.group(1)))
        if scheme.size < MIN_SINGLE:
            raise UserError(f"--scheme {shown}: a single population needs at least {MIN_SINGLE} robots")
    elif multi:
        scheme = Scheme(int(multi.group(1)), int(multi.group(2)))
        if scheme.populations < FINAL_FIVE:
            raise UserError(f"--scheme {shown}: need at least {FINAL_FIVE} populations (one antibody each of the final five)")
        if scheme.size < MIN_PER_POPULATION:
            raise UserError(f"--scheme {shown}: each population needs at least {MIN_PER_POPULATION} robots")
    elif re.fullmatch(r"single-\d+|\d+x\d+", text.strip()):
        raise UserError(f"--scheme {shown}: more than {MAX_ROBOTS} robots per generation")
    else:
        raise UserError(f"--scheme {shown}: unknown scheme; expected single-X or KxX, e.g. {', '.join(PAPER_SCHEMES)}")
    if scheme.populations * scheme.size > MAX_ROBOTS:
        raise UserError(f"--scheme {shown}: {scheme.populations * scheme.size} robots per generation is above "
                        f"the limit of {MAX_ROBOTS}")
    return scheme


def relative_fitness(t: Sequence[float], c: Sequence[float]) -> np.ndarray:
    """Eq. (1): mu_i = 1 / ((t_i + c_i) * sum_k 1 / (t_k + c_k)); sums to 1, higher is fitter."""
    inverse = 1.0 / (np.asarray(t, dtype=float) + np.asarray(c, dtype=float))
    return inverse / inverse.sum()


def fittest(mu: Sequence[float], k: int) -> list[int]:
    """Indices of the k highest mu, fittest first (ties: lower index first)."""
    return [int(i) for i in np.argsort(-np.asarray(mu), kind="stable")[:k]]


# Table 3: stopping criteria. Criterion 2 and the generation bound of criterion 4 are the same in both columns.
N_LIMIT = 30  # Table 3, criterion 2: n > 30
N_SETTLED = 15  # Table 3, criterion 4: n > 15 AND |f_n - f_n-1| < df


@dataclass(frozen=True)
class Criteria:
    """One column of Table 3."""

    t1: float  # criterion 1: n > 0 AND t_n < t1 AND c_n < c1 AND |f_n - f_n-1| < df
    c1: float
    df: float  # criteria 1 and 4
    t3: float  # criterion 3: t_n < t3 AND c_n < c3
    c3: float


TABLE_3 = {
    "world1": Criteria(t1=400, c1=60, df=0.1, t3=225, c3=35),  # Table 3, "Criteria - World 1"
    "world2": Criteria(t1=600, c1=90, df=0.2, t3=400, c3=45),  # Table 3, "Criteria - World 2"
}


def criteria_column(world_name: str, override: str | None = None, declared: str | None = None) -> str:
    """The Table 3 column for a world: --criteria, else what the world file declares, else world2 for
    World 2 and world1 for everything else."""
    for name in (override, declared):
        if name is not None:
            if name not in TABLE_3:
                raise UserError(f"criteria {name!r}: expected one of {', '.join(TABLE_3)}")
            return name
    return "world2" if world_name == "world2" else "world1"


def _conditions(crit: Criteria, n: int, t: float, c: float, f_prev: float | None) -> dict[int, list[tuple[str, float, float]]]:
    """Each criterion as (label, value, bound) conditions, each met when value < bound."""
    df = abs(t + c - f_prev) if f_prev is not None else float("inf")
    return {
        1: [("n", -n, 0), ("t_n", t, crit.t1), ("c_n", c, crit.c1), ("|df|", df, crit.df)],
        2: [("n", -n, -N_LIMIT)],
        3: [("t_n", t, crit.t3), ("c_n", c, crit.c3)],
        4: [("n", -n, -N_SETTLED), ("|df|", df, crit.df)],
    }


def criteria_met(crit: Criteria, n: int, t: float, c: float, f_prev: float | None) -> list[int]:
    """Every criterion of Table 3 that generation n's t_n, c_n (and f_n-1, None at n = 0) meet."""
    return [number for number, conds in _conditions(crit, n, t, c, f_prev).items()
            if all(value < bound for _, value, bound in conds)]


def criterion_met(crit: Criteria, n: int, t: float, c: float, f_prev: float | None) -> int | None:
    """The lowest-numbered criterion met (the one the run reports as its stop), or None."""
    met = criteria_met(crit, n, t, c, f_prev)
    return met[0] if met else None


def closest_criterion(crit: Criteria, n: int, t: float, c: float, f_prev: float | None) -> tuple[int, str]:
    """The criterion nearest to being met and a short note on what it still waits for.

    Ranked among criteria 1, 3 and 4 by the largest relative shortfall of their t_n, c_n and |df|
    conditions (criterion 2 only counts generations; the display's ETA covers it); a criterion that is
    met has shortfall 0."""
    def shortfall(label: str, value: float, bound: float) -> float:
        if value < bound or label == "n":
            return 0.0
        return (value - bound) / max(abs(bound), 1e-9) if np.isfinite(value) else float("inf")

    conditions = _conditions(crit, n, t, c, f_prev)
    met = criteria_met(crit, n, t, c, f_prev)
    if met:
        return met[0], "met"
    ranked = sorted((max(shortfall(*cond) for cond in conditions[k]), k) for k in (1, 3, 4))
    number = ranked[0][1]
    note = ", ".join(
        f"n>{-b}" if label == "n" else f"{label} {v:.1f}>={b:g}" if np.isfinite(v) else f"{label} n/a"
        for label, v, b in conditions[number] if not v < b
    )
    return number, note


def max_generations(cap: int | None) -> int:
    """Generations a run evaluates at most: criterion 2 stops at n = N_LIMIT + 1, or the user's cap."""
    limit = N_LIMIT + 2
    return limit if cap is None else min(cap, limit)


# Plain-data codecs (for worker tasks and checkpoints).
def behaviour_to_plain(b: Behaviour | None) -> dict | None:
    if b is None:
        return None
    out = {"T": b.T.name}
    for name in ATTRIBUTES:
        value = getattr(b, name)
        out[name] = value.value if isinstance(value, Side) else value
    return out


def behaviour_from_plain(d: dict | None) -> Behaviour | None:
    if d is None:
        return None
    values = {name: d.get(name) for name in ATTRIBUTES}
    if values["D"] is not None:
        values["D"] = Side(values["D"])
    return Behaviour(BehaviourType[d["T"]], **values)


def genome_to_plain(g: Sequence[Behaviour | None]) -> list:
    return [behaviour_to_plain(b) for b in g]


def genome_from_plain(items: Sequence) -> Genome:
    if len(items) != N_ANTIGENS:
        raise ValueError(f"a robot has {N_ANTIGENS} behaviours, got {len(items)}")
    return tuple(behaviour_from_plain(d) for d in items)


def empty_genome() -> Genome:
    """Section 4.2: 'the array is initialized to null'."""
    return (None,) * N_ANTIGENS
