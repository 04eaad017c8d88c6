"""Runs, served robots and GA runs in the Rerun viewer (docs/view.md): a Rerun recording built from a run's
header and its step records (`seeds.loop.step_record`, the lines of steps.jsonl), sent to a viewer that
seedtool starts (`spawn`: the native viewer; `serve`: the web viewer on loopback) or written to a .rrd file.

Everything is logged on the robot's own clock (the `sim_time` timeline, seconds, and `step`, the control
step's index), from the record alone, so `seedtool replay RUN_DIR --rerun` makes the recording that
`seedtool run --rerun` made of that run. Records are sent in columns, a batch at a time (what that
costs, measured by bench/view.py: docs/view.md, *Logging cost*).

Rerun's anonymous usage reporting is off in every viewer seedtool starts: the viewer runs with
XDG_CONFIG_HOME at a configuration of seedtool's own (under $XDG_CACHE_HOME/seedtool), in which
Rerun's documented switch, `rerun analytics disable`, has been set; the user's own configuration is
neither read nor changed.
"""

from __future__ import annotations

import functools
import gc
import json
import math
import os
import socket
import subprocess
import sys
import tempfile
import time
import urllib.parse
import uuid
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from seeds.antigens import ANTIGEN_NAMES, N_ANTIGENS
from seeds.errors import UserError
from seeds.files import check_output, reason
from seeds.seedfile import ANTIBODIES_PER_ANTIGEN
from seeds.vision import CAMERA_HEIGHT, CAMERA_WIDTH
from seedtool.sinks import Sink

SDK_VERSION = "0.47"  # the rerun-sdk minor version this module is written for (the [view] extra pins it)
INSTALL = "pip install 'seedtool[view]'"
APPLICATION = "seedtool"
TARGET_HELP = ("Also show the run in Rerun: spawn (the native viewer), serve (the web viewer on this machine) or "
               "FILE.rrd (a recording to open later); needs the view extra (pip install 'seedtool[view]').")
FLUSH_ROWS = 4096  # our choice: steps sent in one batch at most ...
FLUSH_S = 1.0  # ... and at least this often (wall seconds), so that a live viewer follows the run; a batch
# costs about 0.5 ms per entity in the SDK however few its rows, so a fast simulation wants few batches
RECENT_S = 60.0  # our choice: the time-series views show the minute before the time cursor
VIEWER_START_S = 20.0  # how long a viewer seedtool starts gets to listen
TRAIL_RADIUS_M = 0.006
LINE_M = 0.004  # walls, doors and rays, drawn this thick (metres)
_ANTIGEN_NAMES = [ANTIGEN_NAMES[a] for a in sorted(ANTIGEN_NAMES)]  # by code (Table 1)
RECORDING_NAMESPACE = uuid.UUID("6f1b3c2e-8a51-4c7e-9d0b-5e2f7a9c1d34")  # our choice: recording ids from headers

# Colours, RGB, as the films draw them (sim/video.py)
ROBOT, DUMMY, TRAIL, ODOMETRY = (220, 30, 30), (95, 95, 95), (0, 150, 170), (235, 150, 0)
FINISH, OPEN_DOOR, FOV, START = (40, 160, 60), (170, 170, 165), (150, 170, 230), (120, 120, 120)


def _sdk():
    """The rerun module, or one line saying what to install."""
    try:
        import rerun
    except ImportError:
        raise UserError(f"--rerun needs the Rerun SDK, which is not installed: {INSTALL}") from None
    if not rerun.__version__.startswith(SDK_VERSION + "."):
        raise UserError(f"--rerun: rerun-sdk {rerun.__version__} is installed; seedtool's view is written for "
                        f"{SDK_VERSION}.x ({INSTALL})")
    return rerun


@dataclass(frozen=True)
class Target:
    """Where a recording goes: a viewer seedtool starts (`spawn`, `serve`) or a .rrd file."""

    kind: str  # "spawn", "serve" or "file"
    path: Path | None = None


def check_target(text: str, option: str = "--rerun", force: bool = False) -> Target:
    """--rerun's value, checked before any work starts (the SDK too); a FILE.rrd as every output file is
    (seeds.files.check_output: an existing one only with force)."""
    if text in ("spawn", "serve"):
        target = Target(text)
    else:
        path = Path(text)
        if path.suffix.lower() != ".rrd":
            raise UserError(f"{option} {text}: expected spawn, serve or a FILE.rrd")
        check_output(path, option, force)
        target = Target("file", path)
    _sdk()
    return target


# --- viewers seedtool starts ----------------------------------------------------------------------------


def _cli() -> str:
    """The rerun executable that came with the SDK."""
    import rerun_cli

    return str(Path(rerun_cli.__file__).parent / ("rerun.exe" if sys.platform.startswith("win") else "rerun"))


def private_config() -> Path:
    """seedtool's own XDG_CONFIG_HOME for the viewers it starts, with Rerun's analytics disabled in it (by
    Rerun's own `rerun analytics disable`, run there once)."""
    base = Path(os.environ.get("XDG_CACHE_HOME") or Path.home() / ".cache") / "seedtool" / "rerun-config"
    config = base / "rerun" / "analytics.json"
    if not _disabled(config):
        try:
            base.mkdir(parents=True, exist_ok=True)
            # CI set: the command itself queues no usage event (Rerun's analytics pipeline is off on CI);
            # XDG_DATA_HOME too: the analytics data folder it names is made there, not in the user's
            subprocess.run([_cli(), "analytics", "disable"], env=_env(base) | {"CI": "1", "XDG_DATA_HOME": str(base)},
                           stdin=subprocess.DEVNULL,
                           stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL, timeout=VIEWER_START_S, check=False)
        except (OSError, subprocess.SubprocessError) as err:
            why = reason(err) if isinstance(err, OSError) else str(err)
            raise UserError(f"--rerun: cannot turn Rerun's usage reporting off in {base} ({why}); "
                            "no viewer started") from None
        if not _disabled(config):
            raise UserError(f"--rerun: Rerun's usage reporting did not turn off in {config}; no viewer started")
    return base


def _disabled(config: Path) -> bool:
    try:
        return json.loads(config.read_text()).get("analytics_enabled") is False
    except (OSError, ValueError, AttributeError):
        return False


def _env(config_home: Path) -> dict[str, str]:
    env = {k: v for k, v in os.environ.items() if k != "FORCE_RERUN_ANALYTICS"}  # it would override the config
    return env | {"XDG_CONFIG_HOME": str(config_home)}


def _free_port() -> int:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


def _listening(port: int) -> bool:
    with socket.socket() as s:
        s.settimeout(0.2)
        return s.connect_ex(("127.0.0.1", port)) == 0


class Viewer:
    """A Rerun viewer seedtool started, with usage reporting off: `spawn` the native viewer (left running
    when seedtool ends, as Rerun's own spawn does), `serve` the web viewer and its gRPC relay on loopback
    (stopped by `stop`). `url` is where the recording goes; `web` where a browser looks (serve)."""

    def __init__(self, kind: str) -> None:
        self.kind = kind
        if kind == "spawn" and sys.platform.startswith("linux") and not (os.environ.get("DISPLAY")
                                                                       or os.environ.get("WAYLAND_DISPLAY")):
            raise UserError("--rerun spawn: no display here (neither DISPLAY nor WAYLAND_DISPLAY is set); "
                            "use --rerun serve or --rerun FILE.rrd")
        self.grpc_port = _free_port()
        args = [_cli(), "--bind", "127.0.0.1", "--port", str(self.grpc_port)]
        self.web = None
        if kind == "serve":
            web_port = _free_port()
            args += ["--serve-web", "--web-viewer-port", str(web_port)]
            relay = f"rerun+http://127.0.0.1:{self.grpc_port}/proxy"
            self.web = f"http://127.0.0.1:{web_port}/?url={urllib.parse.quote(relay, safe='')}"
        else:
            args += ["--expect-data-soon"]
        self.url = f"rerun+http://127.0.0.1:{self.grpc_port}/proxy"
        log = tempfile.TemporaryFile()  # the viewer's own log: not ours to show, but what it said if it fails
        try:
            self.process = subprocess.Popen(args, env=_env(private_config()), stdin=subprocess.DEVNULL,
                                            stdout=log, stderr=log, start_new_session=True)
        except OSError as err:
            raise UserError(f"--rerun {kind}: cannot start the Rerun viewer ({reason(err)})") from None
        ports = [self.grpc_port] + ([web_port] if kind == "serve" else [])
        deadline = time.monotonic() + VIEWER_START_S
        while not all(map(_listening, ports)):
            if self.process.poll() is not None or time.monotonic() > deadline:
                self.stop()
                log.seek(0)
                said = log.read().decode(errors="replace").strip()
                last = said.splitlines()[-1][:200] if said else "no answer"
                raise UserError(f"--rerun {kind}: the Rerun viewer did not start ({last}); "
                                + ("is there a display? try --rerun serve or FILE.rrd" if kind == "spawn" else
                                   "try --rerun FILE.rrd"))
            time.sleep(0.05)
        log.close()  # the viewer keeps writing to it, unlinked

    def stop(self) -> None:
        if self.process.poll() is None:
            self.process.terminate()
            try:
                self.process.wait(timeout=5)
            except subprocess.TimeoutExpired:
                self.process.kill()
                self.process.wait()


def start_viewer(target: Target) -> Viewer | None:
    """The viewer a spawn or serve target needs, started (None for a file), so that a viewer that cannot
    start is refused before any work."""
    if target.kind == "file":
        return None
    viewer = Viewer(target.kind)
    if viewer.web:
        print(f"seedtool: Rerun web viewer at {viewer.web}", file=sys.stderr, flush=True)
    return viewer


def open_stream(target: Target, viewer: Viewer | None, recording_id: str, blueprint, name: str):
    """A RecordingStream to the target's file or viewer, with the blueprint as its default."""
    rr = _sdk()
    rec = rr.RecordingStream(APPLICATION, recording_id=recording_id, send_properties=False)
    rec.set_log_time_enabled(False)
    rec.set_log_tick_enabled(False)
    if target.kind == "file":
        try:
            rec.save(target.path, default_blueprint=blueprint)
        except Exception as err:  # the SDK's own error for a file it cannot create
            raise UserError(f"--rerun {target.path}: cannot write ({err})") from None
    else:
        rec.connect_grpc(viewer.url, default_blueprint=blueprint)
    rec.send_recording_name(name)
    return rec


def recording_id(header: dict) -> str:
    """The recording's id, from the run's header: a run and its replay make the same recording."""
    return str(uuid.uuid5(RECORDING_NAMESPACE, json.dumps(header, sort_keys=True)))


def release(viewer: Viewer | None, hold: bool = True) -> None:
    """The end of a command that started a viewer: a served web viewer stays up (with hold) until Ctrl-C or
    SIGTERM, then stops; a spawned native viewer is the user's to close."""
    if viewer is None or viewer.web is None:
        return
    try:
        if hold:
            print(f"seedtool: the recording stays at {viewer.web}; Ctrl-C ends it", file=sys.stderr, flush=True)
            while viewer.process.poll() is None:
                time.sleep(0.5)
    except KeyboardInterrupt:
        pass
    finally:
        viewer.stop()


def _strips(array: np.ndarray):
    """n line strips of m points each (an n x m x 2 array) as the SDK's own arrow type, built at once (the
    SDK's converter walks the strips one by one)."""
    import pyarrow as pa
    from rerun.components import LineStrip2DBatch

    n, m, _ = array.shape
    kind = LineStrip2DBatch._ARROW_DATATYPE
    points = pa.FixedSizeListArray.from_arrays(pa.array(array.astype(np.float32).ravel()), type=kind.value_type)
    return pa.ListArray.from_arrays(pa.array(np.arange(0, n * m + 1, m, dtype=np.int32)), points, type=kind)


# --- the map --------------------------------------------------------------------------------------------


def _circle(centre, radius: float, n: int = 32) -> np.ndarray:
    a = np.linspace(0, 2 * math.pi, n + 1)
    return np.stack([centre[0] + radius * np.cos(a), centre[1] + radius * np.sin(a)], -1)


def _closed(corners) -> np.ndarray:
    c = np.asarray(corners, dtype=float)
    return np.vstack([c, c[:1]])


def _log_map(rec, rr, world) -> None:
    """The world's fixed geometry, static, under world/map (y up: the `world` transform flips it for the view)."""
    from sim.epuck import BODY_RADIUS

    rec.log("world", rr.Transform3D(scale=[1.0, -1.0, 1.0]), static=True)
    rec.log("world/map/walls", rr.LineStrips2D([_closed(w.corners) for w in world.walls], radii=LINE_M,
                                               colors=[w.colour for w in world.walls]), static=True)
    if world.obstacles:
        rec.log("world/map/obstacles", rr.LineStrips2D(
            [_circle(o.center, o.radius) if o.shape == "cylinder" else _closed(o.corners) for o in world.obstacles],
            radii=LINE_M, colors=[o.colour for o in world.obstacles]), static=True)
    if world.markers:
        rec.log("world/map/markers", rr.LineStrips2D([[m.seg.a, m.seg.b] for m in world.markers], radii=0.012,
                                                     colors=[m.colour for m in world.markers]), static=True)
    rec.log("world/map/finish", rr.LineStrips2D([[world.finish.a, world.finish.b]], radii=LINE_M, colors=[FINISH],
                                                labels=["finish"]), static=True)
    rec.log("world/map/start", rr.LineStrips2D([_circle(world.start[:2], BODY_RADIUS)], radii=LINE_M / 2,
                                               colors=[START]), static=True)
    rec.log("world/map/rooms", rr.Points2D([(r.area[0] + 0.05, r.area[3] - 0.08) for r in world.rooms], radii=0.0,
                                           labels=[r.name for r in world.rooms], colors=[START]), static=True)


def _door_columns(rr, world, closed: set[int]):
    """The doors as one row: outlined while open, drawn thick in their colour once shut."""
    return rr.LineStrips2D.columns(
        strips=[_closed(d.corners) for d in world.doors],
        radii=[3 * LINE_M if k in closed else LINE_M / 2 for k in range(len(world.doors))],
        colors=[d.colour if k in closed else OPEN_DOOR for k, d in enumerate(world.doors)]).partition(
        [len(world.doors)])


# --- a run ------------------------------------------------------------------------------------------------


def _antibody(i: int) -> str:
    """Antibody i's name: its home antigen and place in the group (= its source robot), `a.k`."""
    return "{}.{}".format(*divmod(i, ANTIBODIES_PER_ANTIGEN))


_NAMES = [_antibody(i) for i in range(N_ANTIGENS * ANTIBODIES_PER_ANTIGEN)]


def run_blueprint(header: dict):
    """The shipped arrangement: the map (with the camera row and the IR below it) left, the network right,
    the timeline below."""
    import rerun.blueprint as rrb

    recent = rrb.VisibleTimeRange("sim_time", start=rrb.TimeRangeBoundary.cursor_relative(seconds=-RECENT_S),
                                  end=rrb.TimeRangeBoundary.cursor_relative())
    so_far = rrb.VisibleTimeRange("sim_time", start=rrb.TimeRangeBoundary.infinite(),
                                  end=rrb.TimeRangeBoundary.cursor_relative())
    # origin "/": the view applies /world's transform (y up), which a view at /world would take as its frame;
    # with a supervisor pose the odometry is left out (the blueprint panel adds it back)
    contents = ["+ /world/**"] + (["- /world/odometry/**"] if header.get("world") else [])
    the_map = rrb.Spatial2DView(name="map", origin="/", contents=contents,
                                overrides={"/world/trail": so_far, "/world/odometry/trail": so_far})
    return rrb.Blueprint(
        rrb.Horizontal(
            rrb.Vertical(
                the_map,
                rrb.Horizontal(rrb.Spatial2DView(name="camera", origin="/sensors/camera"),
                               rrb.TimeSeriesView(name="IR", origin="/sensors/ir", time_ranges=recent),
                               rrb.TimeSeriesView(name="wheels", origin="/robot/wheels", time_ranges=recent)),
                row_shares=[3, 1]),
            rrb.Vertical(
                rrb.TimeSeriesView(name="concentration", origin="/network/concentration", time_ranges=recent),
                rrb.TimeSeriesView(name="stimulation", origin="/network/stimulation", time_ranges=recent),
                rrb.TimeSeriesView(name="antigen, antibody, reward, cycle", origin="/network",
                                   contents=["/network/antigen", "/network/antibody", "/network/reward",
                                             "/network/cycle"], time_ranges=recent),
                rrb.Horizontal(rrb.TextDocumentView(name="network", origin="/network/state"),
                               rrb.TextLogView(name="events", origin="/events")),
                row_shares=[2, 2, 2, 3]),
            column_shares=[3, 2]),
        rrb.TimePanel(state="expanded", timeline="sim_time"),
        rrb.BlueprintPanel(state="collapsed"),
        rrb.SelectionPanel(state="collapsed"),
    )


def run_title(header: dict) -> str:
    world = (header.get("world") or {}).get("name", "no world")
    what = str(header.get("controller", "?")) + (f" ({header.get('ablation')})" if header.get("controller") == "ais"
                                                 else "")
    return f"{world} | {what} | seed {header.get('seed', '?')} | {header.get('robot', '?')}"


class RerunView(Sink):
    """A run in Rerun, as a sink of its step stream (seedtool/sinks.py): started with the run's header (its
    world is the map), then every step record in order, closed at the end. Records are sent in batches
    (FLUSH_ROWS, FLUSH_S). A spawn or serve target's viewer is started with the stream (`viewer`)."""

    what = "Rerun view"

    def __init__(self, target: Target, world=None, run_dir: Path | None = None, essential: bool = False,
                 viewer: Viewer | None = None) -> None:
        """world: the run's World (default: the header's, read against run_dir for its messages);
        essential: a failure ends the command (replay's, where the view is what was asked for); viewer: one
        already started for the target (default: started with the stream)."""
        self.target, self.world, self.run_dir, self.essential = target, world, run_dir, essential
        self.shown = str(target.path) if target.kind == "file" else target.kind
        self.viewer = viewer
        self.rec = None
        self.steps = 0

    def start(self, header: dict) -> None:
        """Start the viewer of a spawn or serve target (a viewer that cannot start drops this sink, with a
        line saying why) and send the map."""
        self.rr = rr = _sdk()
        if self.viewer is None:
            self.viewer = start_viewer(self.target)
        if self.world is None and header.get("world") is not None:
            from seedtool.replay import header_world

            self.world = header_world(header, self.run_dir or Path("."))
        self.rec = rec = open_stream(self.target, self.viewer, recording_id(header), run_blueprint(header),
                                     run_title(header))
        self._pending: list[dict] = []
        self._sent_at = time.monotonic()
        self._sent = 0
        self._closed: set[int] = set()
        self._last = {"doors": 0, "collisions": 0, "stalls": 0}
        self._odometry_frame = self._network_styled = False
        self._controller = {"hand": "the hand-designed controller", None: "no controller here (a served robot: "
                            "the host's)"}.get(header.get("controller"), f"{header.get('controller')}")
        rec.log("sensors/ir", rr.SeriesLines(names=[f"ps{i}" for i in range(8)]), static=True)
        rec.log("robot/wheels", rr.SeriesLines(names=["left", "right"], colors=[(30, 110, 220), (220, 120, 30)]),
                static=True)
        rec.log("sensors/camera", rr.Image.from_fields(format=rr.components.ImageFormat(
            width=CAMERA_WIDTH, height=CAMERA_HEIGHT, color_model="RGB", channel_datatype="U8")), static=True)
        rec.log("network/antigen", rr.SeriesPoints(names="antigen (Table 1 code)", marker_sizes=1.5), static=True)
        from sim.epuck import BODY_RADIUS

        styles = [("world/odometry/robot", BODY_RADIUS, ODOMETRY), ("world/odometry/trail", TRAIL_RADIUS_M, ODOMETRY)]
        if self.world is not None:  # a supervisor's world: poses too
            styles += [("world/robot", BODY_RADIUS, ROBOT), ("world/trail", TRAIL_RADIUS_M, TRAIL)]
            styles += [("world/dummies", BODY_RADIUS, DUMMY)] if self.world.dummies else []
            rec.log("world/robot/ir", rr.LineStrips2D.from_fields(radii=LINE_M / 2), static=True)
            rec.log("world/robot/camera", rr.LineStrips2D.from_fields(radii=LINE_M / 4, colors=[FOV]), static=True)
        for entity, radius, colour in styles:
            rec.log(entity, rr.Points2D.from_fields(radii=radius, colors=[colour]), static=True)  # positions per step
        if self.world is not None:
            _log_map(rec, rr, self.world)

    def step(self, record: dict) -> None:
        self._pending.append(record)
        self.steps += 1
        if len(self._pending) >= FLUSH_ROWS or time.monotonic() - self._sent_at >= FLUSH_S:
            self.flush()

    def close(self, summary: dict | None) -> dict:
        """Send what is pending and end the stream (the file complete, the viewer's data all sent)."""
        try:
            self.flush()
        finally:
            self.discard()
        return {"rerun": self.shown}

    def discard(self) -> None:
        """End the stream with what was sent (a recording is useful however far it got)."""
        if self.rec is not None:
            rec, self.rec = self.rec, None
            rec.flush()
            rec.disconnect()

    def flush(self) -> None:
        records, self._pending = self._pending, []
        self._sent_at = time.monotonic()
        if records:
            collecting = gc.isenabled()
            gc.disable()  # a batch makes many small objects and no cycles: no collection while it is made
            try:
                self._send(records)
            finally:
                if collecting:
                    gc.enable()

    # --- columns ---

    def _send(self, records: list[dict]) -> None:
        rr, rec = self.rr, self.rec
        n = len(records)
        t = np.array([r["t"] for r in records], dtype=float)
        steps = np.arange(self._sent, self._sent + n)
        self._sent += n

        times: dict[bytes, list] = {}  # the time columns of a set of rows, made once a batch

        def send(entity: str, rows, columns) -> None:
            rows = np.asarray(rows, dtype=int)
            if len(rows):
                key = rows.tobytes()
                if key not in times:
                    times[key] = [rr.TimeColumn("sim_time", duration=t[rows]),
                                  rr.TimeColumn("step", sequence=steps[rows])]
                rec.send_columns(entity, indexes=times[key], columns=columns)

        every = np.arange(n)
        send("network/antigen", every, rr.Scalars.columns(scalars=[r["antigen"] for r in records]))
        send("robot/wheels", every, rr.Scalars.columns(scalars=[(r["left"], r["right"]) for r in records]))
        with_prox = [k for k, r in enumerate(records) if r.get("prox")]
        send("sensors/ir", with_prox, rr.Scalars.columns(scalars=[records[k]["prox"] for k in with_prox]))
        framed = [k for k, r in enumerate(records) if r.get("camera")]
        send("sensors/camera", framed, rr.Image.columns(
            buffer=[np.frombuffer(bytes.fromhex(records[k]["camera"]), np.uint8) for k in framed]))
        from sim.video import blob_columns

        blobs = [blob_columns(r["marker"]) for r in records if r.get("marker")]
        send("sensors/camera/blob", every, rr.Boxes2D.columns(
            centers=[((a + b) / 2, CAMERA_HEIGHT / 2) for a, b in blobs],
            half_sizes=[((b - a) / 2, CAMERA_HEIGHT / 2) for a, b in blobs]).partition(
            [int(bool(r.get("marker"))) for r in records]))
        self._send_poses(records, send)
        self._send_supervisor(records, send)
        self._send_network(records, send)

    def _send_poses(self, records: list[dict], send) -> None:
        rr, rec = self.rr, self.rec
        from sim.epuck import BODY_RADIUS
        from sim.video import blob_rays, camera_rays, ir_colours, ir_rays

        posed = [k for k, r in enumerate(records) if "pose" in r]
        if posed:
            poses = np.array([records[k]["pose"] for k in posed], dtype=float)
            xy = poses[:, :2]
            send("world/robot", posed, rr.Points2D.columns(positions=xy))
            send("world/robot/heading", posed, rr.Arrows2D.columns(
                origins=xy, vectors=BODY_RADIUS * np.stack([np.cos(poses[:, 2]), np.sin(poses[:, 2])], -1)))
            send("world/trail", posed, rr.Points2D.columns(positions=xy))
            rayed = [j for j, k in enumerate(posed) if records[k].get("prox")]
            if rayed:
                rays = ir_rays(poses[rayed]).reshape(-1, 2, 2)
                colours = ir_colours([records[posed[j]]["prox"] for j in rayed]).reshape(-1, 3)
                send("world/robot/ir", [posed[j] for j in rayed], rr.LineStrips2D.columns(
                    strips=_strips(rays), colors=colours).partition([8] * len(rayed)))
            cams = camera_rays(poses)  # the field of view's two edges and the blob's bearing (none: a point)
            known = [j for j, k in enumerate(posed) if records[k].get("marker") is not None]
            bearing = np.repeat(cams[:, :1], 2, axis=1)
            if known and self.world is not None:
                ends, _ = blob_rays(self.world, poses[known], [records[posed[j]]["marker"][0] for j in known])
                bearing[known, 1] = ends
            strips = np.stack([cams[:, [0, 1]], cams[:, [0, 2]], bearing], 1).reshape(-1, 2, 2)
            send("world/robot/camera", posed, rr.LineStrips2D.columns(strips=_strips(strips)).partition(
                [3] * len(posed)))
            dummied = [k for k in posed if records[k].get("dummies")]
            if dummied:
                dummies = [d[:2] for k in dummied for d in records[k]["dummies"]]
                send("world/dummies", dummied, rr.Points2D.columns(positions=dummies).partition(
                    [len(records[k]["dummies"]) for k in dummied]))
        if self.world is not None and self.world.doors:  # all open at the first step, then each time one shuts
            from sim.video import doors_closing

            if self._sent == len(records):  # the first batch sent
                send("world/doors", [0], _door_columns(rr, self.world, self._closed))
            n_doors = len(self.world.doors)
            for k in posed:  # a door can shut only on steps that count more doors passed than are shut
                if records[k].get("doors", n_doors) <= len(self._closed):
                    continue
                if shut := doors_closing(self.world, self._closed, records[k]):
                    self._closed.update(shut)
                    send("world/doors", [k], _door_columns(rr, self.world, self._closed))
        odo = [k for k, r in enumerate(records) if r.get("odometry_pose") is not None]
        if odo:
            if not self._odometry_frame:  # dead reckoning starts at the first step's pose (none: the origin)
                self._odometry_frame = True
                x, y, h = records[0].get("pose") or (0.0, 0.0, 0.0)
                rec.log("world/odometry", rr.Transform3D(translation=[x, y, 0.0], rotation=rr.RotationAxisAngle(
                    axis=[0, 0, 1], radians=h)), static=True)
            xy = np.array([records[k]["odometry_pose"][:2] for k in odo], dtype=float)
            send("world/odometry/robot", odo, rr.Points2D.columns(positions=xy))
            send("world/odometry/trail", odo, rr.Points2D.columns(positions=xy))

    def _send_supervisor(self, records: list[dict], send) -> None:
        rr = self.rr
        events = []
        for key in ("doors", "collisions", "stalls"):
            rows = [k for k, r in enumerate(records) if key in r]
            if not rows:
                continue
            send(f"supervisor/{key}", rows, rr.Scalars.columns(scalars=[records[k][key] for k in rows]))
            for k in rows:
                count = records[k][key]
                if count > self._last[key]:
                    events.append((k, f"{key[:-1]} {count}" if key != "doors" else f"door {count} passed",
                                   "INFO" if key == "doors" else "WARN"))
                self._last[key] = count
        for k, r in enumerate(records):
            if r.get("event"):
                events.append((k, f"network: {r['event']}", "WARN"))
        at: dict[int, list[tuple[str, str]]] = {}  # one line a step: a viewer's table keeps one row per time
        for k, text, level in events:
            at.setdefault(k, []).append((text, level))
        rows = sorted(at)
        if rows:
            send("events", rows, rr.TextLog.columns(
                text=["; ".join(text for text, _ in at[k]) for k in rows],
                level=["WARN" if any(level == "WARN" for _, level in at[k]) else "INFO" for k in rows]))

    def _send_network(self, records: list[dict], send) -> None:
        rr = self.rr
        net = [k for k, r in enumerate(records) if "chosen" in r]
        if net and not self._network_styled:  # a network's run (not the hand controller's, not a served robot)
            self._network_styled = True
            self.rec.log("network/antibody", rr.SeriesPoints(names="acting antibody a*5+k", marker_sizes=1.5),
                         static=True)
            for what in ("concentration", "stimulation"):  # one series per antibody, a.k
                self.rec.log(f"network/{what}", rr.SeriesLines(names=_NAMES), static=True)
        send("network/antibody", net, rr.Scalars.columns(
            scalars=[records[k]["chosen"][0] * ANTIBODIES_PER_ANTIGEN + records[k]["chosen"][1] for k in net]))
        rewarded = [k for k, r in enumerate(records) if r.get("reward") is not None]
        send("network/reward", rewarded, rr.Scalars.columns(scalars=[records[k]["reward"] for k in rewarded]))
        cycled = [k for k, r in enumerate(records) if "cycle" in r]
        send("network/cycle", cycled, rr.Scalars.columns(scalars=[records[k]["cycle"] for k in cycled]))
        for what in ("concentration", "stimulation"):  # a row of all 40, NaN (a gap) off the candidates
            rows = [k for k in net if what in records[k]]
            if rows:
                values = np.full((len(rows), len(_NAMES)), np.nan)
                for j, k in enumerate(rows):
                    values[j, records[k]["candidates"]] = records[k][what]
                send(f"network/{what}", rows, rr.Scalars.columns(scalars=values))
        controller = self._controller
        send("network/state", np.arange(len(records)), rr.TextDocument.columns(
            text=[_state_text(r, controller) for r in records], media_type=["text/markdown"] * len(records)))


@functools.lru_cache(maxsize=1024)
def _behaviour(text: str) -> str:
    from sim.video import behaviour_text

    return behaviour_text(text)


def _state_text(r: dict, controller: str) -> str:
    """The step at the time cursor, as markdown: the antigen, the acting antibody and its source robot,
    the reward and event, and the five candidates."""
    a = r["antigen"]
    lines = [f"**t {r['t']:.1f} s**, antigen **{a}** {_ANTIGEN_NAMES[a]}", ""]
    if "chosen" in r:
        a, k = r["chosen"]
        lines.append(f"antibody **{a}.{k}** (group {a}, source robot {k}): {_behaviour(r['behaviour'])}")
    else:
        lines.append(f"{controller}: wheels L {r['left']:+.0f} R {r['right']:+.0f}")
    if r.get("reward") is not None or r.get("event"):
        lines.append(f"reward {r.get('reward')}" + (f", **{r['event']}**" if r.get("event") else ""))
    if "candidates" in r:  # their numbers are the network/concentration and network/stimulation series
        lines.append("candidates, best first: " + " ".join([_NAMES[i] for i in r["candidates"]]))
    return "\n".join(lines)


def types_per_antigen(genomes) -> np.ndarray:
    """Counts of behaviour types (Table 2) per antigen over every robot's genome: N_ANTIGENS x 6."""
    from seeds.behaviours import BehaviourType

    counts = np.zeros((N_ANTIGENS, len(BehaviourType)), dtype=np.int64)
    for genome in genomes:
        for a, b in enumerate(genome):
            if b is not None:
                counts[a, int(b.T)] += 1
    return counts


# --- a GA run ---------------------------------------------------------------------------------------------


def evolve_blueprint():
    """A GA run: the map with the best robot's path left; the generation's numbers right; generations below."""
    import rerun.blueprint as rrb

    return rrb.Blueprint(
        rrb.Horizontal(
            rrb.Vertical(rrb.Spatial2DView(name="the best robot's episode", origin="/", contents="/world/**"),
                         rrb.TextDocumentView(name="generation", origin="/ga/state"), row_shares=[3, 1]),
            rrb.Vertical(
                rrb.TimeSeriesView(name="t_n, c_n, f_n", origin="/ga/means"),
                rrb.BarChartView(name="relative fitness mu, every robot", origin="/ga/robots/mu"),
                rrb.Horizontal(rrb.BarChartView(name="t_i", origin="/ga/robots/t"),
                               rrb.BarChartView(name="c_i", origin="/ga/robots/c")),
                rrb.TensorView(name="behaviour types (Table 2) per antigen (Table 1)", origin="/ga/types")),
            column_shares=[3, 2]),
        rrb.TimePanel(state="expanded", timeline="generation"),
        rrb.BlueprintPanel(state="collapsed"),
        rrb.SelectionPanel(state="collapsed"),
    )


class EvolveRecording:
    """A GA run in Rerun, a generation at a time on the `generation` timeline: t_n, c_n and f_n; every robot's
    mu, t_i and c_i (population by population); the best robot's episode on the map (its first episode,
    re-run here from its seed key: the same episode the GA evaluated); and the behaviour types per antigen
    over the population. Use as ga.run.evolve's on_generation."""

    def __init__(self, target: Target, run_id: str, title: str, viewer: Viewer | None = None) -> None:
        self.rr = _sdk()
        self.viewer = viewer
        self.rec = open_stream(target, viewer, str(uuid.uuid5(RECORDING_NAMESPACE, run_id)), evolve_blueprint(),
                               title)
        self._robot = None

    def __call__(self, config, gen, record: dict, tasks) -> None:
        rr, rec = self.rr, self.rec
        from ga.evaluate import episode, episode_key
        from ga.population import genome_from_plain
        from seeds.behaviours import BehaviourType

        if self._robot is None:
            from sim.robot import SimRobot
            from sim.world import load_world

            self._robot = SimRobot(config.world, seed=0, engine=config.engine)
            _log_map(rec, rr, load_world(config.world))
        rec.set_time("generation", sequence=gen.n)
        rec.log("ga/means", rr.Scalars([record["t_n"], record["c_n"], record["f_n"]]))
        rec.log("ga/means", rr.SeriesLines(names=["t_n", "c_n", "f_n"]), static=True)
        rec.log("ga/robots/mu", rr.BarChart(np.concatenate([gen.mu(p) for p in range(len(gen.t))])))
        rec.log("ga/robots/t", rr.BarChart(np.concatenate(gen.t)))
        rec.log("ga/robots/c", rr.BarChart(np.concatenate(gen.c).astype(float)))
        rec.log("ga/types", rr.Tensor(types_per_antigen(g for pop in gen.genomes for g in pop),
                                      dim_names=["antigen", "type"]))
        rec.log("ga/types", rr.TextDocument(" ".join(f"{int(b)} {b.name}" for b in BehaviourType)), static=True)
        p, i = gen.ranked()[0]
        task = tasks[p * len(gen.t[p]) + i]
        path = []
        status, _ = episode(self._robot, genome_from_plain(task.genome), None, episode_key(task.key, 0, task.crn),
                            task.collision_rule, on_step=lambda t, sensed, speeds: path.append(self._robot.pose[:2]))
        rec.log("world/best", rr.LineStrips2D([np.array(path)], radii=TRAIL_RADIUS_M / 2, colors=[TRAIL]))
        rec.log("world/best/end", rr.Points2D([path[-1]], radii=0.037, colors=[ROBOT]))
        criterion = record["criterion"]
        rec.log("ga/state", rr.TextDocument(
            f"**generation {gen.n}**: t_n {record['t_n']:.1f}, c_n {record['c_n']:.1f}, f_n {record['f_n']:.1f}; "
            + (f"criterion {criterion} met" if criterion else f"closest {record['closest']} ({record['closest_note']})")
            + f"\n\nbest robot: population {p}, robot {i}: t_i {gen.t[p][i]:.1f}, c_i {gen.c[p][i]:g}; its episode "
            f"{'1 of ' + str(task.repeats) if task.repeats > 1 else ''} re-run here: {status.time_s:.1f} s, "
            f"{status.collisions} collisions, {'completed' if status.completed else 'not completed'}",
            media_type="text/markdown"))

    def close(self) -> None:
        try:
            self.rec.flush()
            self.rec.disconnect()
        finally:
            if self._robot is not None:
                self._robot.close()
