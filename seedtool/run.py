"""`seedtool run`: run the idiotypic network (or the hand-designed baseline) on a robot (docs/runtime.md)."""

from __future__ import annotations

import json
import math
import sys
from datetime import datetime, timezone
from enum import Enum
from pathlib import Path

import numpy as np
import typer

from ais_runtime.controllers import AIS, HAND, ROBOT, VARIANTS, reference_seeds
from seeds import MAX_SEED, __version__
from seeds.errors import UserError, WriteFailed, describe
from seeds.files import read_bounded, reason
from seeds.metrics import quality
from seeds.robot import IR_PERIOD_S
from seedtool.calibrate import CALIBRATION_HELP, calibrated, load_for
from seedtool.replay import check_video
from seedtool.robots import ENGINE, ROBOT_HELP
from seedtool.sinks import HEADER, LOG, PLOT, Film, RunLog, Stream, TrajectoryPlot
from seedtool.view import TARGET_HELP as VIEW_HELP
from sim.supervisor import TIME_LIMIT_S

DEFAULT_SEED_WORLD = "world1"  # whose reference seeds run in a world that has none of its own
# A robot without a supervisor (serial, WiFi, Pi-puck, a served real robot) has no finish line: unless
# --max-time says otherwise its run ends at the paper's time limit (sim/supervisor.py TIME_LIMIT_S).
UNSUPERVISED_MAX_TIME_S = TIME_LIMIT_S
MAX_LOG_BYTES = 256 * 1024 * 1024  # our choice: steps.jsonl stops the run here (a 1250 s run logs 1.5-5 MB)


class ControllerKind(str, Enum):
    ais = AIS
    hand = HAND
    robot = ROBOT


Ablation = Enum("Ablation", {name.replace("-", "_"): name for name in VARIANTS}, type=str)  # ais_runtime.controllers


def _world_of(spec: str) -> str:
    """The world a --robot spec runs in, checked, for choosing its reference seeds (world1 for real robots)."""
    kind, _, target = spec.partition(":")
    if kind == "sim" and target:
        from sim.world import load_world

        return load_world(target).name
    return "world1"


def default_seeds(world: str) -> Path:
    """The shipped reference seed file for the world, else World 1's (a world no seed was evolved in, such
    as world3 or the trap), else the example file; a note on stderr when it is not the world's own."""
    from seeds.seedfile import EXAMPLE

    reference, home = reference_seeds(world), reference_seeds(DEFAULT_SEED_WORLD)
    if reference.is_file():
        return reference
    fallback = home if home.is_file() else EXAMPLE
    print(f"seedtool run: no reference seeds for {world} ({reference.name}); using {fallback.name}"
          + ("" if fallback == home else " (random behaviours)"), file=sys.stderr)
    return fallback


def make_controller(kind: ControllerKind, ablation: Ablation, seeds: Path | None, config, rng, world: str,
                    source: int = 0):
    """(controller, seed file path or None); a note on stderr when the file lacks what the ranking needs."""
    from ais_runtime.controllers import make_controller as make
    from ais_runtime.repertoire import fallback

    if kind is ControllerKind.hand or (kind is ControllerKind.ais and not VARIANTS[ablation.value].seeded):
        return make(kind.value, ablation.value, None, rng, config), None
    from seeds.seedfile import load

    path = seeds if seeds is not None else default_seeds(world)
    sf = load(path)
    note = fallback(sf.antibodies, sf.robots, config.rank) if kind is ControllerKind.ais else None
    if note:
        print(f"seedtool run: {path}: version-{sf.version} seed file, rank {config.rank}: {note}", file=sys.stderr)
    try:
        return make(kind.value, ablation.value, sf, rng, config, source), path
    except ValueError as err:
        raise UserError(str(err)) from None


def _previous_run(out: Path) -> list[Path]:
    """The files of a previous run in the folder."""
    return [out / name for name in (HEADER, LOG, PLOT) if (out / name).exists() or (out / name).is_symlink()]


def _out_folder(out: Path | None, force: bool = False) -> tuple[Path, Path | None]:
    """The run's folder, created, and the outermost folder created for it (None: it existed). An explicit
    --out that holds a previous run is refused without force (with it, that run's files are removed once
    the robot is open); the default runs/run-<time> gets a -2, -3, ... suffix when another run started in
    the same second."""
    if out is not None:
        taken = _previous_run(out)
        if taken and not force:
            raise UserError(f"--out {out}: holds a previous run ({taken[0].name}); give --force to replace it, "
                            "or choose another --out")
        candidates = [out]
    else:
        base = Path("runs") / f"run-{datetime.now(timezone.utc):%Y%m%dT%H%M%SZ}"
        candidates = [base] + [base.with_name(f"{base.name}-{k}") for k in range(2, 100)]
    for folder in candidates:
        created = next((p for p in reversed([folder, *folder.parents]) if not p.exists()), None)
        try:
            folder.mkdir(parents=True, exist_ok=out is not None)
            return folder, created
        except FileExistsError:
            if out is not None:
                raise UserError(f"--out {out}: exists and is not a folder") from None
        except OSError as err:
            raise UserError(f"--out {folder}: cannot create the folder ({reason(err)})") from None
    raise UserError(f"{candidates[0]} and {len(candidates) - 1} more like it exist already; give --out")


def _unmake(folder: Path, created: Path | None) -> None:
    """Remove the empty folders _out_folder made, when the run never started."""
    if created is None:
        return
    for p in [folder, *folder.parents]:
        try:
            p.rmdir()
        except OSError:
            return
        if p == created:
            return


def _header(bot, **fields) -> dict:
    """run.json: what the run was, and the world file as the run loaded it, so that `seedtool replay`
    draws the run's own geometry whatever becomes of the file."""
    world = getattr(bot, "world", None)
    text = None
    if world is not None:
        from sim.world import MAX_BYTES

        try:
            text = read_bounded(world.source, MAX_BYTES).decode("utf-8")
        except (UserError, UnicodeDecodeError):
            text = None  # not a file (a world sent as text): replay loads the built-in of its name
    return {"format": "seedtool.run", "version": 1, **fields, "tool_version": __version__,
            "created": datetime.now(timezone.utc).isoformat(timespec="seconds"), "period_s": IR_PERIOD_S,
            "world": None if world is None else {"name": world.name, "toml": text}}


def run(
    seeds: Path = typer.Option(None, "--seeds", help="Seed file (default: the shipped reference seeds for the world)."),
    robot: str = typer.Option("sim:world1", "--robot", help=ROBOT_HELP),
    controller: ControllerKind = typer.Option(ControllerKind.ais, "--controller", help="ais: the idiotypic network; "
                                              "hand: the hand-designed baseline; robot: one of the seed file's "
                                              "five GA robots alone (--source)."),
    source: int = typer.Option(0, "--source", min=0, help="--controller robot: which source robot of the seed "
                               "file (0-4, the GA's order: 0 is its fittest)."),
    ablation: Ablation = typer.Option(Ablation.none, "--ablation", help="none: the full network; idiotypic-off: RL only "
                                      "(select by P); frozen: concentrations fixed; mimic: RL only + the next-ranked "
                                      "antibody half the time while stalled; unseeded: random antibodies."),
    config: Path = typer.Option(None, "--config", help="TOML file overriding the network constants (docs/runtime.md)."),
    seed: int = typer.Option(0, "--seed", min=0, max=MAX_SEED, help="Seed of every random draw (sim noise, wander turns, unseeded antibodies)."),
    gui: bool = typer.Option(False, "--gui", help="Show the simulation."),
    engine: str = ENGINE,
    as_json: bool = typer.Option(False, "--json", help="Print one JSON object instead of the summary."),
    max_time: float = typer.Option(None, "--max-time", help="Stop after this many seconds (default: a sim at its "
                                   "supervisor's finish or time limit; a robot without a supervisor at "
                                   f"{UNSUPERVISED_MAX_TIME_S:g} s, the paper's time limit)."),
    out: Path = typer.Option(None, "--out", help="Folder for run.json, steps.jsonl and trajectory.png (default runs/run-<time>)."),
    zenoh_config: Path = typer.Option(None, "--zenoh-config", help="zenoh's own JSON5 config for --robot zenoh:NAME, "
                                      "or a shipped one: loopback (the default) or usrpwd (with a credentials "
                                      "file; docs/zenoh.md)."),
    calibration: Path = typer.Option(None, "--calibration", help=CALIBRATION_HELP),
    video: Path = typer.Option(None, "--video", help="Also film the run as it goes: .mp4 "
                               "(an animated GIF where no codec is found) or .gif; as `seedtool replay` makes."),
    speed: float = typer.Option(1.0, "--speed", help="--video's playback speed, times real time."),
    bag: Path = typer.Option(None, "--bag", help="Also write the run as it goes as a rosbag2 (a new .mcap file), as "
                             "`seedtool export-bag` makes (pip install '.[ros2]'; docs/ros2.md)."),
    rerun: str = typer.Option(None, "--rerun", help=VIEW_HELP),
    force: bool = typer.Option(False, "--force", help="Write over a previous run in --out and an existing "
                               "--video, --bag or --rerun FILE.rrd (replaced); without it they are refused."),
) -> None:
    """Run a controller (idiotypic network or hand-designed) on a robot."""
    from ais_runtime.config import load_config
    from seeds.loop import run as loop_run
    from seeds.loop import step_record
    from seeds.odometry import Odometer, OdometryCheck
    from seedtool.robots import open_robot
    if max_time is not None and not (math.isfinite(max_time) and max_time > 0):
        raise UserError(f"--max-time {max_time}: must be a number of seconds above 0")
    if controller is ControllerKind.hand and (ablation.value != "none" or seeds or config):
        raise UserError("--controller hand takes no --seeds, --ablation or --config")
    if controller is ControllerKind.robot and (ablation.value != "none" or config):
        raise UserError("--controller robot takes no --ablation or --config")
    if controller is not ControllerKind.robot and source:
        raise UserError("--source is for --controller robot")
    if not VARIANTS[ablation.value].seeded and seeds is not None:
        raise UserError(f"--ablation {ablation.value} draws random antibodies; it takes no --seeds")
    cfg = load_config(config)
    ir_map = load_for(robot, calibration)
    rng = np.random.default_rng(seed)
    ctl, seed_path = make_controller(controller, ablation, seeds, cfg, rng, _world_of(robot), source)
    if zenoh_config is not None and not zenoh_config.is_file():
        from bridge.zenoh import SHIPPED_CONFIGS

        if str(zenoh_config) not in SHIPPED_CONFIGS:
            raise UserError(f"--zenoh-config {zenoh_config}: no such file")
    if video is None and speed != 1.0:
        raise UserError(f"--speed {speed}: is --video's playback speed; give --video too")
    if bag is not None:
        from seedtool.export_bag import Bag, check_bag

        check_bag(bag, "--bag", force)
        bag_sink = Bag(bag)  # rosbags is there, before the robot is opened
    target = view = None
    if rerun is not None:
        from seedtool.view import check_target

        target = check_target(rerun, force=force)
    out, created = _out_folder(out, force)
    if video is not None:
        try:
            check_video(video, speed, force)  # before the robot moves; the film may go in the run's folder
        except UserError:
            _unmake(out, created)
            raise

    introspect = getattr(ctl, "introspect", None)
    odometer = Odometer()
    odometry = OdometryCheck()
    last = {"t": 0.0, "steps": 0}
    ended = {"by": None}
    status = None
    failure: BaseException | None = None
    try:
        bot = open_robot(robot, seed=seed, gui=gui, zenoh_config=str(zenoh_config) if zenoh_config else None,
                         engine=engine)
        simulated_by = getattr(bot, "engine", None)  # the simulation engine of a sim robot
        bot = calibrated(bot, ir_map)
    except BaseException:
        _unmake(out, created)  # a robot that cannot be opened leaves nothing behind
        raise
    has_pose, has_poses = hasattr(bot, "pose"), hasattr(bot, "poses")
    supervised = bot.status() is not None  # a sim, or a served sim: it ends the run itself
    limit = max_time if max_time is not None or supervised else UNSUPERVISED_MAX_TIME_S
    limit_note = " (the default without a supervisor: the paper's time limit)" if max_time is None else ""
    what = controller.value + (f" ({ablation.value})" if controller is ControllerKind.ais else
                               f" {source}" if controller is ControllerKind.robot else "")
    try:
        for previous in _previous_run(out):  # only with --force: _out_folder refused them otherwise
            previous.unlink()
        if target is not None:
            from seedtool.view import RerunView

            view = RerunView(target, getattr(bot, "world", None))
        run_log = RunLog(out)
        stream = Stream([run_log, TrajectoryPlot(out / PLOT, getattr(bot, "world", None))]
                        + ([Film(video, speed, out)] if video is not None else [])
                        + ([view] if view is not None else [])
                        + ([bag_sink] if bag is not None else []))
    except BaseException as err:
        bot.close()
        if isinstance(err, OSError) and not isinstance(err, WriteFailed):
            raise UserError(f"--out {out}: cannot replace the previous run ({reason(err)})") from None
        raise

    def on_step(t, sensed, speeds) -> bool:
        poses = (bot.poses if has_poses else (bot.pose,)) if has_pose else None
        record = step_record(t, sensed, speeds, poses, bot.status(), odometer)
        verdict = odometry.last
        if verdict is not None:  # the robot reports wheel steps: the reading's, and whether they are possible
            record["odometry"] = list(odometry.reported)
            record["odometry_implausible"] = verdict.impossible
            if verdict.impossible:  # its pose is the last known one: the impossible change is left out
                record["odometry_pose"] = [round(v, 4) for v in odometer.pose]
                if odometry.flagged == 1:
                    stream.note(f"step {last['steps']} (t {t:.1f} s): the wheels' step counters moved "
                                f"{verdict.change} steps where the commanded speeds allow at most "
                                f"({verdict.allowed[0]:.0f}, {verdict.allowed[1]:.0f}); readings like it are "
                                f"flagged (odometry_implausible in {LOG}) and not taken as motion")
        if introspect is not None:
            record |= introspect()
        stream.step(record)
        last["steps"] += 1
        last["t"] = t
        if run_log.size >= MAX_LOG_BYTES:
            ended["by"] = "log_bound"
            return True
        return False

    try:
        print(f"seedtool run: {what} on {robot}, seed {seed}; log in {out}", file=sys.stderr, flush=True)
        stream.start(_header(bot, robot=robot, controller=controller.value, ablation=ablation.value, seed=seed,
                             seeds=None if seed_path is None else str(seed_path),
                             config=None if config is None else str(config)))
        status = loop_run(bot, ctl, max_time=limit, on_step=on_step, odometry=odometry)
        if ended["by"] is None:
            ended["by"] = "supervisor" if status is not None and status.done else "max_time"
    except BaseException as err:  # Ctrl-C, SIGTERM, a lost link, a full disk: the summary still follows
        failure = err
    finally:
        _stop(bot)  # the motors first: nothing before it can fail
    if failure is not None:
        ended["by"] = "interrupted" if isinstance(failure, KeyboardInterrupt) else "error"
        try:
            status = bot.status()  # the supervisor's view so far, where there is one (no I/O)
        except Exception:
            status = None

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
        "steps": last["steps"],
        "ended_by": ended["by"],
        "max_time_s": limit,
        "odometry_implausible": odometry.flagged if odometry.last is not None else None,
        "interrupted": isinstance(failure, KeyboardInterrupt),
        "error": None if failure is None or isinstance(failure, KeyboardInterrupt) else describe(failure),
        "controller": controller.value,
        "ablation": ablation.value,
        "source": source if controller is ControllerKind.robot else None,
        "robot": robot,
        "engine": simulated_by,
        "seeds": None if seed_path is None else str(seed_path),
        "config": None if config is None else str(config),
        "calibration": None if calibration is None else str(calibration),
        "seed": seed,
        "tool_version": __version__,
        "log": str(out / LOG),
        "plot": None,
        "video": None,
        "bag": None,
        "rerun": None,
    }
    try:
        result |= stream.close(result)  # the film and the plot are finished here, the robot stopped
    except BaseException as err:
        failure = failure or err
    try:
        _summary(result, status, what, as_json, limit_note)
    except OSError as err:  # stdout on a full disk
        failure = failure or WriteFailed.of("stdout", err)
    # a file the disk refused (a film, the plot) was dropped with a note and the run went on; it ends
    # the command with exit 1, after the summary
    failure = failure or next((err for err in stream.dropped if isinstance(err, WriteFailed)), None)
    if view is not None:
        from seedtool.view import release

        release(view.viewer, hold=not isinstance(failure, KeyboardInterrupt))  # a served web viewer stays up
    if failure is not None:
        raise failure


def _stop(bot) -> None:
    """Close the robot (its motors stopped), whatever else goes wrong; a failure is a note."""
    try:
        bot.close()
    except Exception as err:
        try:
            print(f"seedtool run: closing the robot: {describe(err)}", file=sys.stderr)
        except OSError:
            pass


def _summary(result: dict, status, what: str, as_json: bool, limit_note: str = "") -> None:
    if as_json:
        typer.echo(json.dumps(result))
        return
    verdict = "completed" if result["completed"] else ("stopped" if status is None else "NOT completed")
    if result["interrupted"]:
        verdict = "interrupted"
    elif result["error"]:
        verdict = "failed"
    typer.echo(f"{verdict} after {result['time_s']:.1f} s ({result['steps']} steps) on {result['robot']}, {what}"
               if verdict in ("interrupted", "failed") else
               f"{verdict} in {result['time_s']:.1f} s ({result['steps']} steps) on {result['robot']}, {what}")
    if result["error"]:
        typer.echo(f"  error: {result['error']}")
    if status is None:
        typer.echo("  no supervisor: collisions, doors and q are unknown")
    else:
        q = "-" if result["q"] is None else f"{result['q']:.1f}"
        typer.echo(f"  collisions {result['collisions']}, doors {result['doors']}, q {q}, stalls {result['stalls']} "
                   f"({result['stalled_s']:.1f} s)")
    if result["ended_by"] == "max_time":
        typer.echo(f"  stopped at --max-time {result['max_time_s']:g} s{limit_note}")
    elif result["ended_by"] == "log_bound":
        typer.echo(f"  stopped: {LOG} reached its bound of {MAX_LOG_BYTES // 2**20} MiB")
    if result["odometry_implausible"]:
        typer.echo(f"  odometry: {result['odometry_implausible']} of {result['steps']} readings impossible for "
                   "the commanded speeds (flagged, not taken as motion)")
    if result["switches"] is not None:
        typer.echo(f"  antibody switches {result['switches']}, recruitments from other groups "
                   f"{result['recruitments']}, failures {result['failures']}, group resets {result['group_resets']}")
    typer.echo(f"  log {result['log']}" + (f", plot {result['plot']}" if result["plot"] else "")
               + (f", video {result['video']}" if result["video"] else "")
               + (f", bag {result['bag']}" if result["bag"] else ""))
