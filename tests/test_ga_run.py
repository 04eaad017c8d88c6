"""`seedtool evolve` / `export` on the real simulator: worker-count independence, resume after a kill,
capped runs, and the refusals. A sealed test world (the finish line lies outside the room) keeps every
generation unconverged, so a two-generation run has something left to do after its first checkpoint."""

from __future__ import annotations

import json
import os
import shutil
import signal
import subprocess
import sys
import time
from pathlib import Path

import numpy as np
import pytest

from ga import checkpoint, rundir
from ga import run as garun
from ga.evaluate import Evaluator, Task
from ga.population import genome_to_plain
from seeds.behaviours import random_behaviour
from seeds import seedfile
from seeds.errors import UserError
from seedtool.evolve import evolve, export
from inproc import cli
from spawned import Spawned
from tiny_worlds import SEALED, reachable

OPEN = reachable()  # finish reachable: short runs
SEEDTOOL = [sys.executable, "-c", "from seedtool.cli import main; main()"]
GENERATION_S = 120  # the longest a test generation may take on a loaded 2-core machine
ARGS = ["--scheme", "single-5", "--generations", "2", "--seed", "3", "--reeval", "2", "--engine", "compiled"]  # fast engine


def _evolve(world, out, workers, **kw):
    kw = {"scheme": "single-5", "seed": 3, "generations": 2, "criteria": None, "resume": None, "quiet": True,
          "scheduler": None, "collision_rule": None, "eval_repeats": None, "crn": None, "mutation": None,
          "reeval": None if kw.get("resume") else 2, "engine": None if kw.get("resume") else "compiled",
          "rerun": None} | kw
    evolve(world=None if world is None else str(world), workers=workers, out=out, **kw)


def _content(path: Path) -> dict:
    doc = json.loads(path.read_text())
    return {"metrics": doc["metrics"], "robots": doc["robots"], "antigens": doc["antigens"]}


@pytest.fixture(scope="module")
def runs(tmp_path_factory):
    root = tmp_path_factory.mktemp("ga")
    world = root / "sealed.toml"
    world.write_text(SEALED)
    one = root / "one-worker"
    _evolve(world, one, workers=1)

    killed = root / "killed"
    proc = Spawned([*SEEDTOOL, "evolve", "--world", str(world), *ARGS, "--workers", "2", "--out", str(killed)],
                   new_session=True)
    try:
        proc.until("gen  0", timeout=GENERATION_S)  # one line per generation, printed after its checkpoint
        alive = {"manifest": (killed / rundir.MANIFEST).read_bytes(), "pid": proc.pid,
                 "resume": cli("evolve", "--resume", str(killed), "--workers", "1", "-q")}
        alive["after"] = (killed / rundir.MANIFEST).read_bytes()
    finally:
        try:
            os.killpg(proc.pid, signal.SIGKILL)  # the run, its forkserver and workers: mid-generation 1
        except ProcessLookupError:
            pass
        proc.wait(30)
    interrupted = json.loads((killed / rundir.MANIFEST).read_text())
    with pytest.raises(UserError, match="not finished"):
        rundir.finished_seedfile(killed)
    resumed = subprocess.run([*SEEDTOOL, "evolve", "--resume", str(killed), "--workers", "2"],
                             capture_output=True, text=True, timeout=120)
    assert resumed.returncode == 0, resumed.stderr
    return {"world": world, "one": one, "killed": killed, "interrupted": interrupted, "resume_out": resumed.stdout,
            "alive": alive}


def test_a_resume_of_a_run_that_is_alive_is_refused_and_touches_nothing(runs):
    """The issue's case: `evolve --resume DIR` of a directory another live process was writing ran
    beside it (events interleaved, the CPU doubled). Now its lock, held by the running process (and let
    go by the kernel when it is killed, so the resume after the kill below goes ahead), refuses it."""
    alive = runs["alive"]
    assert alive["resume"].refused_in_one_line(), alive["resume"]
    assert f"the run is alive (process {alive['pid']} is running it)" in alive["resume"].err
    assert alive["resume"].seconds < 10 and alive["after"] == alive["manifest"]


def test_resume_after_kill_equals_uninterrupted_run_with_other_worker_count(runs):
    assert runs["interrupted"]["status"] == "running"
    assert "resuming" in runs["resume_out"] and "gen  1" in runs["resume_out"]
    one, killed = runs["one"], runs["killed"]
    assert _content(one / rundir.SEED_FILE) == _content(killed / rundir.SEED_FILE)
    ck1 = json.loads((one / rundir.CHECKPOINT).read_text())
    ck2 = json.loads((killed / rundir.CHECKPOINT).read_text())
    assert ck1["generation"] == ck2["generation"] and ck1["rng"] == ck2["rng"]
    manifest = json.loads((killed / rundir.MANIFEST).read_text())
    assert manifest["status"] == "done" and len(manifest["resumed"]) == 1
    events = (killed / rundir.EVENTS).read_text().splitlines()
    assert [json.loads(e)["generation"] for e in events] == [0, 1]


def test_ctrl_c_during_the_final_save_leaves_the_run_interrupted_and_resumable(tmp_path, monkeypatch):
    """The issue's case: the seed file, plot and manifest were written after the loop's handler, so an
    interrupt there left the manifest "running". Now the whole run is inside it."""
    world = tmp_path / "open.toml"
    world.write_text(OPEN)

    def interrupted(*args, **kw):
        raise KeyboardInterrupt  # as Ctrl-C arriving while the plot is drawn

    _evolve(world, tmp_path / "whole", 1, generations=1)
    with monkeypatch.context() as m:
        m.setattr(garun, "plot_fitness", interrupted)
        with pytest.raises(KeyboardInterrupt):
            _evolve(world, tmp_path / "cut", 1, generations=1)
    assert json.loads((tmp_path / "cut" / rundir.MANIFEST).read_text())["status"] == "interrupted"
    _evolve(None, None, 1, scheme=None, seed=None, generations=None, resume=tmp_path / "cut")
    assert json.loads((tmp_path / "cut" / rundir.MANIFEST).read_text())["status"] == "done"
    assert _content(tmp_path / "cut" / rundir.SEED_FILE) == _content(tmp_path / "whole" / rundir.SEED_FILE)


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


@pytest.mark.slow
def test_dask_cluster_evaluations_give_the_local_run(runs, tmp_path):
    distributed = pytest.importorskip("distributed")
    with distributed.LocalCluster(n_workers=2, threads_per_worker=1, processes=True, host="127.0.0.1",
                                  dashboard_address=None) as cluster:
        _evolve(runs["world"], tmp_path / "dask", workers=1, scheduler=cluster.scheduler_address)
    assert _content(tmp_path / "dask" / rundir.SEED_FILE) == _content(runs["one"] / rundir.SEED_FILE)


def test_unreachable_scheduler_is_one_line(runs, tmp_path, monkeypatch):
    pytest.importorskip("distributed")
    monkeypatch.setattr("ga.evaluate.SCHEDULER_TIMEOUT_S", 1)
    with pytest.raises(UserError, match="--scheduler tcp://127.0.0.1:9: cannot reach"):
        _evolve(runs["world"], tmp_path / "nowhere", workers=1, scheduler="tcp://127.0.0.1:9")
    assert not (tmp_path / "nowhere").exists()  # a run that cannot start leaves no run directory to trip over


def test_capped_run_files(runs):
    one = runs["one"]
    assert seedfile.problems(one / rundir.SEED_FILE) == []
    sf = seedfile.load(one / rundir.SEED_FILE)
    assert sf.provenance.generations == 2 and sf.provenance.criterion is None
    assert sf.provenance.world == "sealed" and sf.provenance.scheme == "single-5" and sf.provenance.seed == 3
    assert seedfile.load(one / rundir.SEED_TWIN) == sf
    assert (one / rundir.PLOT).read_bytes()[:4] == b"\x89PNG"
    manifest = json.loads((one / rundir.MANIFEST).read_text())
    assert manifest["status"] == "done" and manifest["config"]["generations"] == 2
    assert set(manifest["versions"]) >= {"seedtool", "python", "numpy", "pybullet"}
    event = json.loads((one / rundir.EVENTS).read_text().splitlines()[-1])
    assert {"t_n", "c_n", "f_n", "criterion", "populations"} <= set(event)
    assert set(event["populations"][0]) == {"best_t", "best_c", "best_mu", "mean_t", "mean_c", "mean_mu"}


def test_export_formats(runs, tmp_path):
    out_json, out_mp = tmp_path / "a.seed.json", tmp_path / "a.seed.msgpack"
    export(run=runs["one"], output=out_json, fmt=None)
    export(run=runs["one"], output=out_mp, fmt="msgpack")
    assert seedfile.load(out_json) == seedfile.load(out_mp) == seedfile.load(runs["one"] / rundir.SEED_FILE)
    with pytest.raises(UserError, match="must end in .json"):
        export(run=runs["one"], output=tmp_path / "x.seed.msgpack", fmt="json")


def test_resume_of_a_finished_run_changes_nothing(runs):
    before = (runs["one"] / rundir.SEED_FILE).read_bytes()
    _evolve(None, None, workers=1, scheme=None, seed=None, generations=None, resume=runs["one"])
    assert (runs["one"] / rundir.SEED_FILE).read_bytes() == before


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
    for name in (rundir.MANIFEST, rundir.CHECKPOINT):
        (broken / name).write_bytes((runs["one"] / name).read_bytes())
    manifest = json.loads((broken / rundir.MANIFEST).read_text())
    (broken / rundir.MANIFEST).write_text(json.dumps(manifest | {"status": "interrupted"}))
    with pytest.raises(UserError, match="not finished"):
        export(run=broken, output=tmp_path / "x.seed.json", fmt=None)
    text = (broken / rundir.CHECKPOINT).read_text()
    (broken / rundir.CHECKPOINT).write_text(text.replace('"t":[[', '"t":[[1.5,', 1))
    with pytest.raises(UserError, match="damaged checkpoint"):
        _evolve(None, None, 1, scheme=None, seed=None, generations=None, resume=broken)
    (broken / rundir.CHECKPOINT).write_text(text[: len(text) // 2])
    with pytest.raises(UserError, match="damaged checkpoint"):
        _evolve(None, None, 1, scheme=None, seed=None, generations=None, resume=broken)


def test_evaluation_options_reach_the_run_config(tmp_path):
    world = tmp_path / "open.toml"
    world.write_text(OPEN)
    _evolve(world, tmp_path / "run", 1, generations=1, collision_rule="onset", eval_repeats=2, crn=True, mutation="clip")
    config = json.loads((tmp_path / "run" / rundir.MANIFEST).read_text())["config"]
    assert {k: config[k] for k in ("collision_rule", "eval_repeats", "crn", "mutation")} == {
        "collision_rule": "onset", "eval_repeats": 2, "crn": True, "mutation": "clip"}
    _evolve(world, tmp_path / "default", 1, generations=1)
    config = json.loads((tmp_path / "default" / rundir.MANIFEST).read_text())["config"]
    assert (config["collision_rule"], config["eval_repeats"], config["crn"], config["mutation"]) == ("steps", 1, False, "reflect")


def test_cli_user_error_is_one_line(tmp_path):
    r = subprocess.run([*SEEDTOOL, "evolve", "--scheme", "single-3", "--out", str(tmp_path / "x")],
                       capture_output=True, text=True, timeout=60)
    assert r.returncode == 2
    assert r.stderr.strip().splitlines() == ["seedtool: error: --scheme single-3: a single population needs at least 5 robots"]


# --- hardening: options, killed runs, damaged run directories ---------------------------------------


def _bad_evolve_options(tmp_path: Path) -> list[list[str]]:
    (tmp_path / "afile").write_text("not a folder")
    return [["--scheme", s] for s in ("", " ", "single-", "single-1001", "40x40", "single-" + "9" * 60, "5x1", "x5")] + \
        [["--seed", s] for s in ("-1", str(2**63), str(2**64), "1" + "0" * 30)] + \
        [["--world", ""], ["--workers", "100000"], ["--scheduler", ""], ["--generations", "0"]] + \
        [["--out", str(p)] for p in (tmp_path / "afile" / "run", Path("/proc/seedtool-run"))]


def test_every_evolve_option_is_checked_before_any_work(tmp_path, monkeypatch):
    monkeypatch.chdir(tmp_path)
    for args in _bad_evolve_options(tmp_path):
        before = sorted(p.name for p in tmp_path.iterdir())
        outcome = cli("evolve", "--generations", "1", "-q", *args)
        assert outcome.refused_in_one_line(), (args, outcome)
        assert outcome.seconds < 10, (args, outcome.seconds)  # refused, not run first
        assert sorted(p.name for p in tmp_path.iterdir()) == before, args  # nothing written


def test_an_unwritable_export_is_one_line(runs, tmp_path):
    (tmp_path / "afile").write_text("not a folder")
    for target, words in ((tmp_path / "afile" / "x.seed.json", "no folder"), (Path("/proc/x.seed.json"), "cannot write"),
                          (Path("/proc/x.seed.msgpack"), "cannot write")):
        outcome = cli("export", str(runs["one"]), "-o", str(target))
        assert outcome.refused_in_one_line() and words in outcome.err, (target, outcome)


def _descendants(pid: int) -> set[int]:
    children: dict[int, list[int]] = {}
    for entry in os.listdir("/proc"):
        if entry.isdigit():
            try:
                ppid = int(Path(f"/proc/{entry}/stat").read_text().rsplit(")", 1)[1].split()[1])
            except (OSError, IndexError, ValueError):
                continue
            children.setdefault(ppid, []).append(int(entry))
    found, todo = set(), [pid]
    while todo:
        for child in children.get(todo.pop(), []):
            found.add(child)
            todo.append(child)
    return found


@pytest.mark.slow
@pytest.mark.skipif(not hasattr(os, "pidfd_open"), reason="waits on processes with pidfds (Linux)")
def test_sigkill_of_evolve_leaves_no_worker_forkserver_or_tracker_behind(runs, tmp_path):
    import select

    proc = Spawned([*SEEDTOOL, "evolve", "--world", str(runs["world"]), *ARGS, "--workers", "2", "--out",
                    str(tmp_path / "killed")], new_session=True)
    try:
        proc.until("gen  0", timeout=GENERATION_S)  # generation 1 is being evaluated now
        left = _descendants(proc.pid)
        assert len(left) >= 4, left  # a resource tracker, the forkserver and two workers at least
        waits = {}
        for pid in left:
            try:
                waits[pid] = os.pidfd_open(pid)
            except ProcessLookupError:
                pass
        os.kill(proc.pid, signal.SIGKILL)  # the run alone: nothing tells its helpers
        proc.wait(30)
        deadline = time.monotonic() + 30
        while waits and time.monotonic() < deadline:
            ready, _, _ = select.select(list(waits.values()), [], [], deadline - time.monotonic())
            for pid in [p for p, fd in waits.items() if fd in ready]:
                os.close(waits.pop(pid))
        assert not waits, f"still running 30 s after the run was killed: {sorted(waits)}"
    finally:
        try:
            os.killpg(proc.pid, signal.SIGKILL)
        except ProcessLookupError:
            pass


BAD_SHAPES = {
    "a list": [1, 2], "a string": "manifest", "null": None, "no status": "DROP status",
    "no config": "DROP config", "config a list": {"config": []}, "resumed a string": {"resumed": "x"},
    "unknown status": {"status": "paused"}, "seed beyond 64 bits": {"config": {"seed": 2**64}},
    "seed a string": {"config": {"seed": "3"}}, "scheme too big": {"config": {"scheme": "single-5000"}},
    "deep": {"command": [[[[[[[[[[[[[[[[[[[[[[[[[[[[[[[[[[[[["x"]]]]]]]]]]]]]]]]]]]]]]]]]]]]]]]]]]]]]},
}


def _shaped(manifest: dict, change):
    if isinstance(change, str) and change.startswith("DROP "):
        return {k: v for k, v in manifest.items() if k != change[5:]}
    if isinstance(change, dict):
        out = json.loads(json.dumps(manifest))
        for key, value in change.items():
            if isinstance(value, dict) and isinstance(out.get(key), dict):
                out[key].update(value)
            else:
                out[key] = value
        return out
    return change


@pytest.mark.parametrize("name", sorted(BAD_SHAPES))
@pytest.mark.parametrize("file", [rundir.MANIFEST, rundir.CHECKPOINT])
def test_a_damaged_run_of_any_shape_is_refused_and_left_as_it_was(runs, tmp_path, name, file):
    run = tmp_path / "run"
    shutil.copytree(runs["killed"], run)
    manifest = json.loads((run / rundir.MANIFEST).read_text())
    (run / rundir.MANIFEST).write_text(json.dumps(manifest | {"status": "interrupted"}))
    doc = json.loads((run / file).read_text())
    changed = _shaped(doc, BAD_SHAPES[name])
    if file == rundir.CHECKPOINT and isinstance(changed, dict) and "generation" in changed:
        changed["digest"] = checkpoint._digest({k: changed[k] for k in ("config", "generation", "rng", "history")
                                           if k in changed})  # past the digest, to the shape checks
    (run / file).write_text(json.dumps(changed))
    before = {p.name: p.read_bytes() for p in run.iterdir()}
    outcome = cli("evolve", "--resume", str(run), "--workers", "1", "-q")
    if outcome.code == 0:  # a change the run does not depend on (a checkpoint has no status)
        assert file == rundir.CHECKPOINT and name in ("unknown status", "resumed a string", "no status"), outcome
        return
    assert outcome.refused_in_one_line() and ("damaged manifest" in outcome.err or "damaged checkpoint" in outcome.err), outcome
    assert {p.name: p.read_bytes() for p in run.iterdir()} == before  # the manifest too: no "resumed", no "running"


@pytest.mark.slow
def test_the_final_five_are_re_evaluated_reproducibly_from_the_seed(tmp_path):
    """Re-evaluation (ga/reevaluate.py): the same --seed gives the same robots block for any worker count;
    it is recorded in the seed file (v2) in the antibodies' order and in the manifest."""
    world = tmp_path / "open.toml"
    world.write_text(OPEN)
    for name, workers in (("a", 1), ("b", 2)):
        _evolve(world, tmp_path / name, workers, generations=1, reeval=3)
    a, b = (_content(tmp_path / n / rundir.SEED_FILE) for n in ("a", "b"))
    assert a == b
    sf = seedfile.load(tmp_path / "a" / rundir.SEED_FILE)
    assert sf.version == 2 and len(sf.robots) == 5
    for k, r in enumerate(sf.robots):
        assert r.reeval.episodes == 3 and 0 <= r.reeval.completed <= 3
        assert r.reeval.q == pytest.approx((r.reeval.t + 8 * r.reeval.c) / 2)
        assert all((g[k].origin.population, g[k].origin.robot) == (r.population, r.robot) for g in sf.antibodies)
    assert any(r.reeval.completed for r in sf.robots)  # the open world's finish is reachable
    used = [ab.uses for g in sf.antibodies for ab in g]
    assert all(u is not None and u >= 0 for u in used) and sum(used) > 0
    manifest = json.loads((tmp_path / "a" / rundir.MANIFEST).read_text())
    assert [e["episodes"] for e in manifest["result"]["reeval"]] == [3] * 5
    _evolve(world, tmp_path / "c", 1, generations=1, reeval=3, seed=4)
    assert _content(tmp_path / "c" / rundir.SEED_FILE)["robots"] != a["robots"]


@pytest.mark.slow
def test_the_re_evaluation_says_what_it_does_and_the_eta_counts_it(tmp_path, monkeypatch, capsys):
    """Before, `evolve` went silent for the re-evaluation of the final five (about 140 s on its defaults)
    and its first ETA (26 min for a 7 min run) counted neither it nor a warm-up generation apart."""
    from ga.display import Display

    monkeypatch.chdir(tmp_path)
    (tmp_path / "sealed.toml").write_text(SEALED)
    outcome = cli("evolve", "--world", "sealed.toml", *ARGS, "--workers", "1", "--out", "r")
    assert outcome.code == 0, outcome
    lines = outcome.out.splitlines()
    gens = [k for k, line in enumerate(lines) if line.startswith("gen ")]
    first = lines[gens[0]]
    assert "ETA <=" in first and "(1 generation to the cap + re-evaluation ~" in first, first
    k = next(k for k, line in enumerate(lines) if line.startswith("re-evaluating the final five"))
    assert k > gens[-1] and "on 2 fresh episodes each (10 episodes, about " in lines[k]
    assert lines[k + 1].startswith("re-evaluated in ") and " speed " in lines[k + 1]

    view = Display(total=10, reeval_episodes=200)  # a slow first generation (the workers starting), then 4-5 s ones
    for n, wall in enumerate((40.0, 5.0, 4.0)):
        record = {"generation": n, "criterion": None, "t_n": 1.0, "c_n": 1.0, "f_n": 1.0, "closest": 3,
                  "closest_note": "-"}
        view.generation(record, wall, 100.0, episodes=25)
    assert view.reeval_s() == pytest.approx(200 * 4.0 / 25)  # at the last generation's pace a robot
    assert capsys.readouterr().out.splitlines()[-1].endswith("ETA <=1m04s (7 generations to the cap + re-evaluation ~32s)")
