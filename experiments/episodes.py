"""One controller episode in the simulator: the hand-designed baseline or the idiotypic network (with
the runtime's ablation switches), optionally under a reality-gap perturbation.

An episode with seed s is exactly `seedtool run --robot sim:WORLD --engine E --seed s [--controller hand |
--ablation A --seeds FILE]`: the simulator is reset with s and the controller's generator is
`default_rng(s)`, as `seedtool run` does, so any episode of a report can be replayed and watched.
"""

from __future__ import annotations

from dataclasses import astuple, fields
from functools import lru_cache

import numpy as np

from ais_runtime.controllers import HAND  # the hand-designed controller's name in an episode spec
from seeds.metrics import quality
from sim.engines import DEFAULT_ENGINE, LEGACY_ENGINE, check_engine

_ROBOTS: dict = {}  # per process: one simulator per (world, perturbation), reset for each episode


def episode_spec(world: str, controller: str, seed: int, *, ablation: str = "none", seeds: str | None = None,
                 perturbation: dict | None = None, collision_rule: str | None = None,
                 config: dict | None = None, source: int | None = None, engine: str = DEFAULT_ENGINE) -> dict:
    """A unit spec; `seeds` is a seed file's JSON text (so a remote worker needs no shared files);
    collision_rule: sim/supervisor.py's (default: its DEFAULT_COLLISION_RULE); `config`: network
    constants that differ from the defaults (ais_runtime/config.py), if any; `source`: which source
    robot runs alone (controller "robot"); engine: sim/engines.py's."""
    from sim.supervisor import DEFAULT_COLLISION_RULE

    spec = {"kind": "episode", "world": world, "controller": controller, "ablation": ablation,
            "seeds": seeds, "seed": int(seed), "perturbation": perturbation,
            "collision_rule": collision_rule or DEFAULT_COLLISION_RULE, "engine": check_engine(engine)}
    if source is not None:
        spec["source"] = int(source)
    return spec | {"config": config} if config else spec


def level_of(knobs: dict | None, engine: str) -> tuple[dict | None, str]:
    """(perturbation, engine) of an experiment level's knobs (experiments/gap.py LEVELS: perturbation
    knobs, or "engine") in an experiment run on `engine`."""
    knobs = dict(knobs or {})
    engine = knobs.pop("engine", engine)
    return knobs or None, engine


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


def robot(world: str, perturbation: dict | None = None, engine: str = DEFAULT_ENGINE):
    """This process's simulator for the world (and perturbation) in the engine, built once."""
    from sim.robot import SimRobot

    pert = perturbation_of(perturbation)
    key = (world, astuple(pert), engine)
    if key not in _ROBOTS:
        _ROBOTS[key] = SimRobot(world, seed=0, perturbation=pert, engine=engine)
    return _ROBOTS[key]


@lru_cache(maxsize=16)
def _seed_file(text: str):
    """A seed file from its JSON text, parsed once per process (it is immutable)."""
    from seeds import seedfile

    return seedfile.loads(text.encode(), "json")


def controller_of(spec: dict, rng: np.random.Generator):
    from ais_runtime.config import config_from_dict
    from ais_runtime.controllers import VARIANTS, make_controller

    seeded = spec["controller"] != HAND and VARIANTS[spec["ablation"]].seeded
    seeds = _seed_file(spec["seeds"]) if seeded else None
    config = config_from_dict(spec["config"], "episode config") if spec.get("config") else None
    return make_controller(spec["controller"], spec["ablation"], seeds, rng, config, spec.get("source", 0))


def run_episode(spec: dict, observe=None):
    """(final Status, controller, robot) of the episode; observe(controller, t, sensed, speeds) after each step."""
    from seeds.loop import run

    from sim.supervisor import DEFAULT_COLLISION_RULE

    seed = spec["seed"]
    sim = robot(spec["world"], spec["perturbation"], spec.get("engine", LEGACY_ENGINE))
    rng = np.random.default_rng(seed)
    controller = controller_of(spec, rng)
    sim.reset(seed)
    sim.supervisor.collision_rule = spec.get("collision_rule", DEFAULT_COLLISION_RULE)
    on_step = None if observe is None else (lambda t, sensed, speeds: observe(controller, t, sensed, speeds))
    return run(sim, controller, on_step=on_step), controller, sim


def run_unit(spec: dict) -> dict:
    status, controller, sim = run_episode(spec)
    completed = bool(status.completed)
    return {"seed": spec["seed"], "completed": completed, "time_s": round(float(status.time_s), 3),
            "collisions": int(status.collisions), "doors": int(status.doors), "t_i": float(status.t_i),
            "q": quality(status.time_s, status.collisions) if completed else None,
            "stalls": int(status.stalls), "stall_durations": [round(d, 3) for d in sim.supervisor.stall_durations()],
            **{k: getattr(controller, k, None) for k in NETWORK_COUNTS}}


NETWORK_COUNTS = ("switches", "recruitments", "foreign_steps", "stall_picks", "failures", "group_resets", "digest")
