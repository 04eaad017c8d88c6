"""The pre-registered primary comparisons (experiments/primary.py) and the user's path
(experiments/userpath.py): their units, the best robot a file names, the reports from known results,
and one small real run of `seedtool experiment primary` through the CLI."""

from __future__ import annotations

import json
from pathlib import Path

import pytest

from ais_runtime.controllers import ROBOT, reference_seeds
from experiments import primary, userpath
from experiments.runner import Store
from seeds import seedfile
from seeds.seedfile import Reevaluation, SourceRobot
from inproc import cli

needs_reference = pytest.mark.skipif(not reference_seeds("world1").is_file(), reason="no reference seeds")


def _with_reeval(sf, fitness):
    robots = tuple(SourceRobot(a.origin.population, a.origin.robot, 100.0, 5.0,
                               Reevaluation(40, 30, f - 10.0, 10.0, (f - 10 + 80) / 2))
                   for a, f in zip(sf.antibodies[0], fitness))
    return seedfile.SeedFile(sf.provenance, sf.metrics, sf.antibodies, robots)


@needs_reference
def test_the_best_robot_is_the_lowest_re_evaluated_fitness_else_the_gas_fittest(tmp_path):
    v1 = seedfile.load(Path(__file__).parent / "data" / "world1-5x5-v1.seed.json")  # 0.2.0's World 1 file
    assert primary.best_robot(v1) == 0  # version 1: no re-evaluation, the GA's own order
    sf = seedfile.load(reference_seeds("world1"))
    fitness = [r.reeval.fitness for r in sf.robots]
    assert primary.best_robot(sf) == fitness.index(min(fitness)) != 0  # the shipped file: its re-evaluation decides
    assert primary.best_robot(_with_reeval(sf, (500.0, 300.0, 900.0, 300.0, 400.0))) == 1  # a tie: the lower index
    path = tmp_path / "w1.seed.json"
    seedfile.save(_with_reeval(sf, (500.0, 600.0, 900.0, 300.0, 400.0)), path)
    units = primary.units({"world1": path}, repeats=2, first=50)
    assert len(units) == 2 * 2 * 3
    robots = [u for u in units if u.spec["controller"] == ROBOT]
    assert {u.spec["source"] for u in robots} == {3} and {u.spec["seed"] for u in robots} == {50, 51}
    by_key = {u.key: u.spec for u in units}
    assert by_key["primary/world1/transfer/rl-only/e001"]["world"] == "world2"
    for arm in primary.ARMS:  # the three arms of a situation share each episode's seed
        assert by_key[f"primary/world1/home/{arm}/e001"]["seed"] == 51


def _run(completed, t=300.0, c=5, digest=None, seed=0):
    return {"seed": seed, "completed": completed, "time_s": t if completed else 1250.0, "collisions": c, "doors": 2,
            "t_i": t if completed else 1750.0, "q": (t + 8 * c) / 2 if completed else None, "stalls": 0,
            "stall_durations": [], "digest": digest}


@needs_reference
def test_the_primary_report_tests_completion_in_one_holm_family(tmp_path):
    """World 1 seeds at home: the network finishes all 30, RL only the same runs (identical), the best
    robot 10 of 30; in World 2 all three finish alike except RL only, which fails 3."""
    results = {}
    for e in range(30):
        key = f"e{e:03d}"
        net = _run(True, digest=7, seed=e)
        results[f"primary/world1/home/network/{key}"] = net
        results[f"primary/world1/home/rl-only/{key}"] = net
        results[f"primary/world1/home/best-robot/{key}"] = _run(e < 10, seed=e)
        results[f"primary/world1/transfer/network/{key}"] = _run(True, digest=e, seed=e)
        results[f"primary/world1/transfer/rl-only/{key}"] = _run(e >= 3, digest=e + 100, seed=e)
        results[f"primary/world1/transfer/best-robot/{key}"] = _run(True, seed=e)
    path = primary.write_report(tmp_path, results, {"world1": reference_seeds("world1")}, "header")
    text = path.read_text()
    completion = text[text.index("## Completion"):text.index("## q_all")]
    rows = {line.split("|")[1].strip(): line for line in completion.splitlines() if line.startswith("| network vs")}
    assert "identical" in rows["network vs RL only, world1 seeds at home"]
    assert "+66.7" in rows["network vs the best robot alone, world1 seeds at home"]
    assert "**better**" in rows["network vs the best robot alone, world1 seeds at home"]
    assert "+10.0" in rows["network vs RL only, world1 seeds in world2"]
    assert "better" not in rows["network vs RL only, world1 seeds in world2"]  # 3 discordant pairs cannot show it
    assert "Holm over the 3 tested" in text
    tests = (tmp_path / primary.TESTS).read_text().splitlines()
    assert tests[0].startswith("comparison,measure,test") and len(tests) == 1 + 2 * 4


@needs_reference
def test_the_user_path_report_puts_the_network_beside_its_five_robots(tmp_path):
    sf = _with_reeval(seedfile.load(reference_seeds("world1")), (1.0, 2.0, 3.0, 4.0, 5.0))
    ga = {"userpath-ga/world1/s0": {"config": {"world": "world1"}, "seedfile": seedfile.to_plain(sf)}}
    units = userpath.episode_units(ga, episodes_n=3, first=9000)
    assert len(units) == 3 + 3 * len(userpath.ARMS)
    assert {u.spec["seed"] for u in units} == {9000, 9001, 9002}
    assert json.loads(units[-1].spec["seeds"])["robots"][0]["reeval"]["episodes"] == 40
    results = {}
    for e in range(4):
        key = f"e{e:03d}"
        results[f"userpath/world1/hand/{key}"] = _run(e == 0, seed=e)
        results[f"userpath/world1/s0/network/{key}"] = _run(True, seed=e)
        results[f"userpath/world1/s0/rl-only/{key}"] = _run(e < 2, seed=e)
        for k in range(userpath.POOL):
            results[f"userpath/world1/s0/robot-{k}/{key}"] = _run(k <= e, seed=e)
    text = userpath.write_report(tmp_path, ga, results, "header").read_text()
    assert "| world1 K=0 | 4 / " in text and "| 2 / " in text  # the network 4 of 4, RL only 2
    assert "the mean of the five robots alone 2.0" in text and "At least as often: yes" in text
    assert "30/40, 30/40" in text  # the file's own re-evaluation beside it
    assert "Hand-designed controller, the same episodes: 1/4" in text


@needs_reference
def test_experiment_primary_runs_through_the_cli_and_resumes(tmp_path, monkeypatch):
    monkeypatch.chdir(tmp_path)
    args = ["experiment", "primary", "--repeats", "1", "--first-seed", "3", "--workers", "1", "-q", "--engine",
            "compiled", "--out", "p"]  # the experiment's plumbing, on the fast engine (it tests no engine)
    first = cli(*args)
    assert first.code == 0, first.err
    report = (tmp_path / "p" / primary.REPORT).read_text()
    assert report.count("| network vs") == 2 * 8  # both families, eight comparisons each
    stored = Store(tmp_path / "p").scan(primary.TRIAL)
    assert len(stored) == 2 * 2 * 3 and {r["seed"] for r in stored.values()} == {3}
    again = cli(*args)
    assert again.code == 0 and (tmp_path / "p" / primary.REPORT).read_text().splitlines()[4:] == report.splitlines()[4:]
