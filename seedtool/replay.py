"""`seedtool replay`: a run's directory (run.json and steps.jsonl) into the sinks `seedtool run` feeds
live (seedtool/sinks.py), with no re-simulation: a film (docs/video.md). Also the run directory's reader."""

from __future__ import annotations

import json
import math
import os
import stat
import time
from collections.abc import Iterator
from pathlib import Path

import typer

from seeds.errors import UserError
from seeds.files import FORCE_HELP, FileRefused, check_output, load_json, parse_json, reason, show, shown_path
from seeds.vision import CAMERA_HEIGHT, CAMERA_WIDTH

from seedtool.sinks import HEADER, LOG, Film, Stream, feed

MAX_HEADER_BYTES = 512 * 1024  # run.json holds the world file (at most 256 KiB, sim/world.py MAX_BYTES) and a few fields
MAX_LINE_BYTES = 64 * 1024  # a step record is about 500 bytes
CAMERA_BYTES = CAMERA_HEIGHT * CAMERA_WIDTH * 3  # a step's camera frame, RGB
MAX_SPEED = 1000.0  # our choice: --speed up to 1000x real time (a 1250 s run in 1.25 s) ...
MIN_SPEED = 0.01  # ... and down to a hundredth of it (a 192 ms step lasts 19.2 s)
VIDEO_SUFFIXES = (".mp4", ".gif")
MAX_POSE_M = 10_000.0  # our choice: a logged x or y farther out is damage (worlds lie within 50 m, sim/world.py)


def check_video(video: Path, speed: float, force: bool = False) -> None:
    """--video and --speed, checked before any work starts (seeds.files.check_output: the rule for an
    existing file, and a place that cannot take one)."""
    if video.suffix.lower() not in VIDEO_SUFFIXES:
        raise UserError(f"--video {shown_path(video)}: the name must end in {' or '.join(VIDEO_SUFFIXES)}")
    if not (math.isfinite(speed) and MIN_SPEED <= speed <= MAX_SPEED):
        raise UserError(f"--speed {speed}: must be from {MIN_SPEED:g} to {MAX_SPEED:g} (times real time)")
    check_output(video, "--video", force)


def read_header(run_dir: Path) -> dict:
    path = run_dir / HEADER
    if not path.exists():
        raise UserError(f"{run_dir}: no {HEADER} (not a run directory, or one older than run headers)")
    header = load_json(path, MAX_HEADER_BYTES)
    if not isinstance(header, dict) or header.get("format") != "seedtool.run":
        shown = show(header.get("format") if isinstance(header, dict) else header)
        raise UserError(f"{path}: not a seedtool run header (format {shown})")
    period = header.get("period_s")
    if isinstance(period, bool) or not isinstance(period, int | float) or not 0 < period <= 10:
        raise UserError(f"{path}: period_s: {show(period)} is not a control period in seconds")
    return header


def header_world(header: dict, run_dir: Path):
    """The run's own world: the world file's text as the run recorded it, else the built-in of that name."""
    from sim.world import load_world, world_from_text

    world = header.get("world")
    if world is None:
        raise UserError(f"{run_dir / HEADER}: the run has no world (a real robot's run); there is nothing to draw")
    if not isinstance(world, dict) or not isinstance(world.get("name"), str):
        raise UserError(f"{run_dir / HEADER}: world: {show(world)} is not {{name, toml}}")
    if isinstance(world.get("toml"), str):
        return world_from_text(world["toml"], f"{run_dir / HEADER} world")
    return load_world(world["name"])


def _number(v) -> bool:
    return not isinstance(v, bool) and isinstance(v, int | float) and math.isfinite(v)


def _integer(v, lo: int = 0, hi: int = 1 << 31) -> bool:
    return not isinstance(v, bool) and isinstance(v, int) and lo <= v <= hi


def _pose(v) -> bool:
    return isinstance(v, list) and len(v) == 3 and all(map(_number, v)) and max(abs(v[0]), abs(v[1])) <= MAX_POSE_M


def _numbers(v) -> bool:
    return isinstance(v, list) and all(map(_number, v))


def _hex(v: str) -> bool:
    try:
        bytes.fromhex(v)
    except ValueError:
        return False
    return True


# What replay reads of a step record: (key, required, check, what it must be)
_FIELDS = (
    ("t", True, _number, "a time in seconds"),
    ("antigen", True, lambda v: _integer(v, 0, 7), "an antigen code 0-7"),
    ("left", True, _number, "a wheel speed"),
    ("right", True, _number, "a wheel speed"),
    ("pose", False, _pose, f"[x, y, heading], x and y within {MAX_POSE_M:g} m"),
    ("prox", False, lambda v: isinstance(v, list) and len(v) == 8 and all(map(_number, v)), "8 IR values"),
    ("marker", False, lambda v: v is None or (isinstance(v, list) and len(v) == 2 and all(map(_number, v))),
     "null or [x, size]"),
    ("dummies", False, lambda v: isinstance(v, list) and len(v) <= 5 and all(map(_pose, v)), "a list of poses"),
    ("doors", False, _integer, "a count"),
    ("collisions", False, _integer, "a count"),
    ("stalls", False, _integer, "a count"),
    ("stalled_s", False, lambda v: _number(v) and v >= 0, "seconds"),
    ("camera", False, lambda v: v is None or (isinstance(v, str) and len(v) == 2 * CAMERA_BYTES and _hex(v)),
     f"null or {CAMERA_BYTES} bytes in hex"),
    ("chosen", False, lambda v: isinstance(v, list) and len(v) == 2 and all(_integer(e, 0, 7) for e in v),
     "[antigen, k]"),
    ("behaviour", False, lambda v: isinstance(v, str) and len(v) <= 200, "a behaviour"),
    ("candidates", False, lambda v: isinstance(v, list) and len(v) <= 40 and all(_integer(e, 0, 39) for e in v),
     "antibody indices"),
    ("concentration", False, _numbers, "a list of numbers"),
    ("activation", False, _numbers, "a list of numbers"),
    ("stimulation", False, _numbers, "a list of numbers"),
    ("cycle", False, lambda v: _number(v) and 0 <= v <= 1, "a share 0-1"),
    ("reward", False, lambda v: v is None or _integer(v, -1000, 1000), "null or a score"),
    ("event", False, lambda v: v is None or (isinstance(v, str) and len(v) <= 200), "null or a note"),
)
_NETWORK = ("chosen", "behaviour", "candidates", "concentration", "activation")


def _checked(record, where: str) -> dict:
    if not isinstance(record, dict):
        raise UserError(f"{where}: {show(record)} is not a step record")
    for key, required, check, what in _FIELDS:
        if key not in record:
            if required:
                raise UserError(f"{where}: {key}: missing")
        elif not check(record[key]):
            raise UserError(f"{where}: {key}: {show(record[key])} is not {what}")
    if any(k in record for k in _NETWORK):
        missing = [k for k in _NETWORK if k not in record]
        if missing:
            raise UserError(f"{where}: {missing[0]}: missing (the network's records have all of {', '.join(_NETWORK)})")
        if not len(record["candidates"]) == len(record["concentration"]) == len(record["activation"]) \
                == len(record.get("stimulation", record["candidates"])):
            raise UserError(f"{where}: candidates, concentration, activation and stimulation differ in length")
    return record


def read_log(path: Path) -> Iterator[dict]:
    """The step records of a steps.jsonl, each checked; a last line cut short (a killed run) is left out."""
    try:
        st = os.stat(path)
    except OSError as err:
        raise UserError(f"{path}: cannot read ({reason(err)})") from None
    if not stat.S_ISREG(st.st_mode):
        raise UserError(f"{path}: not a regular file")
    with open(path, "rb") as f:
        for n, line in enumerate(f, 1):
            where = f"{path} line {n}"
            if len(line) > MAX_LINE_BYTES:
                raise UserError(f"{where}: above the limit of {MAX_LINE_BYTES} bytes")
            try:
                record = parse_json(line, where)
            except FileRefused:
                if not line.endswith(b"\n") and not f.read(1):
                    return  # the line the run was writing when it was killed
                raise
            yield _checked(record, where)


def title(header: dict) -> str:
    """A film's title line: the world, the controller, the seed and the robot of the run."""
    what = str(header.get("controller", "?"))
    if header.get("controller") == "ais":
        what += f" ({header.get('ablation', '?')})"
    world = (header.get("world") or {}).get("name", "?")
    return f"{world} | {what} | seed {header.get('seed', '?')} | {header.get('robot', '?')}"[:120]


def film(run_dir: Path, video: Path, speed: float) -> dict:
    """Film the run in run_dir to `video` at `speed` times real time: what was written, as a dict."""
    header = read_header(run_dir)
    camera = Film(video, speed, run_dir, essential=True)
    feed(Stream([camera], "seedtool replay"), header, read_log(run_dir / LOG))
    return camera.info


def replay(
    run_dir: Path = typer.Argument(..., help="A run directory written by seedtool run (run.json, steps.jsonl)."),
    video: Path = typer.Option(None, "--video", help="The video to write: .mp4 (OpenCV's VideoWriter; an animated "
                               "GIF where no codec is found) or .gif (default: RUN_DIR/run.mp4, unless --rerun)."),
    speed: float = typer.Option(1.0, "--speed", help="Playback speed, times real time (e.g. 10)."),
    rerun: str = typer.Option(None, "--rerun", help="Show the run in Rerun instead (or as well, with --video): "
                              "FILE.rrd, spawn or serve, as `seedtool run --rerun` made it (docs/view.md)."),
    force: bool = typer.Option(False, "--force", help=FORCE_HELP),
    as_json: bool = typer.Option(False, "--json", help="Print one JSON object instead of the summary."),
) -> None:
    """Film a run from its log, with no re-simulation: the world from above, the robot, its IR and camera,
    and the controller's choices; or show it in Rerun."""
    if not run_dir.is_dir():
        raise UserError(f"{run_dir}: not a folder")
    view = None
    if rerun is not None:
        from seedtool.view import RerunView, check_target

        view = RerunView(check_target(rerun, force=force), run_dir=run_dir, essential=True)
        if speed != 1.0 and video is None:
            raise UserError(f"--speed {speed}: is --video's playback speed; give --video too")
    if video is None and view is None:
        video = run_dir / "run.mp4"
    camera = None
    if video is not None:
        check_video(video, speed, force)
        camera = Film(video, speed, run_dir, essential=True)
    header = read_header(run_dir)
    began = time.perf_counter()
    feed(Stream([s for s in (camera, view) if s is not None], "seedtool replay"), header, read_log(run_dir / LOG))
    info = {} if camera is None else dict(camera.info)
    if view is not None:
        info |= {"rerun": view.shown, "steps": view.steps, "seconds": round(time.perf_counter() - began, 3)}
    if as_json:
        typer.echo(json.dumps(info))
    else:
        if camera is not None:
            typer.echo(f"{info['video']}: {info['frames']} frames ({info['duration_s']:.1f} s at {info['fps']:g} fps, "
                       f"{info['speed']:g}x real time) of {info['steps']} steps, {info['bytes'] / 1e6:.2f} MB, "
                       f"encoded in {info['encode_s']:.1f} s ({info['encode_s_per_sim_min']:.2f} s per simulated "
                       "minute)")
        if view is not None:
            typer.echo(f"{view.shown}: {view.steps} steps in Rerun, sent in {info['seconds']:.1f} s")
    if view is not None:
        from seedtool.view import release

        release(view.viewer)
