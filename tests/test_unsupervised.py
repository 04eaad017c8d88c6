"""Runs on robots without a supervisor (issue 29): they end by themselves at --max-time, the paper's time
limit by default, with a bounded log; a served sim ends the host's run with its episode; and odometry
the commanded speeds cannot explain is flagged, counted and never taken as motion. Through the real
drivers and mocks (pty, loopback sockets, zenoh)."""

from __future__ import annotations

import json

import numpy as np
import pytest

from bridge.mock_serial import MockSerial
from bridge.serial import SerialEpuck
from inproc import cli
from seeds.odometry import OdometryCheck
from seeds.robot import IR_PERIOD_S, Observation
from seedtool import run as run_cmd
from sim.supervisor import TIME_LIMIT_S
from spawned import seedtool
from tiny_worlds import SEALED

LIMIT_STEPS = int(TIME_LIMIT_S / IR_PERIOD_S)  # 6510 periods: a lock-step run's last step is at 1249.92 s


@pytest.fixture
def sealed(tmp_path) -> str:
    """A one-room world whose finish is out of reach: every episode runs into the time limit."""
    path = tmp_path / "sealed.toml"
    path.write_text(SEALED)
    return str(path)


@pytest.mark.slow
def test_a_run_on_a_robot_without_a_supervisor_ends_at_the_papers_time_limit(tmp_path, sealed):
    """The issue's probe: `mock serial --clock lockstep` + `run --robot serial:PTY --controller hand`; the
    mock reached 1250 s, the host went on to 51,271 simulated s and a 50 MB log in 5 minutes."""
    with seedtool("mock", "serial", "--world", sealed, "--clock", "lockstep", "--engine", "compiled") as mock:
        pty = mock.line().strip()
        with seedtool("run", "--robot", f"serial:{pty}", "--controller", "hand", "--out", str(tmp_path / "o")) as host:
            assert host.wait(120) == 0, host.err
        summary = host.out
    assert f"stopped at --max-time {TIME_LIMIT_S:g} s (the default without a supervisor: the paper's time limit)" \
        in summary, summary
    assert f"in {LIMIT_STEPS * IR_PERIOD_S:.1f} s ({LIMIT_STEPS + 1} steps)" in summary
    log = (tmp_path / "o" / "steps.jsonl").read_text().splitlines()
    assert len(log) == LIMIT_STEPS + 1 and json.loads(log[-1])["t"] == pytest.approx(LIMIT_STEPS * IR_PERIOD_S)
    assert run_cmd.UNSUPERVISED_MAX_TIME_S == TIME_LIMIT_S
    help_text = " ".join(cli("run", "--help").out.split())
    assert f"a robot without a supervisor at {TIME_LIMIT_S:g} s, the paper's time limit" in help_text.replace("│ ", "")


def test_the_log_is_bounded_and_the_run_stops_at_its_bound(tmp_path, monkeypatch):
    monkeypatch.setattr(run_cmd, "MAX_LOG_BYTES", 20_000)
    monkeypatch.chdir(tmp_path)
    outcome = cli("run", "--controller", "hand", "--max-time", "1000", "--out", "o", "--json")
    assert outcome.code == 0, outcome
    summary = json.loads(outcome.out)
    size = (tmp_path / "o" / "steps.jsonl").stat().st_size
    assert summary["ended_by"] == "log_bound" and 20_000 <= size < 21_000 and summary["time_s"] < 100


def test_a_served_sim_whose_episode_ended_ends_the_hosts_run(tmp_path):
    """`mock zenoh` sends its supervisor's status with every step: the host stops with the episode, at the
    finish (and a second host gets a fresh episode, which ends it too)."""
    from test_zenoh_cli import serving
    from tiny_worlds import reachable

    world = tmp_path / "open.toml"
    world.write_text(reachable("open"))
    proc, endpoint, first = serving("mock", "zenoh", "--world", str(world), "--name", "open", "--engine", "compiled")
    config = tmp_path / "client.json5"
    config.write_text(json.dumps({"mode": "client", "connect": {"endpoints": [endpoint]},
                                  "scouting": {"multicast": {"enabled": False}}}))
    with proc:
        for k in range(2):
            outcome = cli("run", "--robot", "zenoh:open", "--zenoh-config", str(config), "--controller", "hand",
                          "--json", "--out", str(tmp_path / f"o{k}"))
            assert outcome.code == 0, outcome
            summary = json.loads(outcome.out)
            assert summary["ended_by"] == "supervisor" and summary["max_time_s"] is None and summary["completed"]
            assert summary["time_s"] < 60


class _Jumping:
    """A sim whose step counters jump by half their span every `every`-th reply (every reply by default):
    a damaged or garbled counter, as the issue's probe had (45 m of path in 6 s)."""

    def __init__(self, world: str, every: int = 1) -> None:
        from sim.robot import SimRobot

        self.sim, self.every, self.n = SimRobot(world, seed=0, engine="compiled"), every, 0

    def read(self) -> Observation:
        obs = self.sim.read()
        self.n += 1
        left, right = obs.odometry
        jump = 32_000 * (self.n // self.every)
        return Observation(obs.t, obs.prox, (left + jump, right - jump))

    def __getattr__(self, name):
        return getattr(self.sim, name)


def test_impossible_odometry_is_flagged_in_one_line_logged_counted_and_not_integrated(tmp_path, monkeypatch, sealed):
    monkeypatch.chdir(tmp_path)
    with MockSerial(_Jumping(sealed), tcp_port=0) as mock:
        outcome = cli("run", "--robot", f"serial:{mock.url}", "--controller", "hand", "--max-time", "6", "--json",
                      "--out", "o")
    assert outcome.code == 0, outcome
    warnings = [line for line in outcome.err.splitlines() if "step counters moved" in line]
    assert len(warnings) == 1 and "flagged (odometry_implausible in steps.jsonl)" in warnings[0], outcome.err
    summary = json.loads(outcome.out)
    log = [json.loads(line) for line in (tmp_path / "o" / "steps.jsonl").read_text().splitlines()]
    assert summary["odometry_implausible"] == len(log) - 1 == summary["steps"] - 1
    assert [r["odometry_implausible"] for r in log] == [False] + [True] * (len(log) - 1)
    assert all(r["odometry_pose"] == [0.0, 0.0, 0.0] for r in log)  # 6 s of jumps, no metre of path
    assert abs(log[-1]["odometry"][0]) > 30 * 32_000 / 2  # the robot's own report, logged as it came

    text = cli("run", "--robot", "sim:world1", "--controller", "hand", "--max-time", "3", "--out", "p")
    assert text.code == 0 and "odometry:" not in text.out  # a sound robot: nothing flagged, nothing said
    with MockSerial(_Jumping(sealed, every=10**9), tcp_port=0) as mock:
        sound = cli("run", "--robot", f"serial:{mock.url}", "--controller", "hand", "--max-time", "30", "--json",
                    "--out", "q")
    assert json.loads(sound.out)["odometry_implausible"] == 0 and "step counters" not in sound.err


def test_the_cycle_detector_never_takes_an_impossible_reading_as_motion(sealed):
    """The network's confinement (ais_runtime/cycles.py) is fed the checked steps: none of the jumps, so
    it never sees the robot leave, nor the robot confined on no evidence."""
    from ais_runtime.config import NetworkConfig
    from ais_runtime.controllers import make_controller, reference_seeds
    from seeds.loop import run
    from seeds.seedfile import load

    def network():
        return make_controller("ais", "none", load(reference_seeds("world1")), np.random.default_rng(0), NetworkConfig())

    seen = {}
    for name, every, check in (("checked", 1, OdometryCheck()), ("unchecked", 1, None), ("glitch", 25, OdometryCheck())):
        ctl = network()
        act, steps = ctl.act, []
        ctl.act = lambda sensed, t: (steps.append(sensed.odometry), act(sensed, t))[1]
        with MockSerial(_Jumping(sealed, every)) as mock:
            robot = SerialEpuck(mock.url)
            try:
                run(robot, ctl, max_time=60.0, odometry=check)
            finally:
                robot.close()
        seen[name] = (steps, ctl.confinement)
    steps, confinement = seen["checked"]
    assert steps[0] == (0, 0) and all(s is None for s in steps[1:])
    assert confinement.odometer.pose == (0.0, 0.0, 0.0) and confinement.seconds(60.0) == 0.0
    steps, _ = seen["unchecked"]  # what the detector was fed before: 32,000 steps more every period
    assert max(abs(s[0]) for s in steps) > 10**6
    steps, _ = seen["glitch"]  # a jump now and then: that reading is left out, the rest passed on
    known = [s for s in steps if s is not None]
    assert 0 < len(steps) - len(known) <= len(steps) // 25 + 1
    assert all(abs(b[0] - a[0]) < 200 for a, b in zip(known, known[1:]))  # the steps passed on never jump
