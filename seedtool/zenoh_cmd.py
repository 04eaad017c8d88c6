"""`seedtool serve` and `seedtool mock zenoh`: robots on zenoh (docs/zenoh.md)."""

from __future__ import annotations

import json
import logging
import signal
import sys
from pathlib import Path

import typer

from seeds import MAX_SEED
from seeds.errors import UserError, WriteFailed
from seedtool.calibrate import CALIBRATION_HELP
from seedtool.mock_cmd import IR_GAIN, IR_OFFSET
from seedtool.robots import ENGINE

DEFAULT_NAME = "epuck"

_CLOCK_HELP = ("Sim robots only: lockstep (step when the host asks, as fast as it can), realtime (at most one "
               "step every 192 ms) or xN (N times faster than real time).")
_ENDPOINT_HELP = "a zenoh endpoint such as tcp/192.168.1.20:7447; repeat for more; replaces the config's"
_CONFIG_HELP = ("A zenoh JSON5 config file, or a shipped one: loopback or usrpwd (user/password from a credentials "
                "file; docs/zenoh.md) (default: $ZENOH_CONFIG, else loopback: tcp/127.0.0.1:7447, open to every "
                "local user).")


def _pace(clock: str) -> float:
    """--clock -> the least wall time between two steps (0 in lock step), parsed as every mock parses it."""
    from bridge.mock_link import Clock

    return Clock.parse(clock).interval_s or 0.0


def _open_served(robot_spec: str, clock: str, seed: int, gui: bool, *, calibration: Path | None, perturbation=None,
                 engine: str | None = None):
    """The robot `serve` puts on the network, checked and opened, its calibration applied: (robot, kind,
    pace_s, its engine or None). Logging goes to stderr from here on."""
    from seedtool.calibrate import calibrated, load_for
    from seedtool.robots import open_robot

    pace = _pace(clock)
    kind = robot_spec.partition(":")[0].partition(",")[0]
    if kind in ("zenoh", "ros2"):
        where = "zenoh" if kind == "zenoh" else "ROS 2"
        raise UserError(f"--robot {robot_spec}: already on {where}; serve a sim, serial, wifi or pipuck robot")
    if kind != "sim" and pace > 0:
        raise UserError(f"--clock {clock}: only a sim robot is paced; a {kind} robot keeps its own time")
    if not 0 <= seed <= MAX_SEED:
        raise UserError(f"--seed {seed}: must be 0-{MAX_SEED}")
    ir_map = load_for(robot_spec, calibration)
    logging.basicConfig(level=logging.INFO, stream=sys.stderr, format="seedtool serve: %(message)s")
    opened = open_robot(robot_spec, seed=seed, gui=gui, perturbation=perturbation, engine=engine)
    return calibrated(opened, ir_map), kind, pace, getattr(opened, "engine", None)


def _ready(server, **fields) -> None:
    """Print the served robot's first line (JSON) on stdout."""
    try:
        print(json.dumps({**json.loads(server.ready_line()), **fields}), flush=True)
    except OSError as err:  # stdout on a full disk: serving stops the motors on the way out
        raise WriteFailed.of("stdout", err) from None


def _serve(robot_spec: str, name: str, zenoh_config: Path | None, listen: list[str] | None,
           connect: list[str] | None, clock: str, seed: int, gui: bool, *, calibration: Path | None = None,
           perturbation=None, engine: str | None = None) -> None:
    from bridge.zenoh import Keys, serve

    Keys(name)  # check the name before opening the robot
    robot, kind, pace, simulated_by = _open_served(robot_spec, clock, seed, gui, calibration=calibration,
                                                   perturbation=perturbation, engine=engine)
    reset = getattr(robot, "reset", None)  # a sim: every new host gets a fresh, reproducible episode
    signal.signal(signal.SIGTERM, lambda *_: sys.exit(0))  # unwinds through serve()'s motor stop
    serve(robot, name, zenoh_config, listen=listen, connect=connect, pace_s=pace,
          info={"robot": robot_spec, "kind": kind, "clock": clock, "seed": seed,
                "engine": simulated_by}, ready=lambda server: _ready(server, robot=robot_spec, clock=clock),
          on_new_host=None if reset is None else lambda: reset(seed))


def serve(
    robot: str = typer.Option("sim:world1", "--robot", help="The robot to serve: sim:WORLD, serial:PORT, wifi:HOST[:PORT] or pipuck[:BUS][,OPTIONS] (as for run)."),
    name: str = typer.Option(DEFAULT_NAME, "--name", help="Its name on zenoh: hosts drive it as --robot zenoh:NAME."),
    zenoh_config: Path = typer.Option(None, "--zenoh-config", help=_CONFIG_HELP),
    listen: list[str] = typer.Option(None, "--listen", help=f"Listen on {_ENDPOINT_HELP}."),
    connect: list[str] = typer.Option(None, "--connect", help=f"Connect to {_ENDPOINT_HELP}."),
    clock: str = typer.Option(None, "--clock", help=_CLOCK_HELP + " Default: lockstep; realtime with --ros2."),
    seed: int = typer.Option(0, "--seed", help="Seed of a sim robot's noise."),
    gui: bool = typer.Option(False, "--gui", help="Show a sim robot's simulation."),
    calibration: Path = typer.Option(None, "--calibration", help=CALIBRATION_HELP),
    engine: str = ENGINE,
    ros2: str = typer.Option(None, "--ros2", help="Serve it to ROS 2 instead, with epuck_ros2's topics under this "
                             "namespace ('' for none) over rmw_zenoh (docs/ros2.md); --name is then unused."),
    ros_distro: str = typer.Option(None, "--ros-distro", help="--ros2: jazzy or humble (default: $ROS_DISTRO, "
                                   "else jazzy)."),
    domain_id: int = typer.Option(None, "--domain-id", help="--ros2: the ROS domain id (default: $ROS_DOMAIN_ID, "
                                  "else 0)."),
    camera_width: int = typer.Option(640, "--camera-width", help="--ros2: image_raw's width, as "
                                     "epuck_ros2_camera's width parameter (640, 320, 256, 128 or 64)."),
) -> None:
    """Put a robot on zenoh (or, with --ros2, on ROS 2). The first line of stdout is JSON once it is there;
    it stops the motors after 500 ms without a wheel command, when its host leaves, and on exit."""
    if ros2 is not None:
        from seedtool.ros2_cmd import serve_ros2

        default = "realtime" if robot.partition(":")[0] == "sim" else "lockstep"  # a real robot keeps its own
        serve_ros2(robot, ros2, zenoh_config, listen, connect, clock or default, seed, gui,
                   calibration=calibration, engine=engine, distro=ros_distro, domain=domain_id,
                   camera_width=camera_width)
        return
    _serve(robot, name, zenoh_config, listen, connect, clock or "lockstep", seed, gui, calibration=calibration,
           engine=engine)


def mock_zenoh(
    world: str = typer.Option("world1", "--world", help="World name or .toml file of the simulated e-puck."),
    name: str = typer.Option(DEFAULT_NAME, "--name", help="Its name on zenoh: hosts drive it as --robot zenoh:NAME."),
    zenoh_config: Path = typer.Option(None, "--zenoh-config", help=_CONFIG_HELP),
    listen: list[str] = typer.Option(None, "--listen", help=f"Listen on {_ENDPOINT_HELP}."),
    connect: list[str] = typer.Option(None, "--connect", help=f"Connect to {_ENDPOINT_HELP}."),
    clock: str = typer.Option("lockstep", "--clock", help=_CLOCK_HELP),
    seed: int = typer.Option(0, "--seed", help="Seed of the sim's noise."),
    gui: bool = typer.Option(False, "--gui", help="Show the simulation."),
    ir_gain: float = IR_GAIN,
    ir_offset: float = IR_OFFSET,
    engine: str = ENGINE,
) -> None:
    """A simulated e-puck served over zenoh: `seedtool serve --robot sim:WORLD`."""
    from sim.robot import Perturbation

    _serve(f"sim:{world}", name, zenoh_config, listen, connect, clock, seed, gui,
           perturbation=Perturbation(ir_gain=ir_gain, ir_offset=ir_offset), engine=engine)
