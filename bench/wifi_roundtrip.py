"""Benchmark: the e-puck2 WiFi link's round trip sensor reading -> decision -> wheel command through its
HIL mock on loopback TCP (JSON, times in ms), and one camera frame (a 38 400-byte image, cut to 15 x 3).

`python bench/wifi_roundtrip.py [loops]`. As in bench/serial_roundtrip.py, the mock runs in its own
process with a stand-in robot that costs nothing, so the figures are the link and the protocol. A
loop is read() (one packet out, the 105-byte sensor reply back) and drive() (one packet out, no reply).
"""

import json
import subprocess
import sys
import time

import numpy as np

from bridge.mock_wifi import MockWifi
from bridge.wifi import WifiEpuck
from seeds.antigens import Perception
from serial_roundtrip import WARM_UP, StandIn


def serve() -> None:
    """The mock's process: print the address, serve until stdin closes."""
    with MockWifi(StandIn(), clock="lockstep") as mock:
        print(mock.url, flush=True)
        sys.stdin.read()


def round_trips(loops: int) -> dict:
    mock = subprocess.Popen([sys.executable, __file__, "--serve"], stdin=subprocess.PIPE, stdout=subprocess.PIPE,
                            text=True)
    try:
        host, port = mock.stdout.readline().strip().rsplit(":", 1)
        robot = WifiEpuck(host, int(port), period=0)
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
    finally:
        mock.stdin.close()
        mock.wait(timeout=10)
    ms = np.array(times) * 1000.0
    return {
        "bench": "wifi_roundtrip",
        "transport": "tcp://127.0.0.1",
        "loops": loops,
        "median_ms": round(float(np.median(ms)), 3),
        "p99_ms": round(float(np.percentile(ms, 99)), 3),
        "max_ms": round(float(ms.max()), 3),
        "camera_frame_ms": round(frame_ms, 3),
        "faults": robot.faults,
    }


if __name__ == "__main__":
    if sys.argv[1:2] == ["--serve"]:
        serve()
        sys.exit()
    print(json.dumps(round_trips(int(sys.argv[1]) if len(sys.argv) > 1 else 2000)), flush=True)
