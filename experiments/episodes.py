"""One controller episode in the simulator: the hand-designed baseline or the idiotypic network (with
the runtime's ablation switches), optionally under a reality-gap perturbation.

An episode with seed s is exactly `seedtool run --robot sim:WORLD --seed s [--controller hand |
--ablation A --seeds FILE]`: the simulator is reset with s and the controller's generator is
`default_rng(s)`, as `seedtool run` does, so any episode of a report can be replayed and watched.
"""

from __future__ import annotations

from dataclasses import astuple, fields

import numpy as np

from seeds.metrics import quality

HAND = "hand"  # the controller names of an episode spec
AIS = "ais"
_ROBOTS: dict = {}  # per process: one simulator per (world, perturbation), reset for each episode


def episode_spec(world: str, controller: str, seed: int, *, ablation: str = "none", seeds: str | None = None,
                 perturbation: dict | None = None, collision_rule: str | None = None) -> dict:
    """A unit spec; `seeds` is a seed file's JSON text (so a remote worker needs no shared files);
    collision_rule: sim/supervisor.py's (default: its DEFAULT_COLLISION_RULE)."""
    from sim.supervisor import DEFAULT_COLLISION_RULE

    return {"kind": "episode", "world": world, "controller": controller, "ablation": ablation,
            "seeds": seeds, "seed": int(seed), "perturbation": perturbation,
            "collision_rule": collision_rule or DEFAULT_COLLISION_RULE}


def perturbation_of(plain: dict | None):
    from sim.robot import Perturbation

    if not plain:
        return Perturbation()
    values = dict(plain)
    if "colour_shift" in values:
        values["colour_shift"] = tuple(int(v) for v in values["colour_shift"])
    return Perturbation(**values)


def perturbation_plain(p) -> dict:
    return {f.name: (list(v) if isinstance(v, tuple) else v) for f, v in zip(fields(p), astuple(p))}


def robot(world: str, perturbation: dict | None = None):
    """This process's simulator for the world (and perturbation), built once."""
    from sim.robot import SimRobot

    pert = perturbation_of(perturbation)
    key = (world, astuple(pert))
    if key not in _ROBOTS:
        _ROBOTS[key] = SimRobot(world, seed=0, perturbation=pert)
    return _ROBOTS[key]


def controller_of(spec: dict, rng: np.random.Generator):
    if spec["controller"] == HAND:
        from ais_runtime.hand import HandController

        return HandController(rng)
    from ais_runtime.network import Network, random_antibodies
    from seeds import seedfile
    from seedtool.run import SWITCHES, Ablation

    ablation = Ablation(spec["ablation"])
    idiotypic, frozen = SWITCHES[ablation]
    if ablation is Ablation.unseeded:
        antibodies = random_antibodies(rng)
    else:
        antibodies = seedfile.loads(spec["seeds"].encode(), "json").antibodies
    return Network(antibodies, rng, idiotypic=idiotypic, frozen=frozen)


def run_unit(spec: dict) -> dict:
    from seeds.loop import run

    seed = spec["seed"]
    from sim.supervisor import DEFAULT_COLLISION_RULE

    sim = robot(spec["world"], spec["perturbation"])
    rng = np.random.default_rng(seed)
    controller = controller_of(spec, rng)
    sim.reset(seed)
    sim.supervisor.collision_rule = spec.get("collision_rule", DEFAULT_COLLISION_RULE)
    status = run(sim, controller)
    completed = bool(status.completed)
    return {"completed": completed, "time_s": round(float(status.time_s), 3), "collisions": int(status.collisions),
            "doors": int(status.doors), "t_i": float(status.t_i),
            "q": quality(status.time_s, status.collisions) if completed else None,
            "switches": getattr(controller, "switches", None), "failures": getattr(controller, "failures", None),
            "group_resets": getattr(controller, "group_resets", None)}
