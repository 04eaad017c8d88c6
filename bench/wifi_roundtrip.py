"""Benchmark: the e-puck2 WiFi link's round trip sensor reading -> decision -> wheel command through its
HIL mock on loopback TCP (JSON, times in ms), and one camera frame (a 38 400-byte image, cut to 15 x 3).

`python bench/wifi_roundtrip.py [loops]`. As in bench/serial_roundtrip.py, the mock runs in its own
process with a stand-in robot that costs nothing, so the figures are the link and the protocol. A
loop is read() (one packet out, the 105-byte sensor reply back) and drive() (one packet out, no reply).
"""

import json
import subprocess
import sys

from bridge.mock_wifi import MockWifi
from bridge.wifi import WifiEpuck
from serial_roundtrip import StandIn, time_steps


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
        figures = time_steps(WifiEpuck(host, int(port), period=0), loops)
    finally:
        mock.stdin.close()
        mock.wait(timeout=10)
    return {"bench": "wifi_roundtrip", "transport": "tcp://127.0.0.1", "loops": loops, **figures}


if __name__ == "__main__":
    if sys.argv[1:2] == ["--serve"]:
        serve()
        sys.exit()
    print(json.dumps(round_trips(int(sys.argv[1]) if len(sys.argv) > 1 else 2000)), flush=True)
