"""Evaluation options of the GA: the 0.1.0 behaviour reproduced bit for bit, episodes per evaluation,
common random numbers, and how a manifest without these options is read."""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pytest

from ga import run as garun
from ga import rundir
from ga.config import RunConfig
from ga.evaluate import Evaluator, Task, episode, episode_key, evaluate
from ga.population import empty_genome, genome_from_plain, genome_to_plain
from seeds.behaviours import random_behaviour
from sim.robot import SimRobot
from sim.world import parse_world
from tiny_worlds import reachable

BASELINE = json.loads((Path(__file__).parent / "data" / "ga-baseline.json").read_text())


def _world(tmp_path: Path, curve: str = "webots-a") -> Path:
    """The baseline's world; seedtool 0.1.0's IR curve was table A (sim/epuck.py WEBOTS_A)."""
    world = tmp_path / "tiny.toml"
    world.write_text(f'ir_curve = "{curve}"\n' + reachable(finish_x=BASELINE["finish_x"]))
    return world


@pytest.mark.slow
def test_one_episode_onset_rule_and_clipping_reproduce_seedtool_0_1_0_bit_for_bit(tmp_path):
    """tests/data/ga-baseline.json was recorded with seedtool 0.1.0's code (its commit is in the file)."""
    run_dir = tmp_path / "run"
    config = RunConfig(world=str(_world(tmp_path)), world_name="sealed", scheme=BASELINE["scheme"],
                       seed=BASELINE["seed"], generations=BASELINE["generations"], criteria="world1",
                       collision_rule="onset", eval_repeats=1, crn=False, mutation="clip", reeval=0,
                       engine="pybullet")  # 0.1.0's engine
    rundir.new_run(run_dir, config, "test")
    garun.evolve(run_dir, 1, display=False)
    ck = json.loads((run_dir / rundir.CHECKPOINT).read_text())
    sf = json.loads((run_dir / rundir.SEED_FILE).read_text())
    new = ("uses", "age", "life_s")  # counted since 0.3.0 (ga/controller.py), not part of 0.1.0's record
    assert {k: v for k, v in ck["generation"].items() if k not in new} == BASELINE["generation"]
    assert ck["rng"] == BASELINE["rng"]
    assert [{k: v for k, v in h.items() if k != "wall_s"} for h in ck["history"]] == BASELINE["history"]
    antigens = [{**a, "antibodies": [{k: v for k, v in ab.items() if k not in ("uses", "life_s")}
                                     for ab in a["antibodies"]]} for a in sf["antigens"]]
    assert (sf["metrics"], antigens) == (BASELINE["metrics"], BASELINE["antigens"])


def test_a_0_1_0_manifest_is_read_with_0_1_0_behaviour():
    plain = {"world": "world1", "world_name": "world1", "scheme": "5x5", "seed": 0, "generations": None,
             "criteria": "world1"}
    config = RunConfig.from_plain(plain)
    assert (config.collision_rule, config.eval_repeats, config.crn, config.mutation) == ("onset", 1, False, "clip")
    assert config.engine == "pybullet"  # every run before engines had names
    assert RunConfig.from_plain(plain | {"collision_rule": "steps"}).collision_rule == "steps"
    assert RunConfig.from_plain(plain | {"engine": "compiled"}).engine == "compiled"
    for bad in ({"eval_repeats": 0}, {"collision_rule": "bumps"}, {"mutation": "wrap"}, {"engine": "bullet"}):
        with pytest.raises(Exception):
            RunConfig.from_plain(plain | bad)


@pytest.fixture(scope="module")
def robot():
    r = SimRobot(parse_world(__import__("tomllib").loads(reachable(finish_x=BASELINE["finish_x"]))), seed=0,
                 engine="compiled")  # the GA's evaluation logic, on the fast engine
    yield r
    r.close()


def _genome(seed: int) -> list:
    g = np.random.default_rng(seed)
    return genome_to_plain(tuple(random_behaviour(g) for _ in range(8)))


def test_repeats_are_the_mean_of_episodes_that_carry_the_robot_over(robot):
    genome = genome_to_plain(empty_genome())  # behaviours drawn as antigens are met, then kept
    key = (5, 2, 0, 3)
    one = evaluate(robot, Task(key, genome, "steps", 1).plain())
    three = evaluate(robot, Task(key, genome, "steps", 3).plain())
    behaviours, L, ts, cs = genome_from_plain(genome), None, [], []
    for r in range(3):
        status, controller = episode(robot, behaviours, L, episode_key(key, r), "steps")
        behaviours, L = controller.behaviours, controller.L
        ts.append(status.t_i)
        cs.append(status.collisions)
    assert ts[0] == one["t"] and cs[0] == one["c"]  # the first episode is the single episode
    assert three["t"] == pytest.approx(np.mean(ts)) and three["c"] == pytest.approx(np.mean(cs))
    assert three["genome"] == genome_to_plain(behaviours) and three["L"] == list(L)
    assert len(set(zip(ts, cs))) > 1  # the episodes differ, so the mean is not just one of them


def test_common_random_numbers_give_equal_robots_equal_results_within_a_generation(robot):
    genome = genome_to_plain(empty_genome())  # random behaviours drawn as antigens are met
    tasks = [Task((9, 4, p, i), genome, "steps", 1, crn) for crn in (False, True) for p, i in ((0, 0), (1, 3))]
    out = [evaluate(robot, t.plain()) for t in tasks]
    assert out[2] == out[3]  # CRN: the same seeds, the same run
    assert out[0] != out[1]  # without: each robot its own
    other_generation = evaluate(robot, Task((9, 5, 0, 0), genome, "steps", 1, True).plain())
    assert other_generation != out[2]


def test_evaluator_passes_the_options_to_its_workers(tmp_path):
    world = _world(tmp_path)
    tasks = [Task((1, 0, 0, i), _genome(i), "contact", 2, True) for i in range(3)]
    with Evaluator(str(world), 2, engine="compiled") as pool:
        remote = pool.map(tasks)
    with Evaluator(str(world), 1, engine="compiled") as local:
        here = local.map(tasks)
    assert remote == here
