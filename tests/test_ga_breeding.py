"""Breeding (section 4.3): parents, type-aware crossover, replacement and mutation rates, Table 2 limits."""

from __future__ import annotations

import math
from collections import Counter

import numpy as np
import pytest

from ga.breeding import (
    EPSILON, MUTATION_MAX, MUTATION_MIN, breed, child_behaviour, crossover, mutate, patterns, pick_parents, reflect,
)
from seeds.behaviours import LIMITS, Behaviour, BehaviourType, Side, random_behaviour, used

N = 20_000


def within(count: int, n: int, p: float, sigmas: float = 5.0) -> bool:
    return abs(count - n * p) <= sigmas * math.sqrt(n * p * (1 - p))


def rng(seed: int = 0) -> np.random.Generator:
    return np.random.default_rng(seed)


A_WB = Behaviour(BehaviourType.WANDER_BOTH, S=200, F=20, A=20, Rf=20, Ra=20)
B_WB = Behaviour(BehaviourType.WANDER_BOTH, S=601, F=81, A=101, Rf=71, Ra=91)


def test_two_different_parents_chosen_in_proportion_to_mu():
    mu = np.array([0.5, 0.3, 0.15, 0.05])
    g = rng()
    firsts = Counter()
    for _ in range(N):
        a, b = pick_parents(mu, g)
        assert a != b
        firsts[a] += 1
    for i, p in enumerate(mu):
        assert within(firsts[i], N, p)


def test_second_parent_spun_without_the_first():
    g = rng(1)
    seconds = Counter(pick_parents(np.array([0.9, 0.05, 0.05]), g) for _ in range(N))
    # P(first=0, second=1) = 0.9 * 0.05 / 0.1
    assert within(seconds[(0, 1)], N, 0.45)
    assert within(seconds[(1, 0)], N, 0.05 * 0.9 / 0.95)


def test_different_types_child_takes_one_whole_parent_evenly():
    a = Behaviour(BehaviourType.FORWARD_TURN, S=300, A=150, D=Side.LEFT)
    b = Behaviour(BehaviourType.TRACK_MARKERS, S=700, A=10)
    g = rng(2)
    kids = Counter(crossover(a, b, g) for _ in range(N))
    assert set(kids) == {a, b}
    assert within(kids[a], N, 0.5)


def test_missing_parent_behaviour():
    g = rng(3)
    assert crossover(None, None, g) is None
    assert crossover(A_WB, None, g) == A_WB
    assert crossover(None, B_WB, g) == B_WB


def test_same_type_three_methods_equally_likely():
    g = rng(4)
    mean = Behaviour(BehaviourType.WANDER_BOTH, S=401, F=51, A=61, Rf=46, Ra=56)  # halves rounded up
    names = used(BehaviourType.WANDER_BOTH)
    pattern_picks = {tuple(B_WB if s else A_WB for s in p) for p in patterns(len(names))}
    counts = Counter()
    for _ in range(N):
        child = crossover(A_WB, B_WB, g)
        if child == mean:
            counts["average"] += 1
            continue
        sources = tuple(A_WB if getattr(child, n) == getattr(A_WB, n) else B_WB for n in names)
        assert all(getattr(child, n) == getattr(src, n) for n, src in zip(names, sources))
        counts["pattern-like" if sources in pattern_picks else "other"] += 1
    assert within(counts["average"], N, 1 / 3)
    # a per-attribute pick of 5 attributes lands on one of the 4 patterns with probability 4/32
    assert within(counts["pattern-like"], N, 1 / 3 + (1 / 3) * 4 / 32)
    assert within(counts["other"], N, (1 / 3) * 28 / 32)


def test_average_takes_D_from_a_random_parent():
    a = Behaviour(BehaviourType.WANDER_SINGLE, S=100, F=10, A=10, D=Side.LEFT)
    b = Behaviour(BehaviourType.WANDER_SINGLE, S=300, F=30, A=30, D=Side.RIGHT)
    g = rng(5)
    averages = [k for k in (crossover(a, b, g) for _ in range(N)) if k.S == 200]
    ds = Counter(k.D for k in averages)
    assert within(ds[Side.LEFT], len(averages), 0.5)
    assert all(k.F == 20 and k.A == 20 for k in averages)


@pytest.mark.parametrize("n", range(1, 7))
def test_patterns_give_each_parent_half_over_the_four(n):
    ps = patterns(n)
    assert len(ps) == 4
    for p in ps:
        assert abs(sum(p) - (n - sum(p))) <= 1  # equal shares (one more for odd counts)
        assert tuple(1 - x for x in p) in ps
    assert sum(sum(p) for p in ps) * 2 == 4 * n


def test_replacement_rate_is_epsilon():
    g = rng(6)
    replaced = sum(child_behaviour(None, None, g) is not None for _ in range(N))  # only replacement fills it
    assert within(replaced, N, EPSILON)


def test_mutation_rate_size_and_D():
    g = rng(7)
    b = Behaviour(BehaviourType.WANDER_BOTH, S=400, F=50, A=60, Rf=50, Ra=60)
    changed = Counter()
    ups = 0
    for _ in range(N):
        m = mutate(b, g)
        for name in used(b.T):
            before, after = getattr(b, name), getattr(m, name)
            if before != after:
                changed[name] += 1
                ratio = abs(after / before - 1)
                assert MUTATION_MIN - 0.5 / before <= ratio <= MUTATION_MAX + 0.5 / before
                ups += after > before
    for name in used(b.T):
        assert within(changed[name], N, EPSILON), name
    assert within(ups, sum(changed.values()), 0.5)
    s = Behaviour(BehaviourType.WANDER_SINGLE, S=400, F=50, A=60, D=Side.LEFT)
    assert all(mutate(s, g).D is Side.LEFT for _ in range(2000))


def test_static_turn_angle_stays_100():
    g = rng(8)
    b = Behaviour(BehaviourType.STATIC_TURN, S=400, A=100, D=Side.RIGHT)
    assert all(mutate(b, g, epsilon=1.0).A == 100 for _ in range(500))


def test_reflect_mirrors_at_the_limits():
    assert reflect(1040, 50, 800) == 560 and reflect(25, 50, 800) == 75 and reflect(400, 50, 800) == 400
    assert reflect(135, 10, 90) == 45 and reflect(120, 100, 100) == 100
    assert reflect(800, 50, 800) == 800 and reflect(50, 50, 800) == 50


@pytest.mark.parametrize("kind, lo, hi", [(BehaviourType.WANDER_SINGLE, 50, 800), (BehaviourType.REVERSE_TURN, 500, 800)])
def test_reflected_mutations_do_not_pile_speeds_on_the_limits(kind, lo, hi):
    """Mutating uniformly random speeds: clipping puts a large share of them exactly on a limit,
    reflection about as many as chance (1 / the number of values, per limit)."""
    g = rng(11)
    assert LIMITS[kind]["S"] == (lo, hi)
    speeds = g.integers(lo, hi + 1, N)
    on_limit = {}
    for bounds in ("clip", "reflect"):
        count = 0
        for s in speeds:
            b = Behaviour(kind, S=int(s), F=50 if "F" in used(kind) else None, A=60, D=Side.LEFT)
            count += mutate(b, g, epsilon=1.0, bounds=bounds).S in (lo, hi)
        on_limit[bounds] = count / N
    chance = 2 / (hi - lo + 1)
    assert on_limit["clip"] > 0.15  # section 4.3's +-20-50 % pushes many speeds past a limit
    assert on_limit["reflect"] < 3 * chance + 5 * math.sqrt(chance / N)


def test_children_never_leave_table_2_limits():
    g = rng(9)
    extremes = []
    for kind in BehaviourType:
        b = random_behaviour(g)
        while b.T != kind:
            b = random_behaviour(g)
        extremes.append(b)
    parents = extremes + [random_behaviour(g) for _ in range(200)]
    for _ in range(N):
        a, b = parents[int(g.integers(len(parents)))], parents[int(g.integers(len(parents)))]
        child = child_behaviour(a, b, g, epsilon=0.5)  # heavy mutation to probe the limits
        assert child.problems() == []


def test_breed_gives_x_children_of_8_behaviours():
    g = rng(10)
    pop = [tuple(random_behaviour(g) if g.random() < 0.7 else None for _ in range(8)) for _ in range(5)]
    kids = breed(pop, np.full(5, 0.2), g)
    assert len(kids) == 5 and all(len(k) == 8 for k in kids)
    for kid in kids:
        for b in kid:
            assert b is None or b.problems() == []
