"""`--robot` specs: sim:WORLD, serial:PORT, wifi:HOST[:PORT], pipuck[:BUS][,OPTIONS], zenoh:NAME,
ros2:[NAMESPACE][,OPTIONS] -> a Robot."""

from __future__ import annotations

import typer

from seeds.errors import UserError
from seeds.robot import Robot
from sim.engines import DEFAULT_ENGINE, ENGINE_VARIABLE, ENGINES, default_engine

ROBOT_HELP = ("sim:WORLD (name or .toml file), serial:PORT (device, socket://host:port, rfc2217://...), "
              "wifi:HOST[:PORT] (an e-puck2 on WiFi), pipuck[:BUS][,camera=DEV|none][,fov=DEG] (from the Pi-puck), "
              "zenoh:NAME, or ros2:[NAMESPACE][,distro=jazzy|humble][,domain=N] (an epuck_ros2 robot over rmw_zenoh)")
# --engine, on every command that simulates
ENGINE = typer.Option(None, "--engine", help=f"Simulation engine: {', '.join(ENGINES)} (default: ${ENGINE_VARIABLE}, "
                      f"else {DEFAULT_ENGINE}; docs/sim.md).")


def engine_of(given: str | None) -> str:
    """An --engine value, checked; the default engine if none was given."""
    if given is None:
        return default_engine()
    if given not in ENGINES:
        raise UserError(f"--engine {given}: expected one of {', '.join(ENGINES)}")
    return given


def open_robot(spec: str, *, seed: int = 0, gui: bool = False, zenoh_config: str | None = None,
               perturbation=None, engine: str | None = None) -> Robot:
    """Open the robot a --robot spec names; `perturbation` (sim.robot.Perturbation) and `engine` (--engine)
    for a sim robot only (another refuses an engine)."""
    if spec == "pipuck" or spec.startswith(("pipuck:", "pipuck,")):  # the one kind whose target is optional
        if engine is not None:
            raise UserError(f"--engine {engine}: only a sim robot has a simulation engine, not --robot {spec}")
        from bridge.pipuck import PiPuckEpuck, parse_spec

        return PiPuckEpuck(**parse_spec(spec.removeprefix("pipuck")))
    if spec == "ros2" or spec.startswith("ros2:"):  # the namespace is optional too
        if engine is not None:
            raise UserError(f"--engine {engine}: only a sim robot has a simulation engine, not --robot {spec}")
        from bridge.ros2 import Ros2Robot, parse_spec

        return Ros2Robot(**parse_spec(spec.removeprefix("ros2").removeprefix(":")), config=zenoh_config)
    kind, _, target = spec.partition(":")
    if not target:
        raise UserError(f"--robot {spec!r}: expected {ROBOT_HELP}")
    if kind == "sim":
        from sim.robot import SimRobot

        return SimRobot(target, seed=seed, gui=gui, perturbation=perturbation, engine=engine_of(engine))
    if engine is not None:
        raise UserError(f"--engine {engine}: only a sim robot has a simulation engine, not --robot {spec}")
    if kind == "serial":
        from bridge.serial import SerialEpuck

        return SerialEpuck(target)
    if kind == "wifi":
        from bridge.wifi import WifiEpuck, parse_address

        return WifiEpuck(*parse_address(target))
    if kind == "zenoh":
        from bridge.zenoh import ZenohRobot

        return ZenohRobot(target, config=zenoh_config)
    raise UserError(f"--robot {spec!r}: unknown kind {kind!r}; expected {ROBOT_HELP}")
