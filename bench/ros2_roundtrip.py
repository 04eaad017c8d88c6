"""One control period through ROS 2 over rmw_zenoh beside one through seedtool's zenoh bridge, in one run.

Both robot sides run in their own processes and serve a robot that takes no time (bench/zenoh_roundtrip.py's
InstantRobot, with wheel steps for ROS 2's odom), so only the links are measured: the zenoh bridge's
`seedtool serve` key space (peer to client on loopback), and epuck_ros2's topics (`serve --ros2`: peers
around a zenoh router, as rmw_zenoh runs). This process times each period of the host loop, read() ->
the hand controller's decision -> drive() -> step(), returning once the robot side has applied the command,
stepped and sent its next reading (ROS 2: ps0..ps7, odom, scan, /tf and image_raw at --camera-width).
The two alternate in --blocks blocks, so a ratio is measured under the same load. Prints one JSON object.

    python bench/ros2_roundtrip.py [--n 2000] [--blocks 4] [--camera-width 640]
"""

from __future__ import annotations

import argparse
import json
import os
import socket
import subprocess
import sys
import time
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).parent))
from zenoh_roundtrip import WARMUP, InstantRobot  # noqa: E402

PACE_S = 1e-4  # the served "sim" ticks at once; it waits for each answer (Ros2Server.ANSWER_WAIT_S)


class OdometerRobot(InstantRobot):
    """InstantRobot with wheel steps (epuck_ros2 publishes odom; the host integrates it back) and a reset."""

    def __init__(self) -> None:
        super().__init__()
        self.steps = [0, 0]

    def read(self):
        from seeds.robot import Observation

        return Observation(self.t, super().read().prox, tuple(self.steps))

    def drive(self, left, right):
        self.speeds = (left, right)

    def step(self):
        super().step()
        self.steps = [self.steps[0] + 10, self.steps[1] + 10]

    def reset(self):
        self.t, self.steps = 0.0, [0, 0]


def _serve_ros2(router: str, width: int) -> None:
    from bridge.ros2 import Ros2Server

    robot = OdometerRobot()
    with Ros2Server(robot, "bench", pace_s=PACE_S, camera_width=width, reset=robot.reset, connect=[router],
                    listen=["tcp/127.0.0.1:0"]) as server:
        print(server.ready_line(), flush=True)
        server.done.wait()


def _free_endpoint() -> str:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return f"tcp/127.0.0.1:{s.getsockname()[1]}"


def _router(endpoint: str):
    import zenoh

    c = zenoh.Config()
    c.insert_json5("mode", '"router"')
    c.insert_json5("listen/endpoints", json.dumps([endpoint]))
    c.insert_json5("scouting/multicast/enabled", "false")
    return zenoh.open(c)


def _periods(robot, n: int) -> tuple[list[float], list[float]]:
    from ais_runtime.hand import HandController
    from seeds.antigens import Perception

    controller, perception = HandController(np.random.default_rng(0)), Perception()
    periods, looks = [], []
    for _ in range(n):
        t0 = time.perf_counter()
        obs = robot.read()
        robot.drive(*controller.act(perception.update(obs.prox, None), obs.t))
        robot.step()
        t1 = time.perf_counter()
        robot.look()
        periods.append(t1 - t0)
        looks.append(time.perf_counter() - t1)
    return periods, looks


def _summary(periods: list[float], looks: list[float]) -> dict:
    ms, look_ms = np.array(periods) * 1e3, np.array(looks) * 1e3
    return {"median_ms": round(float(np.median(ms)), 4), "p99_ms": round(float(np.percentile(ms, 99)), 4),
            "camera_median_ms": round(float(np.median(look_ms)), 4)}


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--n", type=int, default=2000, help="measured control periods of each link")
    ap.add_argument("--blocks", type=int, default=4, help="alternating blocks the periods are split into")
    ap.add_argument("--camera-width", type=int, default=640, help="the served image_raw's width (epuck_ros2_camera's)")
    ap.add_argument("--serve-ros2", nargs=2, metavar=("ROUTER", "WIDTH"), help=argparse.SUPPRESS)
    args = ap.parse_args()
    if args.serve_ros2:
        return _serve_ros2(args.serve_ros2[0], int(args.serve_ros2[1]))

    from bridge.ros2 import Ros2Robot
    from bridge.zenoh import ZenohRobot

    here = Path(__file__).parent
    router_ep, zenoh_ep = _free_endpoint(), _free_endpoint()
    router = _router(router_ep)
    sides = [subprocess.Popen([sys.executable, str(here / "zenoh_roundtrip.py"), "--serve-instant", zenoh_ep],
                              stdout=subprocess.PIPE, stderr=subprocess.DEVNULL, text=True),
             subprocess.Popen([sys.executable, __file__, "--serve-ros2", router_ep, str(args.camera_width)],
                              stdout=subprocess.PIPE, stderr=subprocess.DEVNULL, text=True)]
    results = {"zenoh": ([], []), "ros2": ([], [])}
    try:
        for side in sides:
            side.stdout.readline()
        robots = {"zenoh": ZenohRobot("bench", connect=[zenoh_ep]),
                  "ros2": Ros2Robot("bench", connect=[router_ep], listen=["tcp/127.0.0.1:0"])}
        for name, robot in robots.items():
            _periods(robot, WARMUP)
        per_block = max(1, args.n // args.blocks)
        for block in range(args.blocks):
            for name in (("zenoh", "ros2") if block % 2 == 0 else ("ros2", "zenoh")):
                periods, looks = _periods(robots[name], per_block)
                results[name][0].extend(periods)
                results[name][1].extend(looks)
        for robot in robots.values():
            robot.close()
    finally:
        for side in sides:
            side.terminate()
            side.wait(timeout=10)
        router.close()
    out = {name: _summary(*results[name]) for name in results}
    print(json.dumps({"bench": "ros2_roundtrip", "n": len(results["zenoh"][0]), "blocks": args.blocks,
                      "camera_width": args.camera_width, "robot": "instant", "cpus": os.cpu_count(), **out,
                      "ros2_over_zenoh_median": round(out["ros2"]["median_ms"] / out["zenoh"]["median_ms"], 2)}))


if __name__ == "__main__":
    main()
