"""`seedtool export-bag RUN_DIR OUT.mcap` and `seedtool run --bag OUT.mcap`: a run as a rosbag2 in MCAP storage
on epuck_ros2's topics, for `ros2 bag`, Foxglove and rviz (docs/ros2.md); `Bag` is a sink of the run's step
stream (seedtool/sinks.py), fed live by `run` and from the log by `export-bag`."""

from __future__ import annotations

import json
import math
import os
import shutil
import tempfile
from datetime import datetime
from pathlib import Path

import typer

from seeds.errors import UserError, WriteFailed
from seeds.files import check_output
from seeds.odometry import STEP_RAD
from seedtool.replay import read_header, read_log
from seedtool.sinks import HEADER, LOG, Sink, Stream, feed

NETWORK_TOPIC = "seedtool/choice"  # diagnostic_msgs/DiagnosticStatus: the antigen and the controller's choice
NETWORK_FIELDS = ("antigen", "chosen", "behaviour", "reward", "event", "left", "right")
DEFAULT_NAMESPACE = "epuck"


def _start_ns(header: dict, path: Path) -> int:
    """The run's start (run.json's `created`) in ns since the epoch: every message is stamped start + t."""
    try:
        return round(datetime.fromisoformat(header["created"]).timestamp() * 1e9)
    except (KeyError, TypeError, ValueError):
        raise UserError(f"{path}: created: not an ISO 8601 time; cannot stamp the messages") from None


def _diagnostic(name: str, values: dict) -> dict:
    return {"name": name, "values": [{"key": k, "value": json.dumps(v)} for k, v in values.items()]}


def check_bag(out: Path, option: str, force: bool = False) -> None:
    """An OUT.mcap to write, checked before any work starts (the output-file rule: an existing one is
    refused unless force, then replaced whole)."""
    if out.suffix != ".mcap":
        raise UserError(f"{option} {out}: the name must end in .mcap")
    check_output(out, option, force)


def namespace_of_run(header: dict) -> str:
    """The robot's namespace in a run's header: its own for --robot ros2:NS, else DEFAULT_NAMESPACE."""
    from bridge.ros2 import parse_spec

    robot = str(header.get("robot", ""))
    if robot == "ros2" or robot.startswith("ros2:"):
        return parse_spec(robot.removeprefix("ros2").removeprefix(":"))["namespace"]
    return DEFAULT_NAMESPACE


class Bag(Sink):
    """The run as a rosbag2 in MCAP storage (rosbags' writer) on epuck_ros2's topics, one set of messages per
    step record, stamped with the run's start plus the record's time; written in a folder beside `out` and
    renamed into place whole when the stream closes (the MCAP file carries its rosbag2 metadata)."""

    what = "bag"

    def __init__(self, out: Path, distro: str | None = None, namespace: str | None = None,
                 essential: bool = False) -> None:
        from bridge.ros2 import distro_of, namespace_of, types

        self.out, self.essential = out, essential
        self.distro = distro_of(distro).name
        self.types = types(self.distro)  # rosbags is there, before anything is written
        self.namespace = None if namespace is None else namespace_of(namespace)
        self.counts: dict[str, int] = {}
        self.steps = 0
        self._folder: Path | None = None
        self._writer = None
        self._connections: dict = {}
        self._last: tuple | None = None

    def start(self, header: dict) -> None:
        from rosbags.rosbag2 import StoragePlugin, Writer

        from bridge.ros2 import BASE_FRAME, SENSOR_ANGLES, SENSOR_DIST_FROM_CENTER, _stamp, _yaw_quaternion

        if self.namespace is None:
            self.namespace = namespace_of_run(header)
        self.start_ns = _start_ns(header, Path(HEADER))
        self.controller = str(header.get("controller", "controller"))
        try:
            self._folder = Path(tempfile.mkdtemp(prefix=f".{self.out.name}.", dir=self.out.parent))
            self._writer = Writer(self._folder / "bag", version=Writer.VERSION_LATEST,
                                  storage_plugin=StoragePlugin.MCAP)
            self._writer.open()
        except OSError as err:
            raise WriteFailed.of(self.out, err) from None
        frames = [{"header": {"stamp": _stamp(self.start_ns), "frame_id": BASE_FRAME}, "child_frame_id": f"ps{k}",
                   "transform": {"translation": {"x": SENSOR_DIST_FROM_CENTER * math.cos(a),
                                                 "y": SENSOR_DIST_FROM_CENTER * math.sin(a)},
                                 "rotation": _yaw_quaternion(a)}} for k, a in enumerate(SENSOR_ANGLES)]
        self._write("/tf_static", self.start_ns, {"transforms": frames})

    def _write(self, topic: str, stamp_ns: int, fields: dict, msgtype: str | None = None) -> None:
        from bridge.ros2 import TOPICS, qualified

        name = qualified(self.namespace, topic)
        msgtype = msgtype or TOPICS[topic]
        try:
            if name not in self._connections:
                self._connections[name] = self._writer.add_connection(name, msgtype, typestore=self.types.store)
            self._writer.write(self._connections[name], stamp_ns, self.types.encode(msgtype, fields))
        except OSError as err:
            raise WriteFailed.of(self.out, err) from None
        self.counts[name] = self.counts.get(name, 0) + 1

    def step(self, record: dict) -> None:
        import numpy as np

        from bridge.ros2 import (BASE_FRAME, INFRARED_FOV, INFRARED_MAX_RANGE, INFRARED_MIN_RANGE, LASER_FRAME,
                                 ODOM_FRAME, POSE_TOPIC, SCAN_ANGLES, SCAN_SLOTS, SENSOR_DIST_FROM_CENTER,
                                 STATUS_TOPIC, TOF_MAX_RANGE, WHEEL_DISTANCE, WHEEL_RADIUS, WORLD_FRAME, _stamp,
                                 _yaw_quaternion, ir_to_range, wheels_to_twist)
        from seeds.robot import IR_PERIOD_S

        self.steps += 1
        ns = self.start_ns + round(record["t"] * 1e9)
        stamp = _stamp(ns)
        self._write("cmd_vel", ns, wheels_to_twist(record["left"], record["right"]))
        if "prox" in record:
            ranges = ir_to_range(record["prox"])
            for k, r in enumerate(ranges):
                self._write(f"ps{k}", ns, {"header": {"stamp": stamp, "frame_id": f"ps{k}"}, "radiation_type": 1,
                                           "field_of_view": INFRARED_FOV, "min_range": INFRARED_MIN_RANGE,
                                           "max_range": INFRARED_MAX_RANGE, "range": float(r)})
            rays = np.zeros(21, np.float32)
            for ray, k in SCAN_SLOTS.items():
                rays[ray] = (0.0 if ranges[k] > INFRARED_MAX_RANGE else ranges[k]) + SENSOR_DIST_FROM_CENTER
            self._write("scan", ns, {"header": {"stamp": stamp, "frame_id": LASER_FRAME},
                                     "angle_min": SCAN_ANGLES[0], "angle_max": SCAN_ANGLES[1],
                                     "angle_increment": SCAN_ANGLES[2], "scan_time": IR_PERIOD_S,
                                     "range_min": INFRARED_MIN_RANGE + SENSOR_DIST_FROM_CENTER,
                                     "range_max": TOF_MAX_RANGE + SENSOR_DIST_FROM_CENTER, "ranges": rays})
        odometry, pose = record.get("odometry"), record.get("odometry_pose")
        if odometry is not None and pose is not None:
            v = omega = 0.0
            if self._last is not None and record["t"] > self._last[1]:
                dt = record["t"] - self._last[1]
                dl, dr = ((odometry[k] - self._last[0][k]) * STEP_RAD * WHEEL_RADIUS for k in (0, 1))
                v, omega = (dl + dr) / 2 / dt, (dr - dl) / WHEEL_DISTANCE / dt
            self._last = (odometry, record["t"])
            where = {"position": {"x": pose[0], "y": pose[1]}, "orientation": _yaw_quaternion(pose[2])}
            self._write("odom", ns, {"header": {"stamp": stamp, "frame_id": ODOM_FRAME},
                                     "child_frame_id": BASE_FRAME, "pose": {"pose": where},
                                     "twist": {"twist": {"linear": {"x": v}, "angular": {"z": omega}}}})
            self._write("/tf", ns, {"transforms": [{"header": {"stamp": stamp, "frame_id": ODOM_FRAME},
                                                    "child_frame_id": BASE_FRAME,
                                                    "transform": {"translation": where["position"],
                                                                  "rotation": where["orientation"]}}]})
        if "pose" in record:
            poses = [record["pose"], *record.get("dummies", [])]
            self._write(POSE_TOPIC, ns, {"header": {"stamp": stamp, "frame_id": WORLD_FRAME},
                                         "poses": [{"position": {"x": x, "y": y}, "orientation": _yaw_quaternion(h)}
                                                   for x, y, h in poses]})
        if "doors" in record:
            self._write(STATUS_TOPIC, ns, _diagnostic("seedtool supervisor", {
                "stamp": ns, "doors": record["doors"], "collisions": record["collisions"]}))
        self._write(NETWORK_TOPIC, ns, _diagnostic(f"seedtool {self.controller}",
                                                   {k: record[k] for k in NETWORK_FIELDS if k in record}),
                    "diagnostic_msgs/msg/DiagnosticStatus")

    def close(self, summary: dict | None) -> dict:
        if self._writer is None:
            return {"bag": None}
        if self.steps == 0:
            self.discard()
            raise UserError(f"{self.out}: no steps to write")
        try:
            self._writer.close()
            self._writer = None
            os.replace(self._folder / "bag" / "bag.mcap", self.out)  # the bag's one storage file
        except OSError as err:
            self.discard()
            raise WriteFailed.of(self.out, err) from None
        shutil.rmtree(self._folder, ignore_errors=True)
        self._folder = None
        return {"bag": str(self.out)}

    def discard(self) -> None:
        if self._writer is not None:
            try:
                self._writer.close()
            except Exception:
                pass
            self._writer = None
        if self._folder is not None:
            shutil.rmtree(self._folder, ignore_errors=True)
            self._folder = None


def export_bag(
    run_dir: Path = typer.Argument(..., help="A run directory written by seedtool run (run.json, steps.jsonl)."),
    out: Path = typer.Argument(..., help="The MCAP file to write (a new .mcap file: ros2 bag and Foxglove open it)."),
    ros_distro: str = typer.Option(None, "--ros-distro", help="Message definitions of jazzy or humble (default: "
                                   "$ROS_DISTRO, else jazzy)."),
    namespace: str = typer.Option(None, "--namespace", help="The robot's namespace (default: the run's own for "
                                  f"--robot ros2:NS, else {DEFAULT_NAMESPACE})."),
    as_json: bool = typer.Option(False, "--json", help="Print one JSON object instead of the summary."),
    force: bool = typer.Option(False, "--force", help="Replace an existing OUT (without it, it is refused)."),
) -> None:
    """Write a run as a rosbag2 (MCAP storage) on epuck_ros2's topics: ps0..ps7, scan, cmd_vel, odom, /tf and
    /tf_static, the simulator's poses and supervisor (seedtool/pose, seedtool/status), and the controller's
    choice each step (seedtool/choice). `seedtool run --bag OUT.mcap` writes the same as the run goes."""
    if not run_dir.is_dir():
        raise UserError(f"{run_dir}: not a folder")
    check_bag(out, "OUT", force)
    header = read_header(run_dir)
    bag = Bag(out, ros_distro, namespace, essential=True)
    feed(Stream([bag], "seedtool export-bag"), header, read_log(run_dir / LOG))
    info = {"bag": str(out), "steps": bag.steps, "distro": bag.distro, "namespace": f"/{bag.namespace}",
            "topics": bag.counts}
    if as_json:
        typer.echo(json.dumps(info))
        return
    typer.echo(f"{out}: {bag.steps} steps of {run_dir} as a rosbag2 ({bag.distro}), {sum(bag.counts.values())} "
               f"messages on {len(bag.counts)} topics under /{bag.namespace}")
