"""The short-term phase: an idiotypic immune network over a seed file's 40 antibodies (docs/runtime.md).

Antibody i = a * 5 + k is the k-th behaviour evolved for antigen a (its "home"). Every antibody has a
paratope for every antigen: P is 40 x 8, the home entry from the seed's rank in its group
(ais_runtime/repertoire.py), every other entry from a prior (p_kin for the kin antigen, p_prior
otherwise) that reinforcement raises or lowers whenever the antibody acts on that antigen. The idiotope is derived from P: I = max(P0 - P, 0) / (p_max - p_min),
the match an antibody has lost since the seeds, antigen by antigen (0 while it holds or beats its seeded
P, 1 at most). The antibody acting on an antigen that has neither changed nor rewarded it for tau
seconds carries at least tau / evidence_s there with stall_evidence on (off by default): the seed
paper's stall rule, graded. With cycle_evidence on (off by default), the robot's odometry is evidence
too (ais_runtime/cycles.py): once it has been confined for more than cycle_onset_s, the antibody that
acted most meanwhile carries the confinement's share on the antigen it acted on, reaching 1 at
cycle_s, when it fails there ("cycle"). One control step, for the present antigen a:

    learn     the previous winner w, used on antigen a', gets the Table 4 score r:
              L[w, a'] += r,  P[w, a'] = clip(P[w, a'] + eta * r / MAX_SCORE, p_min, p_max);
              it fails on a' if L[w, a'] < replace_below, or if the antigen has not changed for stall_s;
              with cycle_evidence, the culprit fails if the robot has been confined for cycle_s
    round 1   beta = P[:, a];  the provisional winner v = argmax beta * c
    round 2   v exposes its idiotope; each antibody k recognises it by rho[k] = P[k, :] . I[v, :]:
              D[k] = (c[v] / c0) * rho[k]                         k != v, stimulated (it covers v's failures)
              D[v] = -k1 * sum_{k != v} (c[k] / c0) * rho[k]       v, suppressed by its recognisers
              S = beta + b_idio * D                                 (strength)
    Farmer    c += rate * c * D + k2 * (c0 - c), within [c_min, c_max]
    select    w = argmax S * c over all 40 (the lowest index on ties), which acts through wheels()

So an antibody that is holding its own (rewarded, or not yet penalised, on an antigen that keeps changing)
has no idiotope to expose, and the network chooses as RL only does; the evidence that it is failing
(net penalties, an unchanged and unrewarded antigen) makes it recognisable, suppresses it in proportion
and stimulates the antibodies that match where it fails.

RL only (idiotypic=False, frozen=True) selects argmax P[:, a]; frozen keeps c at c0 (Whitbrook's S2).
The mimic (mimic=True, with RL only) takes the next-ranked antibody with probability mimic_p while the
robot is stalled: the collision or near tally of Table 4's context rows has reached its limit.

A failed antibody gets P = p_min and L = 0 on that antigen only, so the others take over, the
antibodies of other groups included. Once every antibody of a's own group has failed on a, the best
of the others is recruited; when a recruit fails on a as well, the group's entries for a are restored
from the seeds (`group_resets`), since the GA's behaviours are still the best knowledge there is.
"""

from __future__ import annotations

from collections.abc import Sequence
from typing import Protocol

import numpy as np

from ais_runtime.config import NetworkConfig
from ais_runtime.kernels import idiotope, idiotypic_round, provisional, rl_round
from ais_runtime.cycles import Confinement
from ais_runtime.repertoire import home_units
from seeds.antigens import N_ANTIGENS, Antigen, Sensed
from seeds.behaviours import Behaviour, random_behaviour, wheels
from seeds.errors import UserError
from seeds.reinforcement import COLLISION_TALLY_LIMIT, MAX_SCORE, NEAR_TALLY_LIMIT, score
from seeds.seedfile import ANTIBODIES_PER_ANTIGEN, Antibody

POOL = ANTIBODIES_PER_ANTIGEN  # sections 4.2, 5.2: the behaviours of the five fittest robots per antigen
# [I] Table 1's kin antigens: an obstacle near and in collision on the same side need the same escape.
KIN = {Antigen.NEAR_RIGHT: Antigen.COLLISION_RIGHT, Antigen.NEAR_REAR: Antigen.COLLISION_REAR,
       Antigen.NEAR_LEFT: Antigen.COLLISION_LEFT}
KIN = {**{int(a): int(b) for a, b in KIN.items()}, **{int(b): int(a) for a, b in KIN.items()}}
TOP = 5  # candidates shown per step in the log (the best five activations)


class AntibodyLike(Protocol):
    behaviour: Behaviour
    L: int


def random_antibodies(rng: np.random.Generator, pool: int = POOL) -> list[list[Antibody]]:
    """The unseeded ablation: `pool` random behaviours per antigen, drawn from rng, with L = 0."""
    return [[Antibody(random_behaviour(rng), 0, None) for _ in range(pool)] for _ in range(N_ANTIGENS)]


def initial_paratopes(units: np.ndarray, cfg: NetworkConfig) -> np.ndarray:
    """Home entries of P (antigens x pool) from each seed's unit rank in its group (1 = first choice,
    repertoire.home_units), spread evenly over [p_init_lo, p_init_hi].

    Ranks, not L itself: L is cumulative, so its size grows with how long the GA robot met the antigen
    (seed L values span 0 to tens of thousands); only an order within a group compares like with like.
    """
    return cfg.p_init_lo + (cfg.p_init_hi - cfg.p_init_lo) * units


def paratope_matrix(units: np.ndarray, cfg: NetworkConfig) -> np.ndarray:
    """The initial P (antibodies x antigens) for the seeds' unit ranks (antigens x pool)."""
    groups, pool = units.shape
    home = np.repeat(np.arange(groups), pool)
    P = np.full((groups * pool, N_ANTIGENS), cfg.p_prior)
    kin = np.array([KIN.get(int(h), -1) for h in home])
    has_kin = kin >= 0
    P[np.flatnonzero(has_kin), kin[has_kin]] = cfg.p_kin
    P[np.arange(groups * pool), home] = initial_paratopes(units, cfg).ravel()
    return P


def is_stalled(sensed: Sensed) -> bool:
    """The robot is not getting away (Table 4's context rows): collision or near tally at its limit."""
    return sensed.collisions >= COLLISION_TALLY_LIMIT or sensed.nears >= NEAR_TALLY_LIMIT


class Network:
    """The idiotypic network; also a seeds.loop.Controller (act)."""

    def __init__(
        self,
        antibodies: Sequence[Sequence[AntibodyLike]],
        rng: np.random.Generator,
        config: NetworkConfig | None = None,
        *,
        idiotypic: bool = True,
        frozen: bool = False,
        mimic: bool = False,
        robots: Sequence | None = None,
    ) -> None:
        """antibodies[a][k]: the seed file's antibodies, one group per antigen code a (Table 1); robots: the
        seed file's source robots (version 2), for the rankings that use them (repertoire.py).

        idiotypic=False: no idiotypic round (S = P); with frozen=True that is RL only.
        frozen=True: concentrations stay at c0.  mimic=True: the stall alternative (RL only).
        """
        if len(antibodies) != N_ANTIGENS:
            raise UserError(f"seed file: {len(antibodies)} antigen groups, expected {N_ANTIGENS}")
        sizes = {len(g) for g in antibodies}
        if len(sizes) != 1 or 0 in sizes:
            raise UserError(f"seed file: antigen groups of sizes {sorted(sizes)}, expected one size > 0")
        if mimic and idiotypic:
            raise ValueError("the mimic is RL only plus the stall alternative: idiotypic=False")
        self.cfg = cfg = (config or NetworkConfig()).check()
        self.rng = rng
        self.idiotypic, self.frozen, self.mimic = idiotypic, frozen, mimic
        self._coin = rng.spawn(1)[0] if mimic else None  # the wheels' draws stay those of RL only
        self.pool = pool = sizes.pop()
        self.n = N_ANTIGENS * pool
        self.home = np.repeat(np.arange(N_ANTIGENS), pool)
        self.behaviours = [ab.behaviour for g in antibodies for ab in g]
        seed_L = np.array([[ab.L for ab in g] for g in antibodies], dtype=float)
        self.P0 = paratope_matrix(home_units(antibodies, robots, cfg.rank), cfg)
        self.L0 = np.zeros_like(self.P0)
        if cfg.inherit_l:
            self.L0[np.arange(self.n), self.home] = seed_L.ravel()
        self._b = cfg.b_idio if idiotypic else 0.0
        self._grow_c = idiotypic and not frozen
        self._span = cfg.p_max - cfg.p_min
        self.reset()

    def reset(self) -> None:
        """Back to the seeded state (P, c, L), as at the start of a run."""
        self.P = self.P0.copy()
        self.L = self.L0.copy()
        self.c = np.full(self.n, self.cfg.c0)
        self._unrewarded_since: float | None = None  # when the acting antibody's stall clock started
        self.failed = np.zeros(self.P.shape, dtype=bool)
        self.group_resets = self.failures = self.switches = self.recruitments = 0
        self.foreign_steps = self.stall_picks = self.steps = 0
        self.digest = 0  # a hash of the sequence of choices: two runs with equal digests chose alike
        self._last_pick = np.full(N_ANTIGENS, -1)
        self._winner: int | None = None
        self._winner_antigen = 0
        self._prev: Sensed | None = None
        self._last_change_t = 0.0
        self.confinement = Confinement(self.cfg.cycle_radius_m, self.n) if self.cfg.cycle_evidence else None
        self.S = np.zeros(self.n)
        self.activation = np.zeros(self.n)
        self.provisional: int | None = None
        self._t: float | None = None  # the time of the last step
        self.reward: int | None = None
        self.event: str | None = None

    @property
    def paratope(self) -> np.ndarray:
        """P, antibodies x antigens (antibody index a * pool + k)."""
        return self.P.copy()

    @property
    def idiotope(self) -> np.ndarray:
        """The idiotope derived from P: the match lost since the seeds, max(P0 - P, 0) / (p_max - p_min)
        (the stall share of the acting antibody, which depends on the time, is added in decide)."""
        return idiotope(self.P0, self.P, self._span)

    def stall_share(self, t: float | None) -> float:
        """tau / evidence_s (at most 1) for the acting antibody: tau is the time since the antigen changed, the
        acting antibody changed or it was last rewarded; 0 without a time."""
        if t is None or self._unrewarded_since is None:
            return 0.0
        return min(1.0, max(0.0, t - self._unrewarded_since) / self.cfg.evidence_s)

    def cycle_share(self, t: float | None) -> float:
        """The confinement's evidence at time t: 0 up to cycle_onset_s, 1 at cycle_s (0 with cycle_evidence off)."""
        if self.confinement is None:
            return 0.0
        onset = self.cfg.cycle_onset_s
        return min(1.0, max(0.0, self.confinement.seconds(t) - onset) / (self.cfg.cycle_s - onset))

    # -- one step -----------------------------------------------------------------------------

    def learn(self, reward: int, antigen: int, t: float) -> None:
        """Reinforce the previous winner with a Table 4 score, now that the antigen is `antigen`."""
        self.reward = reward
        self.event = None
        if self._winner is None:
            return
        cfg = self.cfg
        w, g = self._winner, self._winner_antigen
        self.L[w, g] += reward
        self.P[w, g] = min(cfg.p_max, max(cfg.p_min, self.P[w, g] + cfg.eta * reward / MAX_SCORE))
        if antigen != g:
            self._last_change_t = t
        if antigen != g or reward > 0:
            self._unrewarded_since = t
        if self.L[w, g] < cfg.replace_below:
            self._fail(w, g, "score")
        elif t - self._last_change_t >= cfg.stall_s:
            self._fail(w, g, "stall")
            self._last_change_t = t  # the next antibody gets its own stall_s
            if self.confinement is not None:
                self.confinement.restart(t)  # ... and the robot its own confinement
        elif self.confinement is not None and self.confinement.seconds(t) >= cfg.cycle_s:
            self._fail(*self.confinement.culprit(), "cycle")
            self.confinement.restart(t)

    def _fail(self, i: int, a: int, why: str) -> None:
        cfg = self.cfg
        self.failures += 1
        self.failed[i, a] = True
        self.P[i, a], self.L[i, a] = cfg.p_min, 0.0
        self.event = f"failed:{why}"
        group = slice(a * self.pool, (a + 1) * self.pool)
        if self.home[i] != a and self.failed[group, a].all():  # the recruit failed as well: back to the seeds
            self.P[group, a] = self.P0[group, a]
            self.L[group, a] = self.L0[group, a]
            self.failed[group, a] = False
            self.group_resets += 1
            self.event = f"failed:{why};group_reset"

    def decide(self, antigen: int, stalled: bool = False, t: float | None = None) -> int:
        """Run both rounds (and the concentrations) for the present antigen at time t (None: no stall
        clock); the winner's index. The rounds are ais_runtime/kernels.py's, on the arrays in place."""
        cfg = self.cfg
        a = int(antigen)
        c = self.c
        if self._b:
            v, idio = provisional(self.P0, self.P, c, a, self._span)
            if cfg.stall_evidence and v == self._winner and a == self._winner_antigen:
                idio[a] = max(idio[a], self.stall_share(t))
            if self.confinement is not None and (share := self.cycle_share(t)) and self.confinement.culprit() == (v, a):
                idio[a] = max(idio[a], share)
            w = idiotypic_round(self.P, c, a, v, idio, self._b, cfg.k1, cfg.c0, self._grow_c, cfg.rate, cfg.k2,
                                cfg.c_min, cfg.c_max, self.S, self.activation)
            self.provisional = v
        else:
            w = rl_round(self.P, c, a, self.S, self.activation)
        if w < 0:
            raise FloatingPointError(f"network state is not finite at step {self.steps} (config {cfg})")
        if self.mimic and stalled and self._coin.random() < cfg.mimic_p:
            w = int(np.argsort(-self.activation, kind="stable")[1])  # the next-ranked antibody
            self.stall_picks += 1
        last = self._last_pick[a]
        if w != self._winner or a != self._winner_antigen:
            self._unrewarded_since = t
        if last != -1 and last != w:
            self.switches += 1
        if self.home[w] != a:
            self.foreign_steps += 1
            if last != w:
                self.recruitments += 1
        self._last_pick[a] = w
        self._winner, self._winner_antigen = w, a
        self.digest = (self.digest * 1_000_003 + w + 1) % (1 << 61)
        self.steps += 1
        return w

    def step(self, antigen: int, t: float, reward: int | None, stalled: bool = False) -> int:
        """learn (when there is a previous action) then decide; the winner's index."""
        self._t = t
        if reward is not None:
            self.learn(reward, antigen, t)
        else:
            self.reward = self.event = None
        return self.decide(antigen, stalled, t)

    def act(self, sensed: Sensed, t: float) -> tuple[float, float]:
        """seeds.loop.Controller: score the last action, pick an antibody, return its wheel speeds."""
        reward = None if self._prev is None else score(self._prev, sensed)
        if self._prev is None:
            self._last_change_t = t
        if self.confinement is not None:
            if sensed.odometry is not None:
                self.confinement.update(t, sensed.odometry)
            else:  # no trustworthy position (an impossible reading, seeds.odometry): no evidence until the next
                self.confinement.restart(None)
        w = self.step(int(sensed.antigen), t, reward, self.mimic and is_stalled(sensed))
        if self.confinement is not None:
            self.confinement.used(w, int(sensed.antigen))
        self._prev = sensed
        marker = sensed.marker
        return wheels(self.behaviours[w], None if marker is None else marker.x, self.rng)

    # -- introspection --------------------------------------------------------------------------

    @property
    def winner(self) -> int | None:
        """Index a * pool + k of the antibody acting now."""
        return self._winner

    @property
    def chosen(self) -> tuple[int, int] | None:
        """(home antigen, k) of the antibody acting now."""
        return None if self._winner is None else divmod(self._winner, self.pool)

    def introspect(self) -> dict:
        """The last step for the log: the chosen antibody, the best candidates' state and, with
        cycle_evidence, the confinement's evidence."""
        w, a = self._winner, self._winner_antigen
        top = np.argsort(-self.activation, kind="stable")[:TOP]
        out = {
            "chosen": list(divmod(w, self.pool)),
            "behaviour": str(self.behaviours[w]),
            "candidates": [int(i) for i in top],
            "activation": [round(float(x), 6) for x in self.activation[top]],
            "concentration": [round(float(x), 6) for x in self.c[top]],
            "stimulation": [round(float(x), 6) for x in self.S[top]],
            "paratope": [round(float(x), 6) for x in self.P[top, a]],
            "reward": self.reward,
        }
        if self.confinement is not None:
            out["cycle"] = round(self.cycle_share(self._t), 4)
        if self.event:
            out["event"] = self.event
        return out
