"""Benchmark: the serial bridge's round trip sensor reading -> decision -> wheel command, through a pty and
through socket:// on loopback, in both protocol modes (JSON lines, times in ms). Issue 6's target:
<= 2 ms median on the pty (the control period is 192 ms).

`python bench/serial_roundtrip.py [loops]`. The robot behind the mock is a fixed stand-in, so the figures
are the link and the protocol, not the simulator. The mock runs in its own process, as a robot would.
"""

import json
import subprocess
import sys
import time

import numpy as np

from bridge.mock_serial import MockSerial
from bridge.serial import MODES, SerialEpuck
from seeds.antigens import Perception
from seeds.robot import Observation

WARM_UP = 50


class StandIn:
    """A Robot that costs nothing: the same reading and frame every period."""

    def read(self):
        return Observation(0.0, (120, 40, 10, 5, 5, 10, 40, 300))

    def look(self):
        return np.zeros((3, 15, 3), np.uint8)

    def drive(self, left, right):
        pass

    def step(self):
        pass

    def status(self):
        return None

    def close(self):
        pass


def serve(transport: str) -> None:
    """The mock's process: print the url, serve until stdin closes."""
    with MockSerial(StandIn(), clock="lockstep", tcp_port=0 if transport == "tcp" else None) as mock:
        print(mock.url, flush=True)
        sys.stdin.read()


def time_steps(robot, loops: int) -> dict:
    """Each link's figures: `loops` control steps (read, Table 1's antigen, drive) timed after WARM_UP
    untimed ones, then 100 camera frames; the robot is closed after."""
    perception = Perception()
    times = []
    for k in range(WARM_UP + loops):
        start = time.perf_counter()
        sensed = perception.update(robot.read().prox)  # decision: Table 1's antigen, then a wheel pair
        robot.drive(*((300.0, -300.0) if sensed.antigen.is_obstacle else (500.0, 500.0)))
        if k >= WARM_UP:
            times.append(time.perf_counter() - start)
    frame_start = time.perf_counter()
    for _ in range(100):
        robot.look()
    frame_ms = (time.perf_counter() - frame_start) * 10.0
    robot.close()
    ms = np.array(times) * 1000.0
    return {
        "median_ms": round(float(np.median(ms)), 3),
        "p99_ms": round(float(np.percentile(ms, 99)), 3),
        "max_ms": round(float(ms.max()), 3),
        "camera_frame_ms": round(frame_ms, 3),
        "faults": robot.faults,
    }


def round_trips(transport: str, mode: str, loops: int) -> dict:
    mock = subprocess.Popen([sys.executable, __file__, "--serve", transport], stdin=subprocess.PIPE,
                            stdout=subprocess.PIPE, text=True)
    try:
        robot = SerialEpuck(mock.stdout.readline().strip(), period=0, mode=mode)
        figures = time_steps(robot, loops)
    finally:
        mock.stdin.close()
        mock.wait(timeout=10)
    return {"bench": "serial_roundtrip", "transport": "pty" if transport == "pty" else "socket://127.0.0.1",
            "mode": mode, "loops": loops, **figures}


if __name__ == "__main__":
    if sys.argv[1:2] == ["--serve"]:
        serve(sys.argv[2])
        sys.exit()
    n = int(sys.argv[1]) if len(sys.argv) > 1 else 2000
    for transport in ("pty", "tcp"):
        for mode in MODES:
            print(json.dumps(round_trips(transport, mode, n)), flush=True)
