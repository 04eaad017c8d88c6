"""End to end: the hand-designed controller and the idiotypic network drive World 1's simulated e-puck
to the finish through the WiFi mock (real loopback TCP) and the Pi-puck mock (the fake I2C bus and
capture), with the very Status of the same run straight on the sim; `seedtool run` and `seedtool serve`
on those links, a lost link's exit status, and the zenoh robot side's watchdog in front of each."""

from __future__ import annotations

import functools
import json
import subprocess
import threading
import time

import numpy as np
import pytest

from bridge import sercom
from bridge.mock_pipuck import MockPiPuck
from bridge.mock_wifi import MockWifi
from bridge.pipuck import PiPuckEpuck
from bridge.wifi import WifiEpuck
from bridge.zenoh import WHEEL_TIMEOUT_S, RobotServer, ZenohRobot
from inproc import cli
from seeds.loop import run
from seeds.robot import Status
from test_serial import ToyRobot
from test_serial_e2e import MAX_TIME_S, SEEDTOOL, SEEDS, _Finished, _Mock, _Quantised
from test_zenoh import free_endpoint

CONTROLLERS = ("hand", "ais")
WAIT_S = 5.0  # upper bound for anything these tests wait on


def _controller(kind: str, seed: int):
    from ais_runtime.controllers import make_controller, reference_seeds
    from seeds.seedfile import load

    rng = np.random.default_rng(seed)
    antibodies = load(reference_seeds("world1")).antibodies if kind == "ais" else None
    return make_controller(kind, "none", antibodies, rng)


class _Wire(_Quantised):
    """The sim at the wire's resolution: wheel speeds in whole steps/s; frames in RGB565 or as they are."""

    def __init__(self, sim, rgb565: bool) -> None:
        super().__init__(sim)
        self.rgb565 = rgb565

    def look(self):
        return super().look() if self.rgb565 else self.sim.look()


@functools.cache
def _reference(kind: str, rgb565: bool) -> tuple[int, Status]:
    """The first seed whose run straight on the sim (at the wire's resolution) finishes, and its final Status."""
    from sim.robot import SimRobot

    for seed in SEEDS:
        robot = _Wire(SimRobot("world1", seed=seed), rgb565)
        status = run(robot, _controller(kind, seed), max_time=MAX_TIME_S)
        robot.close()
        if status.completed:
            return seed, status
    pytest.fail(f"the {kind} controller finishes World 1 with none of the seeds {SEEDS}")


def _drive_to_the_finish(robot, device, kind: str, seed: int) -> None:
    def stop_at_finish(t, sensed, speeds):
        if device.done:
            raise _Finished

    try:
        with pytest.raises(_Finished):
            run(robot, _controller(kind, seed), max_time=MAX_TIME_S, on_step=stop_at_finish)
    finally:
        robot.close()


@pytest.mark.slow
@pytest.mark.parametrize("kind", CONTROLLERS)
def test_the_controllers_reach_the_finish_over_wifi(kind):
    from sim.robot import SimRobot

    seed, reference = _reference(kind, rgb565=True)  # the WiFi frame is RGB565
    sim = SimRobot("world1", seed=seed)
    with MockWifi(sim) as mock:
        robot = WifiEpuck("127.0.0.1", mock.port)
        _drive_to_the_finish(robot, mock.device, kind, seed)
    assert mock.wait_event("finished", 0)["doors"] == 2, mock.events
    assert sim.status() == reference  # the link is transparent: the very run of the sim itself
    assert robot.faults == robot.reconnects == 0


@pytest.mark.parametrize("kind", CONTROLLERS)
def test_the_controllers_reach_the_finish_from_a_pipuck(kind):
    from sim.robot import SimRobot

    seed, reference = _reference(kind, rgb565=False)  # the Pi's capture is 8 bits a channel
    sim = SimRobot("world1", seed=seed)
    mock = MockPiPuck(sim)
    robot = PiPuckEpuck(mock.bus, camera=mock.camera)
    _drive_to_the_finish(robot, mock.device, kind, seed)
    assert mock.wait_event("finished")["doors"] == 2, mock.events
    assert sim.status() == reference
    assert robot.faults == robot.reconnects == 0 and mock.device.rejected == 0 and mock.camera.frames > 0


@pytest.mark.slow
def test_seedtool_run_over_wifi_reaches_the_finish_and_a_dropped_link_exits_3(tmp_path):
    seed, reference = _reference("hand", rgb565=True)
    mock = _Mock("--clock", "lockstep", "--seed", str(seed), kind="wifi")
    try:
        assert mock.url.startswith("127.0.0.1:")
        done = subprocess.run(
            [SEEDTOOL, "run", "--robot", f"wifi:{mock.url}", "--controller", "hand", "--seed", str(seed),
             "--max-time", str(reference.time_s + 5), "--json", "--out", str(tmp_path / "run")],
            capture_output=True, text=True, timeout=120)
        assert done.returncode == 0, done.stderr
        assert mock.event("connected", WAIT_S)
        finished = mock.event("finished", WAIT_S)
        assert finished["doors"] == 2 and finished["time_s"] == pytest.approx(reference.time_s)
    finally:
        assert mock.stop() == 0
    mock = _Mock("--clock", "lockstep", "--disconnect-after", "40", kind="wifi")
    try:
        done = subprocess.run([SEEDTOOL, "run", "--robot", f"wifi:{mock.url}", "--controller", "hand",
                               "--max-time", "100", "--out", str(tmp_path / "lost")],
                              capture_output=True, text=True, timeout=120)
        assert done.returncode == 3 and "seedtool: link lost: wifi link to" in done.stderr, done.stderr
        assert "Traceback" not in done.stderr
        assert mock.event("link_dropped", WAIT_S)["after_requests"] == 40
        assert mock.event("stopped", WAIT_S) is not None  # the motors stopped with the link
    finally:
        mock.stop()


def test_bad_pipuck_and_mock_wifi_input_is_one_line(tmp_path):
    for args in (["run", "--robot", "pipuck:97,camera=none", "--max-time", "1", "--out", str(tmp_path)],
                 ["serve", "--robot", "pipuck:97,camera=none"],
                 ["run", "--robot", "pipuck,fov=400", "--out", str(tmp_path)],
                 ["mock", "wifi", "--port", "70000"],
                 ["mock", "wifi", "--garble", "2"]):
        assert cli(*args).refused_in_one_line(), args  # in this process: no interpreter to start per case


class _Wheels(ToyRobot):
    """A ToyRobot whose wheel commands can be waited for."""

    def __init__(self) -> None:
        super().__init__()
        self.cond = threading.Condition()
        self.changed_at = 0.0  # monotonic time of the last change of the wheels

    def drive(self, left: float, right: float) -> None:
        with self.cond:
            if (left, right) != self.wheels:
                self.changed_at = time.monotonic()
            super().drive(left, right)
            self.cond.notify_all()

    def wait(self, moving: bool) -> bool:
        with self.cond:
            return self.cond.wait_for(lambda: (self.wheels != (0.0, 0.0)) == moving, WAIT_S)


def _watchdog_through_zenoh(toy: _Wheels, name: str, endpoint: str) -> None:
    """A host drives over zenoh, then goes quiet: the robot side stops the motors WHEEL_TIMEOUT_S later."""
    with ZenohRobot(name, connect=[endpoint]) as host:
        host.read()
        host.drive(300.0, 300.0)
        host.step()
        assert toy.wait(moving=True), "the wheel command never reached the robot"
        started = toy.changed_at
        assert toy.wait(moving=False), f"the motors still ran {WAIT_S} s after the last command"
        assert toy.changed_at - started >= WHEEL_TIMEOUT_S - 0.05  # zenoh's watchdog, not a mock's
        assert host.info["wheel_timeout_s"] == WHEEL_TIMEOUT_S


def test_seedtool_serve_puts_a_wifi_epuck_on_zenoh_with_the_watchdog():
    toy, endpoint = _Wheels(), free_endpoint()
    with MockWifi(toy) as mock:  # lock step: the mock's own watchdog cannot run out here
        serve = subprocess.Popen([SEEDTOOL, "serve", "--robot", f"wifi:{mock.url}", "--name", "wifi-bot",
                                  "--listen", endpoint], stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
        try:
            ready = json.loads(serve.stdout.readline())
            assert ready["name"] == "wifi-bot" and ready["robot"] == f"wifi:{mock.url}"
            _watchdog_through_zenoh(toy, "wifi-bot", endpoint)
        finally:
            serve.terminate()
            assert serve.wait(timeout=10) == 0
        assert "motors stopped: no wheel command for 0.5 s" in serve.stderr.read()
        assert toy.wheels == (0.0, 0.0) and mock.device.speeds == (0, 0)


def test_a_served_pipuck_has_the_watchdog():
    toy = _Wheels()
    mock = MockPiPuck(toy)
    robot, endpoint = PiPuckEpuck(mock.bus, camera=mock.camera), free_endpoint()
    with RobotServer(robot, "pipuck-bot", listen=[endpoint], info={"kind": "pipuck"}):
        _watchdog_through_zenoh(toy, "pipuck-bot", endpoint)
    robot.close()
    assert mock.device.speeds == (0, 0) and sercom.units_to_steps(toy.wheels[0]) == 0
