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


class Watched:
    """The served robot with every step it makes turned into a step record (seeds.loop.step_record), on the
    robot's side of the link: the reading the host asked for, the frame it was sent (the marker found in it
    by the rule the host applies), the wheel speeds it was sent, and a served sim's poses and status; the
    antigen classified from them as the host's control loop classifies it (Table 1). Anything else is the
    robot's own (pose, status, reset, ...)."""

    def __init__(self, robot, on_step) -> None:
        from seeds.antigens import Perception
        from seeds.odometry import Odometer

        self._robot, self._on_step = robot, on_step
        self._perception, self._odometer = Perception(), Odometer()
        self._obs, self._frame, self._speeds = None, (False, None), (0.0, 0.0)

    def __getattr__(self, name):
        return getattr(self._robot, name)

    def read(self):
        self._obs, self._frame = self._robot.read(), (False, None)
        return self._obs

    def look(self):
        from seeds.loop import seen

        frame = self._robot.look()
        self._frame = seen(frame)
        return frame

    def drive(self, left: float, right: float) -> None:
        self._robot.drive(left, right)
        self._speeds = (float(left), float(right))

    def step(self) -> None:
        if self._obs is not None:  # as the host's loop logs a step: after its wheels are set, before stepping
            from seeds.loop import step_record

            obs, (marker, camera) = self._obs, self._frame
            sensed = self._perception.update(obs.prox, marker, obs.odometry, camera)
            robot = self._robot
            poses = getattr(robot, "poses", None) or ([robot.pose] if hasattr(robot, "pose") else None)
            self._on_step(step_record(obs.t, sensed, self._speeds, poses, robot.status(), self._odometer))
        self._robot.step()


def _episode_target(target, k: int):
    """Episode k's target: a viewer's, or FILE.rrd for the first episode and FILE-k.rrd for later ones."""
    from seedtool.view import Target

    if target.kind != "file" or k == 1:
        return target
    return Target("file", target.path.with_name(f"{target.path.stem}-{k}{target.path.suffix}"))


def _served_header(robot, spec: str, name: str, seed: int) -> dict:
    """A served robot's recording header: a run's header (seedtool/run.py) of the robot as served."""
    from seedtool.run import _header

    return _header(robot, robot=spec, controller=None, served_as=name, seed=seed)


def _serve(robot_spec: str, name: str, zenoh_config: Path | None, listen: list[str] | None,
           connect: list[str] | None, clock: str, seed: int, gui: bool, *, calibration: Path | None = None,
           perturbation=None, engine: str | None = None, rerun: str | None = None) -> None:
    from bridge.zenoh import Keys, serve
    from seedtool.calibrate import calibrated, load_for
    from seedtool.robots import open_robot

    Keys(name)  # check the name before opening the robot
    pace = _pace(clock)
    kind = robot_spec.partition(":")[0].partition(",")[0]
    if kind == "zenoh":
        raise UserError(f"--robot {robot_spec}: already on zenoh; serve a sim, serial, wifi or pipuck robot")
    if kind != "sim" and pace > 0:
        raise UserError(f"--clock {clock}: only a sim robot is paced; a {kind} robot keeps its own time")
    if not 0 <= seed <= MAX_SEED:
        raise UserError(f"--seed {seed}: must be 0-{MAX_SEED}")
    ir_map = load_for(robot_spec, calibration)
    target = None
    if rerun is not None:
        from seedtool.view import check_target

        target = check_target(rerun)
    logging.basicConfig(level=logging.INFO, stream=sys.stderr, format="seedtool serve: %(message)s")
    opened = open_robot(robot_spec, seed=seed, gui=gui, perturbation=perturbation, engine=engine)
    simulated_by = getattr(opened, "engine", None)  # the simulation engine of a sim robot
    robot = calibrated(opened, ir_map)
    views = []  # one recording per episode: a new host of a sim starts a fresh one
    if target is not None:
        from seedtool.sinks import Stream
        from seedtool.view import RerunView

        episodes = [0]

        def record(step: dict) -> None:
            if not views:
                episodes[0] += 1
                views.append(Stream([RerunView(_episode_target(target, episodes[0]), getattr(opened, "world", None),
                                               viewer=viewer)], "seedtool serve"))
                views[-1].start(_served_header(opened, robot_spec, name, seed))
            views[-1].step(step)

        def new_episode() -> None:
            if views:
                views.pop().close(None)

        from seedtool.view import start_viewer

        viewer = start_viewer(target)
        robot = Watched(robot, record)

    def ready(server) -> None:
        try:
            print(json.dumps({**json.loads(server.ready_line()), "robot": robot_spec, "clock": clock}), flush=True)
        except OSError as err:  # stdout on a full disk: serve() stops the motors on the way out
            raise WriteFailed.of("stdout", err) from None

    reset = getattr(robot, "reset", None)  # a sim: every new host gets a fresh, reproducible episode
    signal.signal(signal.SIGTERM, lambda *_: sys.exit(0))  # unwinds through serve()'s motor stop

    def on_new_host() -> None:
        if target is not None:
            new_episode()
        reset(seed)

    try:
        serve(robot, name, zenoh_config, listen=listen, connect=connect, pace_s=pace,
              info={"robot": robot_spec, "kind": kind, "clock": clock, "seed": seed,
                    "engine": simulated_by}, ready=ready,
              on_new_host=None if reset is None else on_new_host)
    finally:
        if target is not None:
            from seedtool.view import release

            new_episode()
            release(viewer, hold=False)


def serve(
    robot: str = typer.Option("sim:world1", "--robot", help="The robot to serve: sim:WORLD, serial:PORT, wifi:HOST[:PORT] or pipuck[:BUS][,OPTIONS] (as for run)."),
    name: str = typer.Option(DEFAULT_NAME, "--name", help="Its name on zenoh: hosts drive it as --robot zenoh:NAME."),
    zenoh_config: Path = typer.Option(None, "--zenoh-config", help=_CONFIG_HELP),
    listen: list[str] = typer.Option(None, "--listen", help=f"Listen on {_ENDPOINT_HELP}."),
    connect: list[str] = typer.Option(None, "--connect", help=f"Connect to {_ENDPOINT_HELP}."),
    clock: str = typer.Option("lockstep", "--clock", help=_CLOCK_HELP),
    seed: int = typer.Option(0, "--seed", help="Seed of a sim robot's noise."),
    gui: bool = typer.Option(False, "--gui", help="Show a sim robot's simulation."),
    calibration: Path = typer.Option(None, "--calibration", help=CALIBRATION_HELP),
    engine: str = ENGINE,
    rerun: str = typer.Option(None, "--rerun", help="Also show what the robot senses and is sent in Rerun: spawn, "
                              "serve or FILE.rrd (a recording per episode; docs/view.md; the view extra)."),
) -> None:
    """Put a robot on zenoh. The first line of stdout is JSON (name, key, endpoints) once it is there;
    it stops the motors after 500 ms without a wheel command, when its host leaves, and on exit."""
    _serve(robot, name, zenoh_config, listen, connect, clock, seed, gui, calibration=calibration, engine=engine,
           rerun=rerun)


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
