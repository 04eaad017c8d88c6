"""`seedtool export-bag RUN_DIR OUT.mcap`: a run directory as a rosbag2 in MCAP storage, on epuck_ros2's
topics, for `ros2 bag`, Foxglove and rviz (docs/ros2.md)."""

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
from seeds.files import reason
from seeds.odometry import STEP_RAD
from seedtool.replay import HEADER, LOG, read_header, read_log

NETWORK_TOPIC = "seedtool/choice"  # diagnostic_msgs/DiagnosticStatus: the antigen and the controller's choice
NETWORK_FIELDS = ("antigen", "chosen", "behaviour", "reward", "event", "left", "right")
DEFAULT_NAMESPACE = "epuck"


def _start_ns(header: dict, path: Path) -> int:
    """The run's start (run.json's `created`) in ns since the epoch: every message is stamped start + t."""
    try:
        return round(datetime.fromisoformat(header["created"]).timestamp() * 1e9)
    except (KeyError, TypeError, ValueError):
        raise UserError(f"{path}: created: not an ISO 8601 time; cannot stamp the messages") from None


class _Bag:
    """A rosbag2 writer's connections by topic, and the messages written to each."""

    def __init__(self, writer, distro: str, namespace: str) -> None:
        from bridge.ros2 import TOPICS, qualified, types

        self.writer, self.types, self.namespace = writer, types(distro), namespace
        self._topics, self._qualified, self._connections = TOPICS, qualified, {}
        self.counts: dict[str, int] = {}

    def write(self, topic: str, stamp_ns: int, fields: dict, msgtype: str | None = None) -> None:
        name = self._qualified(self.namespace, topic)
        msgtype = msgtype or self._topics[topic]
        if name not in self._connections:
            self._connections[name] = self.writer.add_connection(name, msgtype, typestore=self.types.store)
        self.writer.write(self._connections[name], stamp_ns, self.types.encode(msgtype, fields))
        self.counts[name] = self.counts.get(name, 0) + 1


def _diagnostic(name: str, values: dict) -> dict:
    return {"name": name, "values": [{"key": k, "value": json.dumps(v)} for k, v in values.items()]}


def write_bag(run_dir: Path, out: Path, distro: str, namespace: str) -> dict:
    """Write the run in run_dir to the MCAP file `out` (a new file, written whole or not at all): the topics
    and message counts, as a dict."""
    import numpy as np
    from rosbags.rosbag2 import StoragePlugin, Writer

    from bridge.ros2 import (BASE_FRAME, INFRARED_FOV, INFRARED_MAX_RANGE, INFRARED_MIN_RANGE, LASER_FRAME,
                             ODOM_FRAME, POSE_TOPIC, SCAN_ANGLES, SCAN_SLOTS, SENSOR_ANGLES, SENSOR_DIST_FROM_CENTER,
                             STATUS_TOPIC, TOF_MAX_RANGE, WHEEL_DISTANCE, WHEEL_RADIUS, WORLD_FRAME, _stamp,
                             _yaw_quaternion, ir_to_range, wheels_to_twist)
    from seeds.robot import IR_PERIOD_S

    header = read_header(run_dir)
    start = _start_ns(header, run_dir / HEADER)
    folder = Path(tempfile.mkdtemp(prefix=f".{out.name}.", dir=out.parent))
    bag_dir = folder / "bag"
    steps = 0
    try:
        writer = Writer(bag_dir, version=Writer.VERSION_LATEST, storage_plugin=StoragePlugin.MCAP)
        writer.open()
        bag = _Bag(writer, distro, namespace)
        frames = [{"header": {"stamp": _stamp(start), "frame_id": BASE_FRAME}, "child_frame_id": f"ps{k}",
                   "transform": {"translation": {"x": SENSOR_DIST_FROM_CENTER * math.cos(a),
                                                 "y": SENSOR_DIST_FROM_CENTER * math.sin(a)},
                                 "rotation": _yaw_quaternion(a)}} for k, a in enumerate(SENSOR_ANGLES)]
        bag.write("/tf_static", start, {"transforms": frames})
        last_odometry = None
        for record in read_log(run_dir / LOG):
            steps += 1
            ns = start + round(record["t"] * 1e9)
            stamp = _stamp(ns)
            bag.write("cmd_vel", ns, wheels_to_twist(record["left"], record["right"]))
            if "prox" in record:
                ranges = ir_to_range(record["prox"])
                for k, r in enumerate(ranges):
                    bag.write(f"ps{k}", ns, {"header": {"stamp": stamp, "frame_id": f"ps{k}"}, "radiation_type": 1,
                                             "field_of_view": INFRARED_FOV, "min_range": INFRARED_MIN_RANGE,
                                             "max_range": INFRARED_MAX_RANGE, "range": float(r)})
                rays = np.zeros(21, np.float32)
                for ray, k in SCAN_SLOTS.items():
                    rays[ray] = (0.0 if ranges[k] > INFRARED_MAX_RANGE else ranges[k]) + SENSOR_DIST_FROM_CENTER
                bag.write("scan", ns, {"header": {"stamp": stamp, "frame_id": LASER_FRAME},
                                       "angle_min": SCAN_ANGLES[0], "angle_max": SCAN_ANGLES[1],
                                       "angle_increment": SCAN_ANGLES[2], "scan_time": IR_PERIOD_S,
                                       "range_min": INFRARED_MIN_RANGE + SENSOR_DIST_FROM_CENTER,
                                       "range_max": TOF_MAX_RANGE + SENSOR_DIST_FROM_CENTER, "ranges": rays})
            odometry, pose = record.get("odometry"), record.get("odometry_pose")
            if odometry is not None and pose is not None:
                v = omega = 0.0
                if last_odometry is not None and record["t"] > last_odometry[1]:
                    dt = record["t"] - last_odometry[1]
                    dl, dr = ((odometry[k] - last_odometry[0][k]) * STEP_RAD * WHEEL_RADIUS for k in (0, 1))
                    v, omega = (dl + dr) / 2 / dt, (dr - dl) / WHEEL_DISTANCE / dt
                last_odometry = (odometry, record["t"])
                where = {"position": {"x": pose[0], "y": pose[1]}, "orientation": _yaw_quaternion(pose[2])}
                bag.write("odom", ns, {"header": {"stamp": stamp, "frame_id": ODOM_FRAME}, "child_frame_id": BASE_FRAME,
                                       "pose": {"pose": where},
                                       "twist": {"twist": {"linear": {"x": v}, "angular": {"z": omega}}}})
                bag.write("/tf", ns, {"transforms": [{"header": {"stamp": stamp, "frame_id": ODOM_FRAME},
                                                      "child_frame_id": BASE_FRAME,
                                                      "transform": {"translation": where["position"],
                                                                    "rotation": where["orientation"]}}]})
            if "pose" in record:
                poses = [record["pose"], *record.get("dummies", [])]
                bag.write(POSE_TOPIC, ns, {"header": {"stamp": stamp, "frame_id": WORLD_FRAME},
                                           "poses": [{"position": {"x": x, "y": y}, "orientation": _yaw_quaternion(h)}
                                                     for x, y, h in poses]})
            if "doors" in record:
                bag.write(STATUS_TOPIC, ns, _diagnostic("seedtool supervisor", {
                    "stamp": ns, "doors": record["doors"], "collisions": record["collisions"]}))
            bag.write(NETWORK_TOPIC, ns, _diagnostic(f"seedtool {header.get('controller', 'controller')}",
                                                     {k: record[k] for k in NETWORK_FIELDS if k in record}),
                      "diagnostic_msgs/msg/DiagnosticStatus")
        if steps == 0:
            raise UserError(f"{run_dir / LOG}: no steps to export")
        writer.close()
        os.replace(bag_dir / f"{bag_dir.name}.mcap", out)  # the bag's one storage file; it carries its metadata
    except OSError as err:
        raise WriteFailed.of(out, err) from None
    finally:
        shutil.rmtree(folder, ignore_errors=True)
    return {"bag": str(out), "steps": steps, "distro": distro, "namespace": f"/{namespace}", "topics": bag.counts}


def export_bag(
    run_dir: Path = typer.Argument(..., help="A run directory written by seedtool run (run.json, steps.jsonl)."),
    out: Path = typer.Argument(..., help="The MCAP file to write (a new .mcap file: ros2 bag and Foxglove open it)."),
    ros_distro: str = typer.Option(None, "--ros-distro", help="Message definitions of jazzy or humble (default: "
                                   "$ROS_DISTRO, else jazzy)."),
    namespace: str = typer.Option(None, "--namespace", help="The robot's namespace (default: the run's own for "
                                  f"--robot ros2:NS, else {DEFAULT_NAMESPACE})."),
    as_json: bool = typer.Option(False, "--json", help="Print one JSON object instead of the summary."),
) -> None:
    """Write a run as a rosbag2 (MCAP storage) on epuck_ros2's topics: ps0..ps7, scan, cmd_vel, odom, /tf and
    /tf_static, the simulator's poses and supervisor (seedtool/pose, seedtool/status), and the controller's
    choice each step (seedtool/choice)."""
    from bridge.ros2 import distro_of, namespace_of, parse_spec

    if not run_dir.is_dir():
        raise UserError(f"{run_dir}: not a folder")
    if out.suffix != ".mcap":
        raise UserError(f"{out}: the name must end in .mcap")
    if out.exists() or out.is_symlink():
        raise UserError(f"{out}: exists; choose another name (a bag is never written over)")
    if not out.parent.is_dir():
        raise UserError(f"{out}: no folder {out.parent}")
    distro = distro_of(ros_distro).name
    if namespace is None:
        robot = str(read_header(run_dir).get("robot", ""))
        namespace = (parse_spec(robot.removeprefix("ros2").removeprefix(":"))["namespace"]
                     if robot == "ros2" or robot.startswith("ros2:") else DEFAULT_NAMESPACE)
    try:
        info = write_bag(run_dir, out, distro, namespace_of(namespace))
    except PermissionError as err:
        raise UserError(f"{out}: cannot write ({reason(err)})") from None
    if as_json:
        typer.echo(json.dumps(info))
        return
    typer.echo(f"{out}: {info['steps']} steps of {run_dir} as a rosbag2 ({distro}), {sum(info['topics'].values())} "
               f"messages on {len(info['topics'])} topics under {info['namespace']}")
