"""`seedtool run` end to end through the installed entry point: the real CLI, sim and network."""

from __future__ import annotations

import importlib.util
import json
import subprocess
import sys
from pathlib import Path

import pytest

from seeds import __version__
from seeds.behaviours import Behaviour as B
from seeds.behaviours import BehaviourType as T
from seeds.behaviours import Side
from seeds.seedfile import EXAMPLE, Antibody, Provenance, SeedFile, now, save

SEEDTOOL = Path(sys.executable).with_name("seedtool")
needs_sim = pytest.mark.skipif(importlib.util.find_spec("pybullet") is None or
                               importlib.util.find_spec("sim.robot") is None, reason="the simulator is missing")
REQUIRED = {"completed", "time_s", "collisions", "doors", "q", "stalls", "stalled_s", "switches", "recruitments", "seed",
            "tool_version"}
L_, R_ = Side.LEFT, Side.RIGHT


def seedtool(*args: str, cwd: Path) -> subprocess.CompletedProcess:
    return subprocess.run([str(SEEDTOOL), *args], capture_output=True, text=True, cwd=cwd, timeout=120)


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

    proc = subprocess.Popen([str(SEEDTOOL), "run", "--controller", "hand", "--out", "o"], cwd=tmp_path,
                            stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True,
                            # a background job inherits SIGINT ignored; a user's terminal does not
                            preexec_fn=lambda: signal.signal(signal.SIGINT, signal.SIG_DFL))
    try:
        for line in proc.stderr:  # the run announces itself once the robot is open
            if line.startswith("seedtool run: hand on sim:world1"):
                break
        proc.send_signal(signal.SIGINT)
        _, err = proc.communicate(timeout=60)
    finally:
        proc.kill()
    assert "Traceback" not in err
    log = (tmp_path / "o" / "steps.jsonl").read_text()  # written in the finally that closed the robot
    assert len(log.splitlines()) < 3000  # cut short: the hand controller needs ~3500 steps
    assert proc.returncode == 130
