"""Calibrating a robot's IR against a wall: a mock e-puck whose IR reads 0.6 x the sim's + 80, measured
through the serial mock's real bytes, fitted, and mapped back, so its antigens on an approach to a wall
are the sim's again; the calibration file; the commands."""

from __future__ import annotations

import functools
import json
import re
import subprocess

import pytest

from bridge import calibration as cal
from bridge.mock_serial import MockSerial
from bridge.serial import SerialEpuck
from inproc import cli
from seeds.antigens import Perception
from seeds.errors import UserError
from test_serial_e2e import SEEDTOOL, _Mock

GAIN, OFFSET = 0.6, 80.0


def _perturbed():
    from sim.robot import Perturbation

    return Perturbation(ir_gain=GAIN, ir_offset=OFFSET)


@functools.cache
def _measured() -> cal.Calibration:
    """The mock e-puck on the calibration stand, calibrated through its serial link."""
    from sim.robot import SimRobot

    sim = SimRobot("wall", seed=0, perturbation=_perturbed())
    with MockSerial(sim) as mock:
        robot = SerialEpuck(mock.url)
        try:
            samples = cal.record(robot)
        finally:
            robot.close()
    assert sim.pose[0] == pytest.approx(1.153 - cal.STATIONS * cal.STATION_STEP_M, abs=0.002)  # backed 6 cm
    return cal.fit(samples, "serial:mock")


def test_the_fit_recovers_the_robots_gain_and_offset_for_every_sensor():
    c = _measured()
    assert all(abs(g - GAIN) < 0.02 for g in c.gains), c.gains
    assert all(abs(o - OFFSET) < 4 for o in c.offsets), c.offsets
    assert all(n >= 100 for n in c.samples)  # every sensor swept past the wall at every station
    assert all(r < 120 for r in c.rms)  # the sim's own noise at 7-12 % of the value, in its units
    assert all(abs(v - 2400) < 0.03 * 2400 for v in c.apply([round(GAIN * 2400 + OFFSET)] * 8))


def _approach_world(tmp_path, start: str) -> str:
    from sim.world import WORLDS_DIR

    text = (WORLDS_DIR / "wall.toml").read_text().replace("start = [1.153, 0.5, 0.0]", f"start = {start}")
    path = tmp_path / "approach.toml"
    path.write_text(text)
    return str(path)


def _antigens(robot, speed: float, periods: int = 60) -> list[int]:
    perception, out = Perception(), []
    for _ in range(periods):
        out.append(int(perception.update(robot.read().prox).antigen))
        robot.drive(speed, speed)
        robot.step()
    return out


# Into the wall at 17 degrees nose first, then tail first at 11 degrees: the front and the rear sensors.
APPROACHES = [("[1.0, 0.45, 0.3]", 150.0), ("[1.0, 0.55, 2.94]", -150.0)]


@pytest.mark.parametrize("start, speed", APPROACHES)
def test_calibration_brings_the_antigens_of_an_approach_back_to_the_sims(tmp_path, start, speed):
    from sim.robot import SimRobot

    world = _approach_world(tmp_path, start)
    sim_antigens = _antigens(SimRobot(world, seed=4), speed)
    assert {0, 5, 7} & set(sim_antigens) and max(sim_antigens) >= 5  # from nothing sensed to a collision
    seen = {}
    for name, wrap in (("calibrated", lambda r: cal.Calibrated(r, _measured())), ("raw", lambda r: r)):
        with MockSerial(SimRobot(world, seed=4, perturbation=_perturbed())) as mock:
            robot = SerialEpuck(mock.url)
            try:
                seen[name] = _antigens(wrap(robot), speed)
            finally:
                robot.close()
    assert seen["calibrated"] == sim_antigens
    assert sum(a != b for a, b in zip(seen["raw"], sim_antigens)) > 10  # uncalibrated, it senses the wall late


def test_the_calibration_file_round_trips_and_bad_ones_are_refused(tmp_path):
    c = _measured()
    path = tmp_path / "c.json"
    cal.save(c, path)
    back = cal.load(path)
    assert back.apply(range(0, 4000, 500)) == c.apply(range(0, 4000, 500)) and back.robot == "serial:mock"
    doc = json.loads(path.read_text())
    for change, message in [
        (lambda d: d.update(format="other"), "format: not a seedtool.calibration file"),
        (lambda d: d.update(version=2), "version: 2 is not 1"),
        (lambda d: d["sensors"].pop(), "sensors: expected a list of 8"),
        (lambda d: d["sensors"][3].update(gain=0.0), r"sensors\[3\].gain: 0 is outside"),
        (lambda d: d["sensors"][5].update(offset="80"), r"sensors\[5\].offset: \"80\" is not a number"),
        (lambda d: d.update(ir_curve="mine"), "ir_curve"),
        (lambda d: d.update(colour="blue"), "colour: unknown key"),
        (lambda d: d["sensors"][0].update(gian=1.0), r"sensors\[0\].gian: unknown key"),
    ]:
        bad = json.loads(json.dumps(doc))
        change(bad)
        path.write_text(json.dumps(bad))
        with pytest.raises(UserError, match=message):
            cal.load(path)
    path.write_text("{")
    with pytest.raises(UserError, match="not valid JSON"):
        cal.load(path)
    huge = json.loads(json.dumps(doc))
    huge["sensors"][2]["samples"] = 10**400  # JSON integers have any number of digits: an OverflowError before
    path.write_text(json.dumps(huge))
    with pytest.raises(UserError, match=r"sensors\[2\].samples: an integer of about 400 digits is not a number"):
        cal.load(path)


def test_a_robot_away_from_any_wall_is_refused():
    from sim.robot import SimRobot

    with pytest.raises(UserError, match=r"gain against the sim outside .*: ps0 .*, ps7 .*touching a flat wall"):
        cal.fit(cal.record(SimRobot("world1", seed=0)))  # World 1's start is 20 cm from its walls


@pytest.mark.slow
def test_seedtool_calibrate_then_run_with_the_calibration(tmp_path):
    mock = _Mock("--world", "wall", "--clock", "lockstep", "--ir-gain", str(GAIN), "--ir-offset", str(OFFSET))
    out = tmp_path / "epuck.json"
    try:
        done = subprocess.run([SEEDTOOL, "calibrate", "--robot", f"serial:{mock.url}", "--out", str(out), "--json"],
                              capture_output=True, text=True, timeout=120)
        assert done.returncode == 0, done.stderr
        report = json.loads(done.stdout)
        assert report["file"] == str(out) and len(report["sensors"]) == 8
        assert all(abs(s["gain"] - GAIN) < 0.02 for s in report["sensors"])
        again = subprocess.run([SEEDTOOL, "calibrate", "--robot", f"serial:{mock.url}", "--out", str(out)],
                               capture_output=True, text=True, timeout=60)
        assert again.returncode == 2 and "exists" in again.stderr  # never written over
        run = subprocess.run([SEEDTOOL, "run", "--robot", f"serial:{mock.url}", "--calibration", str(out),
                              "--controller", "hand", "--max-time", "3", "--json", "--out", str(tmp_path / "run")],
                             capture_output=True, text=True, timeout=120)
        assert run.returncode == 0, run.stderr
        assert json.loads(run.stdout)["calibration"] == str(out)
    finally:
        assert mock.stop() == 0
    for args in (["calibrate", "--robot", "sim:world1"],
                 ["run", "--robot", "sim:world1", "--calibration", str(out), "--out", str(tmp_path / "r2")],
                 ["serve", "--robot", "sim:world1", "--calibration", str(out)]):
        assert cli(*args).refused_in_one_line(), args  # in this process: no interpreter to start per case


# --- a robot whose odometry does not follow its wheels (issue 29) ---
class _Counters:
    """The calibration stand's sim whose step counters misbehave as `kind` says: frozen (a blocked wheel, a
    dead encoder), random, wrapping every reply (half the counter's span a reply), or swinging between
    its two ends every reply (changes of 1-2 steps once unwrapped)."""

    def __init__(self, kind: str, seed: int = 0) -> None:
        import numpy as np
        from sim.robot import SimRobot

        self.sim, self.kind, self.n = SimRobot("wall", seed=seed, engine="compiled"), kind, 0
        self.rng = np.random.default_rng(seed)

    def read(self):
        from seeds.robot import Observation

        obs = self.sim.read()
        self.n += 1
        counts = {"frozen": lambda: (123, -45), "random": lambda: tuple(int(v) for v in self.rng.integers(-32768, 32768, 2)),
                  "wrapping": lambda: (32767 * self.n, -32767 * self.n),
                  "swinging": lambda: (32767, -32768) if self.n % 2 else (-32768, 32767)}[self.kind]()
        return Observation(obs.t, obs.prox, counts)

    def __getattr__(self, name):
        return getattr(self.sim, name)


BAD_COUNTERS = [("frozen", "lockstep"), ("frozen", "realtime"), ("random", "lockstep"), ("wrapping", "lockstep"),
                ("swinging", "realtime")]


@pytest.mark.parametrize("kind, clock", BAD_COUNTERS)
def test_calibrate_stops_the_motors_and_exits_in_one_line_when_the_counters_do_not_follow(tmp_path, kind, clock):
    """The issue's probe: frozen counters drove the robot backwards for 59 s until it was killed, jumping
    ones spun it for 90 s. Now the motors are stopped and calibrate exits 2 in one line, well within 30 s
    even on a robot in real time, and writes nothing."""
    import time

    from test_full_disk import _last_command_stops_the_motors, _Wire

    mock = MockSerial(_Counters(kind), clock=clock, tcp_port=0)
    wire = _Wire(mock)
    out = tmp_path / "c.json"
    with mock:
        began = time.monotonic()
        done = subprocess.run([SEEDTOOL, "calibrate", "--robot", f"serial:{mock.url}", "--out", str(out)],
                              capture_output=True, text=True, timeout=60)
        seconds = time.monotonic() - began
        assert mock.wait_event("disconnected", 10) is not None
    assert done.returncode == 2 and "Traceback" not in done.stderr, done.stderr
    errors = [line for line in done.stderr.splitlines() if line.startswith("seedtool: error: ")]
    assert len(errors) == 1 and "step counter" in errors[0], done.stderr
    assert seconds < 30, seconds
    assert _last_command_stops_the_motors("serial", bytes(wire.received))
    assert not out.exists()


@pytest.mark.slow
def test_calibrate_stops_when_a_fast_mocks_episode_ends_under_it(tmp_path):
    """The issue's `mock wifi --clock x50 --ir-gain 0.05 --ir-offset 4095`: the sim reaches its 1250 s
    time limit before the stand is done and freezes the robot, and calibrate drove on against the
    frozen counters for 5 minutes. Now the stand stops within FOLLOW_READINGS readings of the freeze
    (x200 here: the limit comes 6 s into the stand)."""
    import time

    from bridge.mock_wifi import MockWifi
    from sim.robot import Perturbation, SimRobot
    from sim.supervisor import TIME_LIMIT_S

    sim = SimRobot("wall", seed=0, engine="compiled", perturbation=Perturbation(ir_gain=0.05, ir_offset=4095))
    with MockWifi(sim, clock="x200") as mock:
        began = time.monotonic()
        done = subprocess.run([SEEDTOOL, "calibrate", "--robot", f"wifi:{mock.url}", "--out", str(tmp_path / "c.json")],
                              capture_output=True, text=True, timeout=60)
        seconds = time.monotonic() - began
    errors = [line for line in done.stderr.splitlines() if line.startswith("seedtool: error: ")]
    assert done.returncode == 2 and len(errors) == 1 and "step counter" in errors[0], done.stderr
    assert seconds < 30 and sim.supervisor.time_s <= TIME_LIMIT_S + 0.2, seconds  # on a loaded machine the
    # bursts may also exceed what the commands allow first: either way the stand stops at once


def _stand(gain: float, offset: float) -> list[cal.Sample]:
    from sim.robot import Perturbation, SimRobot

    sim = SimRobot("wall", seed=0, engine="compiled", perturbation=Perturbation(ir_gain=gain, ir_offset=offset))
    with MockSerial(sim) as mock:
        robot = SerialEpuck(mock.url)
        try:
            return cal.record(robot)
        finally:
            robot.close()


def test_readings_clipped_at_zero_leave_the_fit():
    """A robot that reads 150 below the sim clips a third of its readings at 0; with them in the fit,
    the gains came out 0.94-0.97 and the offsets -42..-49."""
    c = cal.fit(_stand(1.0, -150.0))
    assert all(abs(g - 1.0) < 0.03 for g in c.gains), c.gains
    assert all(o < -100 for o in c.offsets), c.offsets


def test_too_few_readings_between_the_limits_are_refused_in_one_line_naming_the_sensors():
    """--ir-gain 20 --ir-offset -4095 reads 0 below a sim value of 205 and 4095 above 410: before, the
    calibration came out with gains of 3.1-4.9 and offsets of -124..-196, exit 0."""
    with pytest.raises(UserError) as refused:
        cal.fit(_stand(20.0, -4095.0))
    message = str(refused.value)
    assert "between the ADC's limits" in message and "clipped at 0 or 4095" in message and "\n" not in message
    assert {"ps3", "ps4", "ps5", "ps6"} <= set(re.findall(r"ps\d", message))
