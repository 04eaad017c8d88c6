"""`seedtool run` end to end through the installed entry point: the real CLI, sim and network."""

from __future__ import annotations

import importlib.util
import json
import os
import subprocess
import sys
from pathlib import Path

import pytest

from inproc import cli
from seeds import __version__
from seeds.behaviours import Behaviour as B
from seeds.behaviours import BehaviourType as T
from seeds.behaviours import Side
from seeds.odometry import STEPS_PER_UNIT
from seeds.robot import IR_PERIOD_S
from seeds.seedfile import EXAMPLE, Antibody, Provenance, SeedFile, now, save

SEEDTOOL = Path(sys.executable).with_name("seedtool")
needs_sim = pytest.mark.skipif(importlib.util.find_spec("pybullet") is None or
                               importlib.util.find_spec("sim.robot") is None, reason="the simulator is missing")
REQUIRED = {"completed", "time_s", "collisions", "doors", "q", "stalls", "stalled_s", "switches", "recruitments", "seed",
            "tool_version"}
L_, R_ = Side.LEFT, Side.RIGHT


def seedtool(*args: str, cwd: Path) -> subprocess.CompletedProcess:
    """`seedtool ARGS` run in cwd through the command's own main(), in this process (inproc.cli: no
    interpreter to start per case; the tests of signals and kills below start real processes)."""
    before = os.getcwd()
    os.chdir(cwd)
    try:
        outcome = cli(*args)
    finally:
        os.chdir(before)
    return subprocess.CompletedProcess(["seedtool", *args], outcome.code, outcome.out, outcome.err)


def _away(side: Side) -> list[B]:
    """Behaviours for an obstacle on `side`: turn to the other side, or back away from it."""
    other = R_ if side is L_ else L_
    return [B(T.STATIC_TURN, 400, A=100, D=other), B(T.REVERSE_TURN, 600, A=80, D=side),
            B(T.FORWARD_TURN, 300, A=150, D=other), B(T.STATIC_TURN, 300, A=100, D=other),
            B(T.REVERSE_TURN, 500, A=120, D=side)]


def hand_picked_groups() -> tuple[tuple[Antibody, ...], ...]:
    """Decent seeds chosen by hand (the random example does not finish World 1): scanning turns when
    no marker is seen, TRACK_MARKERS when one is, turning away from obstacles, forward from the rear."""
    scan = [B(T.WANDER_SINGLE, 500, F=40, A=60, D=L_), B(T.WANDER_BOTH, 450, F=50, A=50, Rf=50, Ra=50),
            B(T.FORWARD_TURN, 400, A=40, D=L_), B(T.WANDER_SINGLE, 500, F=40, A=60, D=R_),
            B(T.FORWARD_TURN, 400, A=40, D=R_)]
    track = [B(T.TRACK_MARKERS, s, A=a) for s, a in ((500, 30), (400, 25), (600, 30), (300, 20), (700, 30))]
    rear = [B(T.WANDER_SINGLE, 500, F=20, A=30, D=L_), B(T.FORWARD_TURN, 500, A=30, D=R_),
            B(T.WANDER_SINGLE, 400, F=20, A=30, D=R_), B(T.FORWARD_TURN, 400, A=30, D=L_),
            B(T.WANDER_BOTH, 500, F=20, A=30, Rf=50, Ra=30)]
    groups = [scan, track, _away(R_), rear, _away(L_), _away(R_), rear, _away(L_)]
    Ls = (50, 40, 30, 20, 10)  # first listed = most trusted
    return tuple(tuple(Antibody(b, L, None) for b, L in zip(g, Ls)) for g in groups)


@pytest.fixture(scope="module")
def good_seeds(tmp_path_factory) -> Path:
    path = tmp_path_factory.mktemp("seeds") / "hand-picked.seed.json"
    provenance = Provenance(world="world1", scheme="hand", seed=0, generations=0, criterion=None,
                            tool_version=__version__, created=now(), run_id="hand-picked",
                            command="tests/test_run_cli.py: behaviours picked by hand")
    save(SeedFile(provenance, None, hand_picked_groups()), path)
    return path


def one_json(proc: subprocess.CompletedProcess) -> dict:
    assert proc.returncode == 0, proc.stderr
    lines = proc.stdout.splitlines()
    assert len(lines) == 1, proc.stdout
    return json.loads(lines[0])


def assert_user_error(proc: subprocess.CompletedProcess, *words: str) -> None:
    assert proc.returncode == 2, (proc.stdout, proc.stderr)
    assert "Traceback" not in proc.stderr
    ours = [line for line in proc.stderr.splitlines() if line.startswith("seedtool")]
    assert len(ours) == 1 and ours[0].startswith("seedtool: error: "), proc.stderr
    for word in words:
        assert word in ours[0]
    assert proc.stdout == ""


HOSTILE = {
    "garbage.seed.json": b"\x00\xffnot json at all",
    "nan.seed.json": None,  # the example with a NaN speed
    "short.seed.json": None,  # the example with one antibody missing from antigen 3
    "huge.seed.json": b" " * (2 << 20),
    "suffix.seed.txt": b"{}",
}


def _hostile(tmp_path: Path, name: str) -> Path:
    path = tmp_path / name
    doc = EXAMPLE.read_text()
    if name == "nan.seed.json":
        path.write_text(doc.replace('"S": 528', '"S": NaN', 1))
    elif name == "short.seed.json":
        data = json.loads(doc)
        del data["antigens"][3]["antibodies"][0]
        path.write_text(json.dumps(data))
    else:
        path.write_bytes(HOSTILE[name])
    return path


@pytest.mark.parametrize("name, word", [
    ("garbage.seed.json", "not UTF-8"),
    ("nan.seed.json", "NaN"),
    ("short.seed.json", "antigens[3].antibodies"),
    ("huge.seed.json", "above the limit"),
    ("suffix.seed.txt", "suffix"),
])
def test_hostile_or_mismatched_seed_file_is_refused(tmp_path, name, word):
    path = _hostile(tmp_path, name)
    assert_user_error(seedtool("run", "--seeds", str(path), "--max-time", "1", "--out", "o", cwd=tmp_path),
                      str(path), word)
    assert not (tmp_path / "o").exists()


def test_missing_seed_file_and_bad_options(tmp_path):
    assert_user_error(seedtool("run", "--seeds", "nope.seed.json", cwd=tmp_path), "nope.seed.json", "cannot read")
    (tmp_path / "bad.toml").write_text("k2 = 2\nrte = 1\n")
    assert_user_error(seedtool("run", "--config", "bad.toml", cwd=tmp_path), "bad.toml", "rte")
    (tmp_path / "range.toml").write_text("k2 = 2\n")
    assert_user_error(seedtool("run", "--config", "range.toml", cwd=tmp_path), "range.toml", "k2")
    assert_user_error(seedtool("run", "--ablation", "unseeded", "--seeds", str(EXAMPLE), cwd=tmp_path), "unseeded")
    assert_user_error(seedtool("run", "--controller", "hand", "--ablation", "frozen", cwd=tmp_path), "hand")
    (tmp_path / "afile").write_text("")
    assert_user_error(seedtool("run", "--seeds", str(EXAMPLE), "--out", "afile/run", cwd=tmp_path), "afile/run")


@needs_sim
def test_bad_world_is_refused(tmp_path):
    assert_user_error(seedtool("run", "--robot", "sim:atlantis", cwd=tmp_path), "atlantis")


@needs_sim
def test_json_summary_and_step_log(tmp_path, good_seeds):
    proc = seedtool("run", "--json", "--seeds", str(good_seeds), "--max-time", "20", "--seed", "3",
                    "--out", "out", cwd=tmp_path)
    result = one_json(proc)
    assert REQUIRED <= set(result)
    assert result["seed"] == 3 and result["tool_version"] == __version__
    assert result["completed"] is False and result["q"] is None
    assert 20 <= result["time_s"] < 21
    steps = [json.loads(line) for line in (tmp_path / "out" / "steps.jsonl").read_text().splitlines()]
    assert len(steps) == result["steps"] > 100
    for row in steps:
        assert {"t", "antigen", "chosen", "candidates", "activation", "concentration", "reward"} <= set(row)
        assert row["candidates"][0] == row["chosen"][0] * 5 + row["chosen"][1] and len(row["activation"]) == 5
    assert steps[0]["reward"] is None and all(isinstance(r["reward"], int) for r in steps[1:])
    assert steps[0]["odometry"] == [0, 0] and steps[0]["odometry_pose"] == [0.0, 0.0, 0.0]
    for before, after in zip(steps, steps[1:]):  # the wheels' counts advance by the speeds the step logged
        for side, speed in enumerate((before["left"], before["right"])):
            moved = after["odometry"][side] - before["odometry"][side]
            assert abs(moved - speed * STEPS_PER_UNIT * IR_PERIOD_S) <= 1
    assert (tmp_path / "out" / "trajectory.png").read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"
    # same seed, same run: the summary and every logged step
    again = one_json(seedtool("run", "--json", "--seeds", str(good_seeds), "--max-time", "20", "--seed", "3",
                              "--out", "again", cwd=tmp_path))
    assert {k: v for k, v in again.items() if k not in ("log", "plot")} == \
           {k: v for k, v in result.items() if k not in ("log", "plot")}
    assert (tmp_path / "again" / "steps.jsonl").read_text() == (tmp_path / "out" / "steps.jsonl").read_text()


@needs_sim
@pytest.mark.parametrize("args", [
    ("--ablation", "idiotypic-off"), ("--ablation", "frozen"), ("--ablation", "mimic"), ("--ablation", "unseeded"),
    ("--controller", "hand"),
])
def test_ablations_and_hand_controller_run(tmp_path, args):
    result = one_json(seedtool("run", "--json", *args, "--max-time", "10", "--out", "o", cwd=tmp_path))
    assert REQUIRED <= set(result) and result["steps"] > 0
    assert result["ablation" if args[0] == "--ablation" else "controller"] == args[1]


@needs_sim
def test_default_seeds_fall_back_with_a_note(tmp_path):
    proc = seedtool("run", "--max-time", "2", "--out", "o", cwd=tmp_path)
    assert proc.returncode == 0, proc.stderr
    reference = EXAMPLE.parent / "reference" / "world1-5x5.seed.json"
    if not reference.exists():
        assert "example.seed.json" in proc.stderr
    assert "completed in" in proc.stdout and "antibody switches" in proc.stdout


@needs_sim
def test_reaches_the_finish_of_world1(tmp_path, good_seeds):
    """With the hand-picked seeds (the random example seeds do not finish World 1)."""
    result = one_json(seedtool("run", "--json", "--seeds", str(good_seeds), "--seed", "0", "--out", "o",
                               cwd=tmp_path))
    assert result["completed"] is True and result["doors"] == 2
    assert result["q"] == pytest.approx((result["time_s"] + 8 * result["collisions"]) / 2, abs=1e-2)


@needs_sim
def test_ctrl_c_stops_cleanly_and_keeps_the_log(tmp_path):
    import signal

    from spawned import Spawned

    with Spawned([str(SEEDTOOL), "run", "--controller", "hand", "--out", "o"], cwd=tmp_path) as proc:
        proc.until("seedtool run: hand on sim:world1", "err")  # the run announces itself once the robot is open
        proc.send_signal(signal.SIGINT)
        code = proc.wait(60)
    assert "Traceback" not in proc.err
    log = (tmp_path / "o" / "steps.jsonl").read_text()  # streamed as the run went
    assert len(log.splitlines()) < 3000  # cut short: the hand controller needs ~3500 steps
    assert code == 130
    assert proc.out.startswith("interrupted after")  # the summary survives the interrupt


# --- hardening: the log is streamed, strict and never overwritten; the summary survives anything ----


def _zenoh_host(tmp_path: Path, robot, *args: str):
    """`seedtool run --robot zenoh:bot ARGS` against an in-process server for `robot` (a scripted robot
    whose steps the test can wait on): (server, process)."""
    import os

    from spawned import seedtool as spawn
    from test_zenoh import server_on_free_port

    server, endpoint = server_on_free_port(robot, "bot")
    config = tmp_path / "host.json5"
    config.write_text(json.dumps({"mode": "client", "connect": {"endpoints": [endpoint]},
                                  "scouting": {"multicast": {"enabled": False}}}))
    return server, spawn("run", "--robot", "zenoh:bot", "--controller", "hand", *args, cwd=tmp_path,
                         env={**os.environ, "ZENOH_CONFIG": str(config)})


def _strict_lines(path: Path) -> list[dict]:
    return [json.loads(line, parse_constant=lambda c: pytest.fail(f"{c} in {path}")) for line in
            path.read_text().splitlines()]


@pytest.mark.parametrize("signame", ["SIGKILL", "SIGTERM"])
def test_a_killed_run_keeps_every_step_it_made(tmp_path, signame):
    """The issue's case: a host driving a robot over zenoh killed mid-run. SIGKILL loses no finished step
    (the log is written line by line); SIGTERM also prints the summary (--json: interrupted)."""
    import signal

    from test_zenoh import ScriptedRobot

    robot = ScriptedRobot()
    server, host = _zenoh_host(tmp_path, robot, "--json", "--out", "o")
    with server, host:
        assert robot.wait_for(lambda r: r.steps >= 40, timeout=30), host.err
        host.send_signal(getattr(signal, signame))
        code = host.wait(30)
        made = robot.steps
    steps = _strict_lines(tmp_path / "o" / "steps.jsonl")
    assert made - 1 <= len(steps) <= made + 1  # each step is logged before the robot steps
    if signame == "SIGKILL":
        assert code == -signal.SIGKILL
    else:
        assert code == 130
        summary = json.loads(host.out)
        assert summary["interrupted"] is True and summary["error"] is None and summary["steps"] == len(steps)


def test_a_non_finite_state_ends_the_run_in_one_line_and_keeps_a_strict_log(tmp_path, monkeypatch):
    from ais_runtime.network import Network
    from inproc import cli

    real = Network.introspect
    calls = {"n": 0}

    def diverging(self):
        calls["n"] += 1
        out = real(self)
        if calls["n"] >= 6:  # as a network with unstable constants does
            out["concentration"] = [float("nan")] * len(out["concentration"])
        return out

    monkeypatch.setattr(Network, "introspect", diverging)
    monkeypatch.chdir(tmp_path)
    outcome = cli("run", "--json", "--out", "o", "--max-time", "60")
    assert outcome.failed_in_one_line() and "step 5" in outcome.err and "concentration" in outcome.err, outcome
    summary = json.loads(outcome.out)  # the summary still comes, naming the error
    assert "concentration is not a finite number" in summary["error"] and summary["steps"] == 5
    assert len(_strict_lines(tmp_path / "o" / "steps.jsonl")) == 5


def test_a_failing_plot_leaves_the_summary_and_the_log(tmp_path, monkeypatch):
    from inproc import cli

    def broken(*args, **kw):
        raise OverflowError("cannot draw that")

    monkeypatch.setattr("sim.draw.draw_map", broken)
    monkeypatch.chdir(tmp_path)
    outcome = cli("run", "--controller", "hand", "--json", "--out", "o", "--max-time", "5")
    assert outcome.code == 0, outcome
    summary = json.loads(outcome.out)
    assert summary["plot"] is None and summary["steps"] == len(_strict_lines(tmp_path / "o" / "steps.jsonl"))
    assert "no trajectory plot (OverflowError: cannot draw that)" in outcome.err


def test_run_never_writes_over_a_previous_run(tmp_path, monkeypatch):
    from inproc import cli

    monkeypatch.chdir(tmp_path)
    assert cli("run", "--controller", "hand", "--out", "o", "--max-time", "2").code == 0
    first = (tmp_path / "o" / "steps.jsonl").read_bytes()
    again = cli("run", "--controller", "hand", "--out", "o", "--max-time", "4")
    assert again.refused_in_one_line() and "holds a previous run" in again.err, again
    assert (tmp_path / "o" / "steps.jsonl").read_bytes() == first
    for _ in range(3):  # the default folder: a fresh one each time, even within one second
        assert cli("run", "--controller", "hand", "--max-time", "2").code == 0
    logs = sorted((tmp_path / "runs").glob("run-*/steps.jsonl"))
    assert len(logs) == 3


def test_run_options_are_checked_before_anything_is_written(tmp_path, monkeypatch):
    from inproc import cli

    monkeypatch.chdir(tmp_path)
    (tmp_path / "afile").write_text("x")
    for args in (["--seed", "-1"], ["--seed", str(2**63)], ["--max-time", "nan"], ["--max-time", "-1"],
                 ["--max-time", "0"], ["--robot", "sim:"], ["--robot", "nope:x"], ["--config", "missing.toml"],
                 ["--out", "afile/o"], ["--zenoh-config", "missing.json5", "--robot", "zenoh:x"]):
        before = sorted(p.name for p in tmp_path.iterdir())
        outcome = cli("run", *args)
        assert outcome.refused_in_one_line(), (args, outcome)
        assert sorted(p.name for p in tmp_path.iterdir()) == before, args
