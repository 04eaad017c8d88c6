"""Breeding (section 4.3): roulette-wheel parents, per-antigen replacement, type-aware crossover, mutation.

For each antigen j of a child, in this order:
1. with probability EPSILON, complete replacement by a new random behaviour (no mutation follows);
2. else crossover: one parent without a behaviour for j -> the other's; neither -> None; different
   types -> one parent's whole behaviour (50/50); same type -> averaging, a random parent per
   attribute, or a set pattern of equal shares, each with probability 1/3;
3. then each numeric attribute except D mutates with probability EPSILON by a factor
   1 +- U(MUTATION_MIN, MUTATION_MAX); a value beyond Table 2's limits ("must remain within the
   prescribed limits", section 4.3) is reflected back into them (`bounds="reflect"`, the default:
   800 x 1.3 = 1040 becomes 560), or clipped onto the limit (`bounds="clip"`, seedtool 0.1.0, which
   piles mutated speeds on 50, 500 and 800: docs/ga.md), then rounded.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import replace

import numpy as np

from ga.population import Genome
from seeds.behaviours import LIMITS, Behaviour, clip_to_limits, random_behaviour, used

EPSILON = 0.05  # section 5.1: "A mutation rate epsilon of 5% is used throughout"
MUTATION_MIN = 0.2  # section 4.3: values "may be increased or decreased by between 20% and 50%"
MUTATION_MAX = 0.5
BOUNDS = ("reflect", "clip")
DEFAULT_BOUNDS = "reflect"  # our choice: clipping concentrates mutated values on the limits (docs/ga.md)


def roulette(weights: np.ndarray, rng: np.random.Generator) -> int:
    """One spin of the roulette wheel: index i with probability weights[i] / sum(weights)."""
    cumulative = np.cumsum(weights)
    i = int(np.searchsorted(cumulative, rng.random() * cumulative[-1], side="right"))
    return min(i, len(weights) - 1)


def pick_parents(mu: Sequence[float], rng: np.random.Generator) -> tuple[int, int]:
    """Two different parents by roulette wheel on mu: the second is spun on a wheel without the first
    (the same distribution as re-spinning until they differ, in a fixed number of draws)."""
    weights = np.array(mu, dtype=float)
    first = roulette(weights, rng)
    weights[first] = 0.0
    if weights.sum() <= 0.0:  # every other robot has zero weight: pick uniformly among them
        weights = np.ones_like(weights)
        weights[first] = 0.0
    return first, roulette(weights, rng)


def patterns(n: int) -> tuple[tuple[int, ...], ...]:
    """The set patterns over n attributes (0 = parent A, 1 = parent B): ABAB.., BABA.., AA..BB.., BB..AA..
    For odd n the split is uneven by one; each pattern's complement is in the set, so over the four
    patterns each parent gives exactly half of the attributes."""
    alternating = tuple(i % 2 for i in range(n))
    halves = tuple(0 if i < n // 2 else 1 for i in range(n))
    return alternating, tuple(1 - p for p in alternating), halves, tuple(1 - p for p in halves)


def _average(a: Behaviour, b: Behaviour, rng: np.random.Generator) -> Behaviour:
    values = {}
    for name in used(a.T):
        if name == "D":
            values[name] = (a if rng.random() < 0.5 else b).D
        else:
            values[name] = (getattr(a, name) + getattr(b, name) + 1) // 2  # the mean, halves rounded up
    return replace(a, **values)


def _per_attribute(a: Behaviour, b: Behaviour, rng: np.random.Generator) -> Behaviour:
    return replace(a, **{name: getattr(a if rng.random() < 0.5 else b, name) for name in used(a.T)})


def _pattern(a: Behaviour, b: Behaviour, rng: np.random.Generator) -> Behaviour:
    names = used(a.T)
    options = patterns(len(names))
    chosen = options[int(rng.integers(len(options)))]
    return replace(a, **{name: getattr(b if side else a, name) for name, side in zip(names, chosen)})


SAME_TYPE_METHODS = (_average, _per_attribute, _pattern)  # section 4.3: "determined randomly with equal probability"


def crossover(a: Behaviour | None, b: Behaviour | None, rng: np.random.Generator) -> Behaviour | None:
    if a is None or b is None:
        return b if a is None else a
    if a.T != b.T:
        return a if rng.random() < 0.5 else b
    return SAME_TYPE_METHODS[int(rng.integers(len(SAME_TYPE_METHODS)))](a, b, rng)


def reflect(value: float, lo: float, hi: float) -> float:
    """value mirrored at the limits until it lies in [lo, hi] (lo when lo == hi)."""
    if hi <= lo:
        return lo
    period = 2.0 * (hi - lo)
    u = (value - lo) % period
    return lo + (u if u <= hi - lo else period - u)


def mutate(b: Behaviour, rng: np.random.Generator, epsilon: float = EPSILON, bounds: str = DEFAULT_BOUNDS) -> Behaviour:
    changes = {}
    limits = LIMITS[b.T]
    for name in used(b.T):
        if name != "D" and rng.random() < epsilon:
            sign = 1.0 if rng.random() < 0.5 else -1.0
            value = getattr(b, name) * (1.0 + sign * rng.uniform(MUTATION_MIN, MUTATION_MAX))
            changes[name] = reflect(value, *limits[name]) if bounds == "reflect" else value
    return clip_to_limits(replace(b, **changes)) if changes else b


def child_behaviour(a: Behaviour | None, b: Behaviour | None, rng: np.random.Generator,
                    epsilon: float = EPSILON, bounds: str = DEFAULT_BOUNDS) -> Behaviour | None:
    if rng.random() < epsilon:
        return random_behaviour(rng)
    child = crossover(a, b, rng)
    return None if child is None else mutate(child, rng, epsilon, bounds)


def breed(genomes: Sequence[Genome], mu: Sequence[float], rng: np.random.Generator,
          epsilon: float = EPSILON, bounds: str = DEFAULT_BOUNDS) -> list[Genome]:
    """x children of one population (x = len(genomes)); their L all start at 0."""
    children = []
    for _ in range(len(genomes)):
        i, k = pick_parents(mu, rng)
        children.append(tuple(child_behaviour(a, b, rng, epsilon, bounds) for a, b in zip(genomes[i], genomes[k])))
    return children
