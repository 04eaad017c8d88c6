"""`seedtool run`: run the idiotypic network (or the hand-designed baseline) on a robot (docs/runtime.md)."""

from __future__ import annotations

import json
import sys
from datetime import datetime, timezone
from enum import Enum
from pathlib import Path

import numpy as np
import typer

from ais_runtime.controllers import AIS, HAND, VARIANTS, reference_seeds
from seeds import __version__
from seeds.errors import UserError
from seeds.files import write_atomic
from seeds.metrics import quality
from seedtool.robots import ROBOT_HELP


class ControllerKind(str, Enum):
    ais = AIS
    hand = HAND


Ablation = Enum("Ablation", {name.replace("-", "_"): name for name in VARIANTS}, type=str)  # ais_runtime.controllers


def _world_of(spec: str) -> str:
    """The world a --robot spec runs in, checked, for choosing its reference seeds (world1 for real robots)."""
    kind, _, target = spec.partition(":")
    if kind == "sim" and target:
        from sim.world import load_world

        return load_world(target).name
    return "world1"


def default_seeds(world: str) -> Path:
    """The shipped reference seed file for the world, else the example file (with a note on stderr)."""
    from seeds.seedfile import EXAMPLE

    reference = reference_seeds(world)
    if reference.is_file():
        return reference
    print(f"seedtool run: no reference seeds for {world} ({reference.name}); using the random example "
          f"{EXAMPLE.name}", file=sys.stderr)
    return EXAMPLE


def make_controller(kind: ControllerKind, ablation: Ablation, seeds: Path | None, config, rng, world: str):
    """(controller, seed file path or None)."""
    from ais_runtime.controllers import make_controller as make

    if kind is ControllerKind.hand or not VARIANTS[ablation.value].seeded:
        return make(kind.value, ablation.value, None, rng, config), None
    from seeds.seedfile import load

    path = seeds if seeds is not None else default_seeds(world)
    return make(kind.value, ablation.value, load(path).antibodies, rng, config), path


def _plot(robot, path: Path, trajectory: list[tuple[float, float]]) -> bool:
    world = getattr(robot, "world", None)
    if world is None or not trajectory:
        return False
    try:
        from sim.draw import draw_map
    except ImportError:
        print("seedtool run: no trajectory plot (sim.draw is not available)", file=sys.stderr)
        return False
    draw_map(world, path, np.asarray(trajectory))
    return True


def run(
    seeds: Path = typer.Option(None, "--seeds", help="Seed file (default: the shipped reference seeds for the world)."),
    robot: str = typer.Option("sim:world1", "--robot", help=ROBOT_HELP),
    controller: ControllerKind = typer.Option(ControllerKind.ais, "--controller", help="ais: the idiotypic network; "
                                              "hand: the hand-designed baseline."),
    ablation: Ablation = typer.Option(Ablation.none, "--ablation", help="none: the full network; idiotypic-off: RL only "
                                      "(select by P); frozen: concentrations fixed; mimic: RL only + the next-ranked "
                                      "antibody half the time while stalled; unseeded: random antibodies."),
    config: Path = typer.Option(None, "--config", help="TOML file overriding the network constants (docs/runtime.md)."),
    seed: int = typer.Option(0, "--seed", help="Seed of every random draw (sim noise, wander turns, unseeded antibodies)."),
    gui: bool = typer.Option(False, "--gui", help="Show the simulation."),
    as_json: bool = typer.Option(False, "--json", help="Print one JSON object instead of the summary."),
    max_time: float = typer.Option(None, "--max-time", help="Stop after this many seconds (real robots have no supervisor)."),
    out: Path = typer.Option(None, "--out", help="Folder for steps.jsonl and trajectory.png (default runs/run-<time>)."),
    zenoh_config: Path = typer.Option(None, "--zenoh-config", help="zenoh's own JSON5 config for --robot zenoh:NAME "
                                      "(default: the shipped loopback-only config; docs/zenoh.md)."),
) -> None:
    """Run a controller (idiotypic network or hand-designed) on a robot."""
    from ais_runtime.config import load_config
    from seeds.loop import run as loop_run
    from seedtool.robots import open_robot

    if seed < 0:
        raise UserError(f"--seed {seed}: must be >= 0")
    if max_time is not None and not max_time > 0:
        raise UserError(f"--max-time {max_time}: must be > 0")
    if controller is ControllerKind.hand and (ablation.value != "none" or seeds or config):
        raise UserError("--controller hand takes no --seeds, --ablation or --config")
    if not VARIANTS[ablation.value].seeded and seeds is not None:
        raise UserError(f"--ablation {ablation.value} draws random antibodies; it takes no --seeds")
    cfg = load_config(config)
    rng = np.random.default_rng(seed)
    ctl, seed_path = make_controller(controller, ablation, seeds, cfg, rng, _world_of(robot))
    out = out or Path("runs") / f"run-{datetime.now(timezone.utc):%Y%m%dT%H%M%SZ}"
    try:
        out.mkdir(parents=True, exist_ok=True)
    except OSError as err:
        raise UserError(f"--out {out}: cannot create the folder ({err.strerror or err})") from None

    introspect = getattr(ctl, "introspect", None)
    lines: list[str] = []
    trajectory: list[tuple[float, float]] = []
    last = {"t": 0.0}
    has_pose = False

    def on_step(t, sensed, speeds):
        record = {"t": round(t, 3), "antigen": int(sensed.antigen), "left": speeds[0], "right": speeds[1]}
        if introspect is not None:
            record |= introspect()
        lines.append(json.dumps(record))
        if has_pose:
            x, y, _ = bot.pose
            trajectory.append((x, y))
        last["t"] = t

    status = None
    log_path, plot_path = out / "steps.jsonl", out / "trajectory.png"
    if zenoh_config is not None and not zenoh_config.is_file():
        raise UserError(f"--zenoh-config {zenoh_config}: no such file")
    bot = open_robot(robot, seed=seed, gui=gui, zenoh_config=str(zenoh_config) if zenoh_config else None)
    try:
        has_pose = hasattr(bot, "pose")
        what = controller.value + (f" ({ablation.value})" if controller is ControllerKind.ais else "")
        print(f"seedtool run: {what} on {robot}, seed {seed}; log in {out}", file=sys.stderr, flush=True)
        status = loop_run(bot, ctl, max_time=max_time, on_step=on_step)
    finally:
        try:
            bot.close()
        finally:
            write_atomic(log_path, "\n".join(lines) + ("\n" if lines else ""))
    plotted = _plot(bot, plot_path, trajectory)

    completed = bool(status and status.completed)
    time_s = status.time_s if status else last["t"]
    collisions = status.collisions if status else None
    result = {
        "completed": completed,
        "time_s": round(float(time_s), 3),
        "collisions": collisions,
        "doors": status.doors if status else None,
        "q": quality(time_s, collisions) if completed else None,
        "stalls": status.stalls if status else None,
        "stalled_s": round(float(status.stalled_s), 3) if status else None,
        "switches": getattr(ctl, "switches", None),
        "recruitments": getattr(ctl, "recruitments", None),
        "failures": getattr(ctl, "failures", None),
        "group_resets": getattr(ctl, "group_resets", None),
        "steps": len(lines),
        "controller": controller.value,
        "ablation": ablation.value,
        "robot": robot,
        "seeds": None if seed_path is None else str(seed_path),
        "config": None if config is None else str(config),
        "seed": seed,
        "tool_version": __version__,
        "log": str(log_path),
        "plot": str(plot_path) if plotted else None,
    }
    if as_json:
        typer.echo(json.dumps(result))
        return
    verdict = "completed" if completed else ("stopped" if status is None else "NOT completed")
    typer.echo(f"{verdict} in {result['time_s']:.1f} s ({result['steps']} steps) on {robot}, {what}")
    if status is None:
        typer.echo("  no supervisor: collisions, doors and q are unknown")
    else:
        q = "-" if result["q"] is None else f"{result['q']:.1f}"
        typer.echo(f"  collisions {collisions}, doors {result['doors']}, q {q}, stalls {result['stalls']} "
                   f"({result['stalled_s']:.1f} s)")
    if result["switches"] is not None:
        typer.echo(f"  antibody switches {result['switches']}, recruitments from other groups "
                   f"{result['recruitments']}, failures {result['failures']}, group resets {result['group_resets']}")
    typer.echo(f"  log {log_path}" + (f", plot {plot_path}" if plotted else ""))
