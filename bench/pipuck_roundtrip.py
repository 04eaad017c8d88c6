"""Benchmark: the Pi-puck I2C link's round trip sensor reading -> decision -> wheel command through its
HIL mock (JSON, times in ms), and one camera frame (a 640 x 480 capture, cut to 15 x 3).

`python bench/pipuck_roundtrip.py [loops]`. The mock is a fake smbus2 bus in this process (an I2C bus
has no second process to put it in), in front of the stand-in robot of bench/serial_roundtrip.py, so
the figures are the driver, the transaction's encoding and checksums, and the mock; a real bus at
100 kHz adds about 6 ms of clocking for the 69 bytes of a read transaction (addresses included) and
2 ms for a drive's 21.
"""

import json
import sys
import time

import numpy as np

from bridge.mock_pipuck import MockPiPuck
from bridge.pipuck import PiPuckEpuck
from seeds.antigens import Perception
from serial_roundtrip import WARM_UP, StandIn


def round_trips(loops: int) -> dict:
    mock = MockPiPuck(StandIn())
    robot = PiPuckEpuck(mock.bus, camera=mock.camera, period=0)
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
        "bench": "pipuck_roundtrip",
        "transport": "fake i2c bus (in process)",
        "loops": loops,
        "median_ms": round(float(np.median(ms)), 3),
        "p99_ms": round(float(np.percentile(ms, 99)), 3),
        "max_ms": round(float(ms.max()), 3),
        "camera_frame_ms": round(frame_ms, 3),
        "faults": robot.faults,
    }


if __name__ == "__main__":
    print(json.dumps(round_trips(int(sys.argv[1]) if len(sys.argv) > 1 else 2000)), flush=True)
