"""One step stream, many sinks: everything that consumes a run's step records (DESIGN.md).

`seedtool run` feeds its sinks live, one record per control step (`seeds.loop.step_record` plus the
controller's introspection); `seedtool replay` feeds the same sinks from a run directory's log. A sink
is started with the run's header (run.json's content), given every step record in order, and closed
with the run's summary (None when there is none, as in a replay), whatever happened.

A `Stream` fans the records out. An essential sink (the run's own log) ends the run when it fails; any
other sink that fails (a film on a full disk, a plot) is dropped with one line on stderr naming what
is lost, and the run goes on (`dropped` keeps what failed: a file the disk refused still ends the
command with exit 1, after its summary).
"""

from __future__ import annotations

import json
import math
import sys
from collections.abc import Iterable
from pathlib import Path

from seeds.errors import UserError, describe
from seeds.files import LineLog, reason, write_atomic

HEADER, LOG, PLOT = "run.json", "steps.jsonl", "trajectory.png"
MAX_PLOT_POINTS = 20_000  # our choice: the trajectory plot keeps at most this many points (a World 1 run has ~3500)


class Sink:
    """A consumer of one run's step stream; every method may be left as it is."""

    what = "output"  # how a note names what a failure loses ("no video (...)")
    essential = False  # True: a failure ends the run (after the robot has stopped)

    def start(self, header: dict) -> None:
        """Before the first step."""

    def step(self, record: dict) -> None:
        """One control step's record."""

    def close(self, summary: dict | None) -> dict:
        """After the last step: the summary fields this sink adds (the paths it wrote, ...)."""
        return {}

    def discard(self) -> None:
        """The sink failed or the stream was abandoned: leave nothing half-written behind."""


class Stream:
    """Feeds a run's sinks. `note` prints one line on stderr (prefixed by the command's name)."""

    def __init__(self, sinks: Iterable[Sink], command: str = "seedtool run") -> None:
        self.sinks = list(sinks)
        self.command = command
        self.steps = 0
        self.dropped: list[BaseException] = []  # why each dropped sink failed

    def _each(self, call) -> None:
        for sink in list(self.sinks):
            try:
                call(sink)
            except BaseException as err:
                if sink.essential or not isinstance(err, Exception):  # Ctrl-C is the run's, not the sink's
                    raise
                self._drop(sink, err)

    def _drop(self, sink: Sink, err: BaseException) -> None:
        self.sinks.remove(sink)
        self.dropped.append(err)
        sink.discard()
        self.note(f"no {sink.what} ({describe(err)})")

    def note(self, text: str) -> None:
        try:
            print(f"{self.command}: {text}", file=sys.stderr)
        except OSError:
            pass

    def start(self, header: dict) -> None:
        self._each(lambda s: s.start(header))

    def step(self, record: dict) -> None:
        self._each(lambda s: s.step(record))
        self.steps += 1

    def close(self, summary: dict | None) -> dict:
        """Close every sink (an essential one's failure is raised after the others are closed); the
        summary fields they add."""
        added: dict = {}
        failure: BaseException | None = None
        for sink in list(self.sinks):
            try:
                added |= sink.close(summary)
            except KeyboardInterrupt as err:
                sink.discard()
                self.note(f"no {sink.what} (interrupted)")
                failure = failure or err
            except Exception as err:
                if sink.essential:
                    sink.discard()
                    failure = failure or err
                else:
                    self._drop(sink, err)
        if failure is not None:
            raise failure
        return added

    def discard(self) -> None:
        for sink in self.sinks:
            sink.discard()


def feed(stream: Stream, header: dict, records: Iterable[dict], summary: dict | None = None) -> dict:
    """A whole run into the stream (replay: from its log); the summary fields the sinks add."""
    try:
        stream.start(header)
        for record in records:
            stream.step(record)
    except BaseException:
        stream.discard()
        raise
    return stream.close(summary)


# --- the run directory's own log -----------------------------------------------------------------


def json_line(record: dict, step: int) -> str:
    """One strict JSON line: a non-finite number (a diverged network) ends the run with its place named."""
    try:
        return json.dumps(record, allow_nan=False) + "\n"
    except ValueError:
        bad = next((k for k, v in record.items() if _non_finite(v)), "?")
        raise UserError(f"step {step} (t {record['t']} s): {bad} is not a finite number; the run stops "
                        "(is the network config stable?)") from None


def _non_finite(v) -> bool:
    if isinstance(v, float):
        return not math.isfinite(v)
    if isinstance(v, list | tuple):
        return any(_non_finite(e) for e in v)
    return isinstance(v, dict) and any(_non_finite(e) for e in v.values())


class RunLog(Sink):
    """run.json (the header, written atomically) and steps.jsonl (a whole line per step, as it comes:
    a crash loses no finished step) in the run's folder. Essential: a full disk ends the run."""

    what = "log"
    essential = True

    def __init__(self, folder: Path) -> None:
        self.folder = folder
        self.path = folder / LOG
        try:
            self._log = LineLog(self.path)  # a new file: never over another run's log
        except OSError as err:
            raise UserError(f"--out {folder}: cannot write {LOG} ({reason(err)})") from None
        self._steps = 0

    def start(self, header: dict) -> None:
        write_atomic(self.folder / HEADER, json.dumps(header))  # WriteFailed on a full disk

    def step(self, record: dict) -> None:
        self._log.write(json_line(record, self._steps))
        self._steps += 1

    @property
    def size(self) -> int:
        """Bytes of steps.jsonl so far."""
        return self._log.size

    def close(self, summary: dict | None) -> dict:
        self._log.close()
        return {"log": str(self.path)}

    def discard(self) -> None:
        self._log.close()  # what is written stays: every line of it is whole


# --- pictures of the run --------------------------------------------------------------------------


class TrajectoryPlot(Sink):
    """trajectory.png: the world and the mission robot's path, at most MAX_PLOT_POINTS points however
    long the run (when full, every other point is dropped and only every second new one is kept)."""

    what = "trajectory plot"

    def __init__(self, path: Path, world=None) -> None:
        """world: the run's World (default: the header's)."""
        self.path, self.world = path, world
        self.points: list[tuple[float, float]] = []
        self._stride, self._seen = 1, 0

    def start(self, header: dict) -> None:
        if self.world is None and header.get("world") is not None:
            from seedtool.replay import header_world

            self.world = header_world(header, self.path.parent)

    def step(self, record: dict) -> None:
        pose = record.get("pose")
        if pose is None:
            return
        if self._seen % self._stride == 0:
            self.points.append((float(pose[0]), float(pose[1])))
            if len(self.points) >= MAX_PLOT_POINTS:
                self.points = self.points[::2]
                self._stride *= 2
        self._seen += 1

    def close(self, summary: dict | None) -> dict:
        if self.world is None or not self.points:
            return {"plot": None}
        import numpy as np

        from sim.draw import draw_map

        draw_map(self.world, self.path, np.asarray(self.points))
        return {"plot": str(self.path)}


class Film(Sink):
    """A film of the run (sim/video.py): the world from above, one frame per step at real time (every
    k-th at higher playback speeds); MP4, or an animated GIF where no codec is found."""

    what = "video"

    def __init__(self, video: Path, speed: float, run_dir: Path, essential: bool = False) -> None:
        """run_dir: the run's folder, which the film's messages name."""
        self.video, self.speed, self.run_dir, self.essential = video, speed, run_dir, essential
        self._file = None
        self.steps = self.posed = 0
        self.t = 0.0
        self.info: dict = {}

    def start(self, header: dict) -> None:
        from seedtool.replay import header_world, title
        from sim.video import Film as Frames
        from sim.video import VideoFile, playback

        world = header_world(header, self.run_dir)
        self.period = float(header["period_s"])
        self._every, self.fps = playback(self.speed, self.period)
        self._frames = Frames(world, title(header))
        self._file = VideoFile(self.video, self.fps, self._frames.size)  # WriteFailed if the disk refuses
        self._began = _clock()

    def step(self, record: dict) -> None:
        self.steps += 1
        if "pose" not in record:
            return
        draw = self.posed % self._every == 0
        self.posed += 1
        self.t = record["t"]
        frame = self._frames.frame(record, draw)
        if frame is not None:
            self._file.write(frame)

    def close(self, summary: dict | None) -> dict:
        if self._file is None:
            return {"video": None}
        if self._file.frames == 0:
            self.discard()
            log = self.run_dir / LOG
            if self.steps == 0:
                raise UserError(f"{log}: no steps to film")
            raise UserError(f"{log}: no step has a pose (a real robot's run logs none); nothing to film")
        try:
            path, frames = self._file.close()  # the film whole, or WriteFailed and no film
        finally:
            self._file = None
        seconds = _clock() - self._began
        unposed = self.steps - self.posed
        if unposed:
            print(f"seedtool: {unposed} of {self.steps} steps have no pose and are not filmed", file=sys.stderr)
        if path != self.video:
            print(f"seedtool: no MP4 codec here; wrote an animated GIF, {path}", file=sys.stderr)
        simulated = self.t + self.period
        self.info = {"video": str(path), "frames": frames, "steps": self.steps, "every": self._every,
                     "fps": round(self.fps, 4), "speed": self.speed, "duration_s": round(frames / self.fps, 3),
                     "bytes": path.stat().st_size, "encode_s": round(seconds, 3),
                     "encode_s_per_sim_min": round(60 * seconds / simulated, 3)}
        return {"video": str(path)}

    def discard(self) -> None:
        if self._file is not None:
            self._file.discard()
            self._file = None


def _clock() -> float:
    import time

    return time.perf_counter()
