"""`seedtool evolve` / `export` on the real simulator: worker-count independence, resume after a kill,
capped runs, and the refusals. A sealed test world (the finish line lies outside the room) keeps every
generation unconverged, so a two-generation run has something left to do after its first checkpoint."""

from __future__ import annotations

import json
import os
import signal
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

from ga import run as garun
from ga.evaluate import Evaluator, Task
from ga.population import genome_to_plain
from seeds.behaviours import random_behaviour
from seeds import seedfile
from seeds.errors import UserError
from seedtool.evolve import evolve, export
from tiny_worlds import SEALED, reachable

OPEN = reachable()  # finish reachable: short runs
SEEDTOOL = [sys.executable, "-c", "from seedtool.cli import main; main()"]
ARGS = ["--scheme", "single-5", "--generations", "2", "--seed", "3"]


def _evolve(world, out, workers, **kw):
    kw = {"scheme": "single-5", "seed": 3, "generations": 2, "criteria": None, "resume": None, "quiet": True,
          "scheduler": None, "collision_rule": None, "eval_repeats": None, "crn": None, "mutation": None} | kw
    evolve(world=None if world is None else str(world), workers=workers, out=out, **kw)


def _content(path: Path) -> dict:
    doc = json.loads(path.read_text())
    return {"metrics": doc["metrics"], "antigens": doc["antigens"]}


@pytest.fixture(scope="module")
def runs(tmp_path_factory):
    root = tmp_path_factory.mktemp("ga")
    world = root / "sealed.toml"
    world.write_text(SEALED)
    one = root / "one-worker"
    _evolve(world, one, workers=1)

    killed = root / "killed"
    proc = subprocess.Popen([*SEEDTOOL, "evolve", "--world", str(world), *ARGS, "--workers", "2", "--out", str(killed)],
                            stdout=subprocess.PIPE, stderr=subprocess.DEVNULL, text=True, start_new_session=True)
    try:
        for line in proc.stdout:  # one line per generation, printed after its checkpoint is written
            if line.startswith("gen  0"):
                break
        else:
            pytest.fail("seedtool evolve ended before its first generation")
    finally:
        try:
            os.killpg(proc.pid, signal.SIGKILL)  # the run, its forkserver and workers: mid-generation 1
        except ProcessLookupError:
            pass
        proc.wait(timeout=30)
        proc.stdout.close()
    interrupted = json.loads((killed / garun.MANIFEST).read_text())
    with pytest.raises(UserError, match="not finished"):
        garun.finished_seedfile(killed)
    resumed = subprocess.run([*SEEDTOOL, "evolve", "--resume", str(killed), "--workers", "2"],
                             capture_output=True, text=True, timeout=120)
    assert resumed.returncode == 0, resumed.stderr
    return {"world": world, "one": one, "killed": killed, "interrupted": interrupted, "resume_out": resumed.stdout}


def test_resume_after_kill_equals_uninterrupted_run_with_other_worker_count(runs):
    assert runs["interrupted"]["status"] == "running"
    assert "resuming" in runs["resume_out"] and "gen  1" in runs["resume_out"]
    one, killed = runs["one"], runs["killed"]
    assert _content(one / garun.SEED_FILE) == _content(killed / garun.SEED_FILE)
    ck1 = json.loads((one / garun.CHECKPOINT).read_text())
    ck2 = json.loads((killed / garun.CHECKPOINT).read_text())
    assert ck1["generation"] == ck2["generation"] and ck1["rng"] == ck2["rng"]
    manifest = json.loads((killed / garun.MANIFEST).read_text())
    assert manifest["status"] == "done" and len(manifest["resumed"]) == 1
    events = (killed / garun.EVENTS).read_text().splitlines()
    assert [json.loads(e)["generation"] for e in events] == [0, 1]


def test_evaluation_independent_of_worker_count(tmp_path):
    world = tmp_path / "open.toml"
    world.write_text(OPEN)
    g = np.random.default_rng(11)
    tasks = [Task((5, 2, p, i), genome_to_plain(tuple(random_behaviour(g) if g.random() < 0.6 else None
                                                      for _ in range(8))))
             for p in range(2) for i in range(4)]
    with Evaluator(str(world), 1) as one, Evaluator(str(world), 2) as two:
        a, b = one.map(tasks), two.map(tasks)
        again = two.map(tasks[::-1])[::-1]  # another order on reused workers
    assert a == b == again
    assert len({r.t for r in a}) > 1


def test_dask_cluster_evaluations_give_the_local_run(runs, tmp_path):
    distributed = pytest.importorskip("distributed")
    with distributed.LocalCluster(n_workers=2, threads_per_worker=1, processes=True, host="127.0.0.1",
                                  dashboard_address=None) as cluster:
        _evolve(runs["world"], tmp_path / "dask", workers=1, scheduler=cluster.scheduler_address)
    assert _content(tmp_path / "dask" / garun.SEED_FILE) == _content(runs["one"] / garun.SEED_FILE)


def test_unreachable_scheduler_is_one_line(runs, tmp_path, monkeypatch):
    pytest.importorskip("distributed")
    monkeypatch.setattr("ga.evaluate.SCHEDULER_TIMEOUT_S", 1)
    with pytest.raises(UserError, match="--scheduler tcp://127.0.0.1:9: cannot reach"):
        _evolve(runs["world"], tmp_path / "nowhere", workers=1, scheduler="tcp://127.0.0.1:9")


def test_capped_run_files(runs):
    one = runs["one"]
    assert seedfile.problems(one / garun.SEED_FILE) == []
    sf = seedfile.load(one / garun.SEED_FILE)
    assert sf.provenance.generations == 2 and sf.provenance.criterion is None
    assert sf.provenance.world == "sealed" and sf.provenance.scheme == "single-5" and sf.provenance.seed == 3
    assert seedfile.load(one / garun.SEED_TWIN) == sf
    assert (one / garun.PLOT).read_bytes()[:4] == b"\x89PNG"
    manifest = json.loads((one / garun.MANIFEST).read_text())
    assert manifest["status"] == "done" and manifest["config"]["generations"] == 2
    assert set(manifest["versions"]) >= {"seedtool", "python", "numpy", "pybullet"}
    event = json.loads((one / garun.EVENTS).read_text().splitlines()[-1])
    assert {"t_n", "c_n", "f_n", "criterion", "populations"} <= set(event)
    assert set(event["populations"][0]) == {"best_t", "best_c", "best_mu", "mean_t", "mean_c", "mean_mu"}


def test_export_formats(runs, tmp_path):
    out_json, out_mp = tmp_path / "a.seed.json", tmp_path / "a.seed.msgpack"
    export(run=runs["one"], output=out_json, fmt=None)
    export(run=runs["one"], output=out_mp, fmt="msgpack")
    assert seedfile.load(out_json) == seedfile.load(out_mp) == seedfile.load(runs["one"] / garun.SEED_FILE)
    with pytest.raises(UserError, match="must end in .json"):
        export(run=runs["one"], output=tmp_path / "x.seed.msgpack", fmt="json")


def test_resume_of_a_finished_run_changes_nothing(runs):
    before = (runs["one"] / garun.SEED_FILE).read_bytes()
    _evolve(None, None, workers=1, scheme=None, seed=None, generations=None, resume=runs["one"])
    assert (runs["one"] / garun.SEED_FILE).read_bytes() == before


def test_refusals(runs, tmp_path):
    with pytest.raises(UserError, match="--scheme 7y"):
        _evolve(runs["world"], tmp_path / "a", 1, scheme="7y")
    with pytest.raises(UserError, match="no-such-world"):
        _evolve("no-such-world", tmp_path / "b", 1)
    with pytest.raises(UserError, match="holds a run"):
        _evolve(runs["world"], runs["one"], 1)
    with pytest.raises(UserError, match="not a run directory"):
        _evolve(None, None, 1, scheme=None, seed=None, generations=None, resume=tmp_path)
    with pytest.raises(UserError, match="keeps its own configuration"):
        _evolve(None, None, 1, resume=runs["one"])
    with pytest.raises(UserError, match="--collision-rule: collision rule 'bumps'"):
        _evolve(runs["world"], tmp_path / "c", 1, collision_rule="bumps")
    with pytest.raises(UserError, match="--mutation wrap"):
        _evolve(runs["world"], tmp_path / "d", 1, mutation="wrap")
    with pytest.raises(UserError, match="drop --eval-repeats"):
        _evolve(None, None, 1, scheme=None, seed=None, generations=None, resume=runs["one"], eval_repeats=2)
    broken = tmp_path / "broken"
    broken.mkdir()
    for name in (garun.MANIFEST, garun.CHECKPOINT):
        (broken / name).write_bytes((runs["one"] / name).read_bytes())
    manifest = json.loads((broken / garun.MANIFEST).read_text())
    (broken / garun.MANIFEST).write_text(json.dumps(manifest | {"status": "interrupted"}))
    with pytest.raises(UserError, match="not finished"):
        export(run=broken, output=tmp_path / "x.seed.json", fmt=None)
    text = (broken / garun.CHECKPOINT).read_text()
    (broken / garun.CHECKPOINT).write_text(text.replace('"t":[[', '"t":[[1.5,', 1))
    with pytest.raises(UserError, match="damaged checkpoint"):
        _evolve(None, None, 1, scheme=None, seed=None, generations=None, resume=broken)
    (broken / garun.CHECKPOINT).write_text(text[: len(text) // 2])
    with pytest.raises(UserError, match="damaged checkpoint"):
        _evolve(None, None, 1, scheme=None, seed=None, generations=None, resume=broken)


def test_evaluation_options_reach_the_run_config(tmp_path):
    world = tmp_path / "open.toml"
    world.write_text(OPEN)
    _evolve(world, tmp_path / "run", 1, generations=1, collision_rule="onset", eval_repeats=2, crn=True, mutation="clip")
    config = json.loads((tmp_path / "run" / garun.MANIFEST).read_text())["config"]
    assert {k: config[k] for k in ("collision_rule", "eval_repeats", "crn", "mutation")} == {
        "collision_rule": "onset", "eval_repeats": 2, "crn": True, "mutation": "clip"}
    _evolve(world, tmp_path / "default", 1, generations=1)
    config = json.loads((tmp_path / "default" / garun.MANIFEST).read_text())["config"]
    assert (config["collision_rule"], config["eval_repeats"], config["crn"], config["mutation"]) == ("steps", 1, False, "reflect")


def test_cli_user_error_is_one_line(tmp_path):
    r = subprocess.run([*SEEDTOOL, "evolve", "--scheme", "single-3", "--out", str(tmp_path / "x")],
                       capture_output=True, text=True, timeout=60)
    assert r.returncode == 2
    assert r.stderr.strip().splitlines() == ["seedtool: error: --scheme single-3: a single population needs at least 5 robots"]
