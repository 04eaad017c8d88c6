"""`seedtool serve --ros2 NAMESPACE`: a robot behind epuck_ros2's topics over rmw_zenoh (docs/ros2.md)."""

from __future__ import annotations

import signal
import sys
from pathlib import Path

from seeds.errors import UserError


def serve_ros2(robot_spec: str, namespace: str, zenoh_config: Path | None, listen: list[str] | None,
               connect: list[str] | None, clock: str, seed: int, gui: bool, *, calibration: Path | None,
               engine: str | None, distro: str | None, domain: int | None, camera_width: int) -> None:
    """Serve the robot until Ctrl-C, SIGTERM or its failure; the motors end stopped and the robot closed."""
    from bridge.ros2 import Ros2Server, distro_of, domain_of, namespace_of
    from bridge.zenoh import until_done
    from seedtool.zenoh_cmd import _open_served, _ready

    namespace, ros_distro, domain = namespace_of(namespace), distro_of(distro), domain_of(domain)
    if robot_spec.partition(":")[0] == "sim" and clock == "lockstep":
        raise UserError("--clock lockstep: ROS 2 has no step request; a sim served with --ros2 runs on "
                        "--clock realtime or xN")
    robot, kind, pace, _ = _open_served(robot_spec, clock, seed, gui, calibration=calibration, engine=engine)
    reset = getattr(robot, "reset", None)  # a sim: every new host gets a fresh, reproducible episode
    signal.signal(signal.SIGTERM, lambda *_: sys.exit(0))  # unwinds through the motor stop in until_done
    until_done(lambda: Ros2Server(robot, namespace, zenoh_config, distro=ros_distro, domain=domain, pace_s=pace,
                                  camera_width=camera_width, listen=listen, connect=connect,
                                  reset=None if reset is None else lambda: reset(seed)),
               robot, f"/{namespace}", lambda server: _ready(server, robot=robot_spec, clock=clock))
