"""Real small experiments: the GA experiment end to end, resume after a SIGKILL of a real experiment
process, and a local Dask cluster giving exactly the local results."""

from __future__ import annotations

import json
import os
import signal
import subprocess
import sys
from pathlib import Path

import pytest

from experiments import ais
from experiments.runner import RESULTS, Store, execute, run_units
from seeds import __version__
from seeds.errors import UserError
from seeds.seedfile import EXAMPLE
from seedtool import experiment
from spawned import Spawned
from tiny_worlds import SEALED, reachable

OPEN = reachable("open")
SEEDTOOL = [sys.executable, "-c", "from seedtool.cli import main; main()"]


@pytest.fixture(scope="module")
def worlds(tmp_path_factory):
    d = tmp_path_factory.mktemp("worlds")
    (d / "open.toml").write_text(OPEN)
    (d / "sealed.toml").write_text(SEALED)
    return d


def _ga(world, out, **kw):
    args = dict(world=str(world), repeats=2, scenarios="5x2", hand_runs=2, generations=1, out=out,
                workers=1, seed=4, backend="local", scheduler=None, quiet=True, collision_rule=None, eval_repeats=1,
                crn=False, mutation=None, reeval=2, engine="compiled") | kw
    experiment.ga(**args)


def test_a_network_config_reaches_every_network_episode_and_no_hand_episode():
    conds, _ = ais.seed_sources(None)
    conditions = ais.conditions(conds)
    plain = ais.units("ais", ["world1"], conditions, 2, 0)
    tuned = ais.units("ais", ["world1"], conditions, 2, 0, config={"b_idio": 0.2})
    assert [u.key for u in tuned] == [u.key for u in plain]
    for a, b in zip(plain, tuned):
        assert "config" not in a.spec  # the defaults leave every spec (and so every stored result) as it was
        hand = a.spec["controller"] == "hand"
        assert b.spec.get("config") == (None if hand else {"b_idio": 0.2})
        assert {k: v for k, v in b.spec.items() if k != "config"} == a.spec


def test_ga_experiment_end_to_end_and_rerun_is_a_no_op(worlds, tmp_path):
    out = tmp_path / "exp"
    _ga(worlds / "open.toml", out)
    files = sorted((out / RESULTS).rglob("*.json"))
    assert [f.relative_to(out / RESULTS).as_posix() for f in files] == [
        "ga/open/5x2/r00.json", "ga/open/5x2/r01.json", "hand/open/h000.json", "hand/open/h001.json",
        "reeval/open/5x2/r00.json", "reeval/open/5x2/r01.json"]
    doc = json.loads(files[0].read_text())
    r = doc["result"]
    assert doc["spec"]["scheme"] == "5x2" and r["generations"] == 1 and r["workers"] == 1 and r["tau"] > 0
    assert doc["tool_version"] == __version__
    assert r["Z_s"] == pytest.approx(100 * r["seedfile"]["metrics"]["Z_s"])
    assert (Path(r["run_dir"]) / "seeds.seed.json").is_file()
    seeds = {json.loads(f.read_text())["spec"]["seed"] for f in files if "reeval" not in f.parts}
    assert len(seeds) == len(files) - 2  # distinct derived seeds
    re = json.loads(files[-1].read_text())
    assert len(re["result"]["episodes"]) == 5 * 2 and re["spec"]["genomes"] == json.loads(files[1].read_text())["result"]["final_five"]
    md = (out / "ga-report.md").read_text()
    assert "| 5x2 | 2 |" in md and "Hand-designed controller: 2 runs" in md
    assert "--seed 4" in md and f"seedtool {__version__}" in md
    assert (out / "ga-open-boxplots.png").is_file() and (out / "hand-open-runs.csv").is_file()
    before = {f: f.stat().st_mtime_ns for f in files}
    _ga(worlds / "open.toml", out)  # everything is done: nothing runs again
    assert {f: f.stat().st_mtime_ns for f in files} == before
    with pytest.raises(UserError, match="another configuration"):
        _ga(worlds / "open.toml", out, seed=5)
    moved = out.rename(tmp_path / "moved")  # a moved (or copied) experiment folder is still the same experiment
    _ga(worlds / "open.toml", moved)
    assert {f: f.stat().st_mtime_ns for f in sorted((moved / RESULTS).rglob("*.json"))} == {
        moved / f.relative_to(out): t for f, t in before.items()}


def test_reevaluation_seeds_are_the_same_for_every_scheme_and_run(worlds, tmp_path):
    out = tmp_path / "exp"
    _ga(worlds / "open.toml", out, scenarios="5x2,single-5", hand_runs=0, reeval=3)
    docs = [json.loads(f.read_text()) for f in sorted((out / RESULTS / "reeval").rglob("*.json"))]
    assert len(docs) == 4 and {d["key"].split("/")[2] for d in docs} == {"5x2", "single-5"}
    seeds = [d["spec"]["seeds"] for d in docs]
    assert all(s == seeds[0] for s in seeds) and len(set(seeds[0])) == 3
    ga_seeds = {json.loads(f.read_text())["spec"]["seed"] for f in (out / RESULTS / "ga").rglob("*.json")}
    assert not ga_seeds & set(seeds[0])
    for d in docs:  # per robot and seed, the summary is their mean
        eps = d["result"]["episodes"]
        assert len(eps) == 5 * 3 and {(e["robot"], e["seed"]) for e in eps} == {(r, k) for r in range(5) for k in range(3)}
        assert d["result"]["t"] == pytest.approx(sum(e["t_i"] for e in eps) / len(eps))
    md = (out / "ga-report.md").read_text()
    assert "Re-evaluation: each run's final five re-run on 3 fresh seeds" in md and "| single-5 | r00 |" in md


@pytest.mark.slow
def test_killed_experiment_resumes_without_redoing_finished_runs(worlds, tmp_path):
    out = tmp_path / "ais"
    cmd = [*SEEDTOOL, "experiment", "ais", "--worlds", str(worlds / "sealed.toml"), "--repeats", "1",
           "--seeds", f"example={EXAMPLE}", "--workers", "1", "--out", str(out)]  # 4 conditions
    with Spawned(cmd) as proc:
        assert proc.line(timeout=120).startswith("[1/4] ")  # printed once the first result is stored
        os.kill(proc.pid, signal.SIGKILL)
        proc.wait(30)
    kept = {f: f.read_bytes() for f in (out / RESULTS).rglob("*.json")}
    assert 1 <= len(kept) < 4
    assert not (out / "ais-report.md").exists()
    done = subprocess.run(cmd, capture_output=True, text=True, timeout=120)
    assert done.returncode == 0, done.stderr
    results = sorted((out / RESULTS).rglob("*.json"))
    assert len(results) == 4
    assert {f: f.read_bytes() for f in kept} == kept  # finished runs were not redone
    assert sum(line.startswith("[") for line in done.stdout.splitlines()) == 4 - len(kept)
    redone = json.loads(next(f for f in results if f not in kept).read_text())
    assert execute(redone["spec"]) == redone["result"]  # what an uninterrupted run gives
    assert "## sealed" in (out / "ais-report.md").read_text()


@pytest.mark.slow
def test_ctrl_c_stops_an_experiment_of_ga_runs_and_its_workers(worlds, tmp_path):
    """Ctrl-C while two workers run GA units: the experiment ends within seconds, no worker is left and
    none goes on to the next queued run (a GA unit takes the SIGTERM it is stopped with as an
    interruption; its worker used to carry on with the next unit, for as long as there were units)."""
    import psutil

    from experiments.runner import STOP_GRACE_S

    out = tmp_path / "ga"
    cmd = [*SEEDTOOL, "experiment", "ga", "--world", str(worlds / "sealed.toml"), "--repeats", "4", "--scenarios",
           "5x2", "--hand-runs", "0", "--reeval", "0", "--engine", "compiled", "--workers", "2", "--out", str(out)]
    with Spawned(cmd, new_session=True) as proc:
        runs = out / "ga-runs"
        for _ in range(1500):  # until both workers are into their GA runs (a generation logged), or 5 min
            if sum(bool(e.read_text()) for e in runs.rglob("events.jsonl")) >= 2:
                break
            try:
                proc.proc.wait(0.2)  # returns at once should the experiment end
            except subprocess.TimeoutExpired:
                continue
            raise AssertionError(f"the experiment ended before its runs: {proc.err[-2000:]}")
        else:
            raise AssertionError(f"no two GA runs into a generation: {proc.err[-2000:]}")
        workers = psutil.Process(proc.pid).children(recursive=True)
        os.killpg(proc.pid, signal.SIGINT)  # Ctrl-C in the terminal: the whole foreground group
        assert proc.wait(STOP_GRACE_S + 30) == 130, proc.err
    _, alive = psutil.wait_procs(workers, timeout=10)  # the workers and multiprocessing's resource tracker
    assert not alive, alive
    started = sorted(runs.rglob("manifest.json"))
    assert len(started) == 2, started  # no third run began after Ctrl-C
    # interrupted, or still "running" if stopped before its generation loop began: both resume
    assert {json.loads(m.read_text())["status"] for m in started} <= {"interrupted", "running"}


@pytest.mark.slow
def test_dask_local_cluster_gives_the_local_results(worlds, tmp_path):
    pytest.importorskip("distributed")
    sources, _ = ais.seed_sources()
    units = ais.units("ais", [str(worlds / "open.toml")], ais.conditions(sources), 2, 0)
    local = run_units(units, Store(tmp_path / "local"), backend="local", workers=1)
    dask = run_units(units, Store(tmp_path / "dask"), backend="dask", workers=2)
    assert dask == local
    assert len(local) == len(units) and any(r["completed"] for r in local.values())


def test_every_gap_level_is_a_valid_perturbation_and_runs(worlds):
    from experiments.episodes import episode_spec, level_of, perturbation_of, perturbation_plain
    from experiments.gap import LEVELS

    for knobs in LEVELS.values():
        pert, engine = level_of(knobs, "compiled")
        plain = perturbation_plain(perturbation_of(pert))
        assert {k: plain[k] for k in pert or {}} == (pert or {}) and engine == (knobs or {}).get("engine", "compiled")
    assert level_of(LEVELS["dynamic"], "pybullet") == (None, "dynamic")
    spec = episode_spec(str(worlds / "open.toml"), "hand", 3, perturbation=LEVELS["combined"])
    assert execute(spec) == execute(json.loads(json.dumps(spec)))  # a spec survives JSON, results repeat


@pytest.mark.parametrize("damage", ["[1, 2]", '"result"', '{"key": "k", "spec": {}}', '{"key": 1, "spec": {}, "result": {}}',
                                    "{", "\x00\xff", "[" * 5000 + "]" * 5000, '{"key": "k", "spec": {}, "result": {"q": NaN}}',
                                    "fifo", "dir"])
def test_a_damaged_stored_result_is_run_again_not_a_crash_or_a_hang(tmp_path, capsys, damage):
    from experiments.units import Unit

    store, unit = Store(tmp_path), Unit("episode/w/e000", {"kind": "episode", "seed": 1})
    path = store.path(unit.key)
    path.parent.mkdir(parents=True)
    if damage == "fifo":
        os.mkfifo(path)  # reading it would block the resume forever
    elif damage == "dir":
        path.mkdir()
    else:
        path.write_bytes(damage.encode("utf-8", "surrogateescape"))
    assert store.get(unit) is None and store.scan("episode") == {}
    lines = capsys.readouterr().err.splitlines()
    assert len(lines) == 2 and all(line.startswith(f"seedtool experiment: {path}: ") for line in lines)
    assert "Traceback" not in lines[0] and len(lines[0]) < 400


def test_a_report_header_names_the_versions_of_results_an_earlier_seedtool_made(tmp_path):
    from experiments.units import Unit

    store = Store(tmp_path)
    for k in range(3):
        store.put(Unit(f"hand/w/h{k:03d}", {"kind": "episode", "seed": k}), {"completed": True})
    assert "Stored results" not in experiment._header("ga", store, 1, "local", 0, "compiled")  # all made by this version
    doc = json.loads(store.path("hand/w/h001").read_text())
    store.path("hand/w/h001").write_text(json.dumps(doc | {"tool_version": "0.0.1"}))
    header = experiment._header("ga", store, 1, "local", 0, "compiled")
    assert f"Stored results by the seedtool that made them: hand 0.0.1 (1), hand {__version__} (2)." in header
