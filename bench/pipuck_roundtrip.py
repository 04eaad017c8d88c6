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

from bridge.mock_pipuck import MockPiPuck
from bridge.pipuck import PiPuckEpuck
from serial_roundtrip import StandIn, time_steps


def round_trips(loops: int) -> dict:
    mock = MockPiPuck(StandIn())
    figures = time_steps(PiPuckEpuck(mock.bus, camera=mock.camera, period=0), loops)
    return {"bench": "pipuck_roundtrip", "transport": "fake i2c bus (in process)", "loops": loops, **figures}


if __name__ == "__main__":
    print(json.dumps(round_trips(int(sys.argv[1]) if len(sys.argv) > 1 else 2000)), flush=True)
