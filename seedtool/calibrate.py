"""`seedtool calibrate`: measure a real e-puck's IR against a wall and write its calibration file, for
`seedtool run --calibration FILE` and `seedtool serve --calibration FILE` (docs/serial.md)."""

from __future__ import annotations

import json
import sys
from pathlib import Path

import typer

from seeds.errors import UserError
from seeds.files import FORCE_HELP, check_output
from seedtool.robots import ROBOT_HELP

CALIBRATION_HELP = ("Calibration file of this robot (seedtool calibrate): its IR readings are mapped onto the "
                    "simulated e-puck's, so Table 1's thresholds fall at the sim's distances.")


def load_for(spec: str, path: Path | None):
    """The calibration a --robot spec is to be run with (None without one); UserError for a sim robot,
    which reads the simulated curve itself, or a bad file."""
    if path is None:
        return None
    if spec.partition(":")[0] == "sim":
        raise UserError(f"--calibration {path}: {spec} reads the simulated curve itself; calibrate real robots")
    from bridge.calibration import load

    return load(path)


def calibrated(robot, calibration):
    """The robot with its readings mapped by the calibration (the robot itself without one)."""
    if calibration is None:
        return robot
    from bridge.calibration import Calibrated

    return Calibrated(robot, calibration)


def calibrate(
    robot: str = typer.Option(..., "--robot", help=ROBOT_HELP + "; not sim."),
    out: Path = typer.Option(Path("calibration.json"), "--out", help="The calibration file to write."),
    force: bool = typer.Option(False, "--force", help=FORCE_HELP),
    as_json: bool = typer.Option(False, "--json", help="Print the calibration as JSON instead of a table."),
) -> None:
    """Place the robot with its front touching a flat wall, square to it, nothing else within 10 cm; it backs
    away in 5 mm steps on its own odometry, turning once on the spot at each (about 2 minutes), then
    fits each sensor's gain and offset against the simulated e-puck's readings in the same poses."""
    from bridge.calibration import STATION_STEP_M, STATIONS, fit, record, save
    from seedtool.robots import open_robot

    if robot.partition(":")[0] == "sim":
        raise UserError(f"--robot {robot}: the simulated e-puck needs no calibration; calibrate a real robot "
                        "(or a mock: docs/serial.md)")
    check_output(out, "--out", force)  # before the robot moves
    bot = open_robot(robot)
    print(f"seedtool calibrate: {robot}: backing away from the wall to {STATIONS * STATION_STEP_M * 100:.0f} cm, "
          f"turning on the spot every {STATION_STEP_M * 1000:.0f} mm", file=sys.stderr, flush=True)
    try:
        samples = record(bot)
    finally:
        bot.close()
    result = fit(samples, robot)
    save(result, out)
    if as_json:
        typer.echo(json.dumps({**json.loads(result.to_json()), "file": str(out), "readings": len(samples)}))
        return
    typer.echo(f"calibration of {robot} from {len(samples)} readings written to {out}")
    typer.echo("sensor   gain  offset  rms (sim units)  readings with the wall in range")
    for k in range(len(result.gains)):
        typer.echo(f"ps{k}   {result.gains[k]:6.3f}  {result.offsets[k]:6.1f}  {result.rms[k]:15.1f}  "
                   f"{result.samples[k]:d}")
