"""ROS 2 without ROS: epuck_ros2's robot interface on rmw_zenoh's key space (docs/ros2.md).

`Ros2Robot` (`--robot ros2:NAMESPACE`) drives any robot that speaks cyberbotics/epuck_ros2's topics under
`RMW_IMPLEMENTATION=rmw_zenoh_cpp` (a Pi-puck, a Webots e-puck, or `seedtool serve --ros2`); `Ros2Server`
(`seedtool serve --robot ROBOT --ros2 NAMESPACE`) puts any seedtool Robot behind those topics, so ROS 2
tools see it. No ROS installation is involved: a zenoh session, rmw_zenoh's key expressions, liveliness
tokens and attachments (rmw_zenoh docs/design.md), and CDR from rosbags' type store of the distribution.

rmw_zenoh's wire format, as its design document gives it (the tests check each field):

    data       <domain_id>/<fully qualified topic>/<type, DDS form>/<type hash>     (put, CDR payload)
    attachment int64 LE sequence number, int64 LE source timestamp (ns), 1 byte GID length (16), 16-byte GID
    node token @ros2_lv/<domain>/<zid>/<node id>/<node id>/NN/<enclave>/<namespace>/<node>
    entity     @ros2_lv/<domain>/<zid>/<node id>/<entity id>/<MP|MS|SS|SC>/<enclave>/<namespace>/<node>/
               <topic>/<type>/<type hash>/<qos>                       (names mangled: every '/' written '%')

The GID is rmw_zenoh's: the XXH3 128-bit hash of the entity's token, low half first. Humble has no type
hashes (REP-2016 came with Iron): its rmw_zenoh writes TypeHashNotSupported in their place.
"""

from __future__ import annotations

import dataclasses
import json
import logging
import math
import os
import struct
import threading
import time
from collections.abc import Callable
from functools import cache
from pathlib import Path
from typing import Any

import numpy as np
import zenoh

from bridge.sercom import steps_to_units, units_to_steps
from bridge.zenoh import (CONNECT_TIMEOUT_S, LINK_GRACE_S, REPLY_TIMEOUT_S, WHEEL_TIMEOUT_S, Guard, _callback,
                          _open, _Throttle, _zenoh_error, endpoints, make_config, served_world)
from seeds.errors import LinkLost, LinkRefused, UserError
from seeds.odometry import STEP_RAD
from seeds.robot import IR_PERIOD_S, N_IR, Observation, Robot, Status

log = logging.getLogger(__name__)

# --- rmw_zenoh (docs/design.md; rmw_zenoh_cpp/src/detail/liveliness_utils.cpp, qos.cpp) ---
ADMIN_SPACE = "@ros2_lv"  # a hermetic chunk: `*` and `**` never match it
HASH_PLACEHOLDER = "TypeHashNotSupported"  # what rmw_zenoh on a distribution without type hashes writes
NODE, PUBLISHER, SUBSCRIPTION = "NN", "MP", "MS"
GID_BYTES = 16
ATTACHMENT = struct.Struct("<qqB")  # sequence number, source timestamp, GID length; then the GID
RELIABLE, BEST_EFFORT = 1, 2  # rmw_qos_reliability_policy_e
TRANSIENT_LOCAL, VOLATILE = 1, 2  # rmw_qos_durability_policy_e
KEEP_LAST = 1  # rmw_qos_history_policy_e
DEFAULT_DEPTH = 42  # rmw_zenoh's default depth, left out of a token's QoS like every default
ROS2_CONFIG = Path(__file__).with_name("ros2_config.json5")  # rmw_zenoh's session defaults, with a 1 s lease
CONFIG_VARIABLE = "ZENOH_SESSION_CONFIG_URI"  # rmw_zenoh's own variable for a session's config
DOMAIN_VARIABLE = "ROS_DOMAIN_ID"
DISTRO_VARIABLE = "ROS_DISTRO"  # set by sourcing a ROS 2 installation
MAX_DOMAIN = 232  # ROS 2's highest domain id on Linux (ports of the DDS mapping); rmw_zenoh accepts it too


@dataclasses.dataclass(frozen=True)
class Distro:
    """What differs between ROS 2 distributions on rmw_zenoh: the type definitions (rosbags' store),
    whether keys carry type hashes, and rmw_zenoh's default durability (left out of a token's QoS)."""

    name: str
    store: str  # rosbags.typesys.Stores member
    hashed: bool
    durability: int


DISTROS = {  # the distributions tested here (docs/ros2.md)
    "jazzy": Distro("jazzy", "ROS2_JAZZY", True, VOLATILE),  # rmw_zenoh 0.2: qos.cpp's default VOLATILE
    "humble": Distro("humble", "ROS2_HUMBLE", False, TRANSIENT_LOCAL),  # rmw_zenoh 0.1 kept TRANSIENT_LOCAL
}
DEFAULT_DISTRO = "jazzy"

# --- cyberbotics/epuck_ros2, epuck_ros2_driver/src/driver.cpp and epuck_ros2_camera/src/camera.cpp ---
DRIVER_NODE = "epuck_driver"
DRIVER_PERIOD_S = 0.064  # PERIOD_MS: the driver's timer publishes every sensor each 64 ms
DRIVER_DEPTH = 1  # every topic at queue depth 1
WHEEL_DISTANCE = 0.05685  # DEFAULT_WHEEL_DISTANCE, m (its parameter wheel_distance)
WHEEL_RADIUS = 0.02  # DEFAULT_WHEEL_RADIUS, m (its parameter wheel_radius)
DRIVER_RAD_PER_STEP = 0.0068  # cmd_vel's wheel rad/s are divided by this to give the motors' steps/s ...
DRIVER_MAX_STEPS = 1108  # ... truncated, and clipped at +-1108
# INFRARED_TABLE: (distance m, raw IR) points the driver interpolates linearly (extrapolating past both ends)
INFRARED_TABLE = ((0.0, 4095.0), (0.005, 2133.33), (0.01, 1465.73), (0.015, 601.46), (0.02, 383.84),
                  (0.03, 234.93), (0.04, 158.03), (0.05, 120.0))
INFRARED_MIN_RANGE, INFRARED_MAX_RANGE = 0.009, 0.025  # a Range's min_range and max_range
INFRARED_FOV = math.radians(15)  # a Range's field_of_view
SENSOR_DIST_FROM_CENTER = 0.035  # m, where the ps frames sit on the body
SENSOR_ANGLES = tuple(math.radians(a) for a in (-15, -45, -90, -150, 150, 90, 45, 15))  # ps0..ps7
SCAN_ANGLES = (math.radians(-150), math.radians(150), math.radians(15))  # angle_min, angle_max, angle_increment
SCAN_SLOTS = {0: 3, 4: 2, 7: 1, 9: 0, 11: 7, 13: 6, 16: 5, 20: 4}  # scan ray -> ps sensor (ray 10 is the ToF's)
TOF_MAX_RANGE = 1.0
CAMERA_WIDTHS = (640, 320, 256, 128, 64)  # epuck_ros2_camera's `width` parameter; height = width * 3 / 4
CAMERA_FRAME = "pipuck_image_raw"
ODOM_FRAME, BASE_FRAME, LASER_FRAME = "odom", "base_link", "laser_scanner"

# --- seedtool's own extension, published by a served sim only (standard types, under the namespace) ---
STATUS_TOPIC = "seedtool/status"  # diagnostic_msgs/DiagnosticStatus: the supervisor's Status and the world
POSE_TOPIC = "seedtool/pose"  # geometry_msgs/PoseArray in frame "world": the robot, then its dummies
WORLD_FRAME = "world"
HOST_NODE = "seedtool"
FRAME_SLACK_S = 0.1  # a camera frame this much older than the reading still counts (10 fps: one frame)
_ADVANCE_S = IR_PERIOD_S - DRIVER_PERIOD_S / 2  # a step waits for a reading at least this much newer
_POLL_S = 0.05
ANSWER_WAIT_S = WHEEL_TIMEOUT_S  # our choice: how long a paced sim waits past its tick for the command that
# answers its last reading (Webots' synchronous mode, bounded by the watchdog): a host that answers every reading
# drives it lock-step whatever the machine's load; one silent for LEASE_S loses the lease and the sim runs on
ODOM_GAP = 8  # odom messages that may arrive past a missing one before it is given up for lost

TOPICS = {  # topic (relative to the namespace unless absolute) -> message type, as epuck_ros2 has them
    **{f"ps{k}": "sensor_msgs/msg/Range" for k in range(N_IR)},
    "scan": "sensor_msgs/msg/LaserScan",
    "odom": "nav_msgs/msg/Odometry",
    "/tf": "tf2_msgs/msg/TFMessage",
    "/tf_static": "tf2_msgs/msg/TFMessage",
    "image_raw": "sensor_msgs/msg/Image",
    "cmd_vel": "geometry_msgs/msg/Twist",
    "/clock": "rosgraph_msgs/msg/Clock",
    STATUS_TOPIC: "diagnostic_msgs/msg/DiagnosticStatus",
    POSE_TOPIC: "geometry_msgs/msg/PoseArray",
}
STATUS_FIELDS = tuple(f.name for f in dataclasses.fields(Status))


class BadPayload(ValueError):
    """A sample that is not what its topic says: not the type's CDR, a bad attachment."""


# --- types: rosbags' store of the distribution ---
def distro_of(name: str | None) -> Distro:
    """--ros-distro (else $ROS_DISTRO where it is one of ours, else jazzy), checked."""
    if name is None:
        name = os.environ.get(DISTRO_VARIABLE)
        name = name if name in DISTROS else DEFAULT_DISTRO
    if name not in DISTROS:
        raise UserError(f"--ros-distro {name}: expected one of {', '.join(DISTROS)}")
    return DISTROS[name]


def domain_of(value: int | str | None) -> int:
    """--domain-id (else $ROS_DOMAIN_ID, else 0), checked."""
    if value is None:
        value = os.environ.get(DOMAIN_VARIABLE) or 0
    try:
        domain = int(value)
    except ValueError:
        domain = -1
    if not 0 <= domain <= MAX_DOMAIN:
        raise UserError(f"ROS domain id {value!r}: expected 0-{MAX_DOMAIN} (--domain-id or ${DOMAIN_VARIABLE})")
    return domain


@cache
def types(distro: str) -> Types:
    return Types(DISTROS[distro])


class Types:
    """One distribution's message types: DDS names, type hashes, CDR both ways (rosbags)."""

    def __init__(self, distro: Distro) -> None:
        try:
            from rosbags.interfaces import Nodetype
            from rosbags.typesys import Stores, get_typestore
        except ImportError:
            raise UserError("ROS 2 needs the rosbags package: pip install 'seedtool[ros2]'") from None
        self.distro = distro
        self.store = get_typestore(getattr(Stores, distro.store))
        self._node = Nodetype
        self._hashes: dict[str, str] = {}

    @staticmethod
    def dds(msgtype: str) -> str:
        """'geometry_msgs/msg/Twist' -> 'geometry_msgs::msg::dds_::Twist_' (the type name as DDS declares it)."""
        package, kind, name = msgtype.split("/")
        return f"{package}::{kind}::dds_::{name}_"

    def hash(self, msgtype: str) -> str:
        if msgtype not in self._hashes:  # rosbags hashes the type's whole description each time
            self._hashes[msgtype] = self.store.hash_rihs01(msgtype) if self.distro.hashed else HASH_PLACEHOLDER
        return self._hashes[msgtype]

    def encode(self, msgtype: str, fields: dict) -> bytes:
        """CDR (with its encapsulation header) of the message `fields` describe; fields left out are zero."""
        return bytes(self.store.serialize_cdr(self.build(msgtype, fields), msgtype))

    def decode(self, msgtype: str, data: bytes) -> Any:
        """The message; BadPayload for bytes that are not its CDR (no encapsulation header, cut short, ...)."""
        try:
            return self.store.deserialize_cdr(data, msgtype)
        except Exception as err:  # rosbags raises SerdeError, struct.error, ... on hostile bytes
            raise BadPayload(f"not {msgtype} CDR ({' '.join(str(err).split())[:120]})") from None

    def build(self, msgtype: str, given: dict) -> Any:
        _, fields = self.store.fielddefs[msgtype]
        cls = self.store.types[msgtype]
        return cls(**{name: self._value(node, given.get(name)) for name, node in fields})

    def _value(self, node, given):
        kind, spec = node
        N = self._node
        if kind == N.NAME:
            return self.build(spec, given or {})
        if kind == N.BASE:
            base = spec[0]
            if base == "string":
                return "" if given is None else str(given)
            if base == "bool":
                return bool(given)
            return (float if base.startswith("float") else int)(given or 0)
        (sub_kind, sub_spec), length = spec
        if sub_kind == N.BASE and sub_spec[0] not in ("string", "bool"):
            count = length if kind == N.ARRAY else 0
            return np.asarray(np.zeros(count) if given is None else given, dtype=np.dtype(sub_spec[0]))
        items = list(given or ([None] * length if kind == N.ARRAY else []))
        return [self._value((sub_kind, sub_spec), item) for item in items]


# --- names, tokens, attachments ---
def namespace_of(text: str) -> str:
    """A ROS namespace without its leading and trailing '/' ('' for none); UserError unless each of its
    tokens is a ROS name (a letter or '_' first, then letters, digits, '_')."""
    ns = text.strip("/")
    for token in ns.split("/") if ns else ():
        if not (token and (token[0].isalpha() or token[0] == "_") and token.replace("_", "a").isalnum()
                and token.isascii()):
            raise UserError(f"ROS namespace {text!r}: each part must start with a letter or '_' and hold only "
                            "letters, digits and '_'")
    return ns


def qualified(namespace: str, topic: str) -> str:
    """A topic's fully qualified name: absolute ones as they are, relative ones under the namespace."""
    if topic.startswith("/"):
        return topic
    return f"/{namespace}/{topic}" if namespace else f"/{topic}"


def mangle(name: str) -> str:
    return name.replace("/", "%")


def topic_key(domain: int, fq_topic: str, dds: str, type_hash: str) -> str:
    return f"{domain}/{fq_topic.strip('/')}/{dds}/{type_hash}"


def qos_chunk(distro: Distro, *, depth: int, reliability: int = RELIABLE, durability: int = VOLATILE,
              history: int = KEEP_LAST) -> str:
    """rmw_zenoh's compact QoS (qos_to_keyexpr): reliability:durability:history,depth:deadline:lifespan:
    liveliness, each value left empty where it is rmw_zenoh's default (deadline, lifespan and liveliness
    always are here)."""
    def part(value, default):
        return "" if value == default else str(value)

    return (f"{part(reliability, RELIABLE)}:{part(durability, distro.durability)}:{part(history, KEEP_LAST)},"
            f"{part(depth, DEFAULT_DEPTH)}:,:,:,,")


def node_token(domain: int, zid: str, nid: int, namespace: str, node: str) -> str:
    return f"{ADMIN_SPACE}/{domain}/{zid}/{nid}/{nid}/{NODE}/%/{mangle('/' + namespace)}/{node}"


def entity_token(domain: int, zid: str, nid: int, eid: int, kind: str, namespace: str, node: str,
                 fq_topic: str, dds: str, type_hash: str, qos: str) -> str:
    return (f"{ADMIN_SPACE}/{domain}/{zid}/{nid}/{eid}/{kind}/%/{mangle('/' + namespace)}/{node}/"
            f"{mangle(fq_topic)}/{dds}/{type_hash}/{qos}")


def parse_token(key: str) -> dict | None:
    """A liveliness token's fields (None for one that is not rmw_zenoh's); names unmangled."""
    parts = key.split("/")
    if len(parts) not in (9, 13) or parts[0] != ADMIN_SPACE:
        return None
    fields = dict(zip(("domain", "zid", "nid", "id", "kind", "enclave", "namespace", "node"), parts[1:9]))
    if len(parts) == 13:
        fields |= {"topic": parts[9].replace("%", "/"), "type": parts[10], "hash": parts[11], "qos": parts[12]}
    return fields


def gid(token: str) -> bytes:
    """rmw_zenoh's GID of an entity: XXH3-128 of its liveliness token, low 64 bits first, each little-endian."""
    import xxhash

    return xxhash.xxh3_128(token.encode()).intdigest().to_bytes(GID_BYTES, "little")


def attachment(seq: int, stamp_ns: int, source: bytes) -> bytes:
    return ATTACHMENT.pack(seq, stamp_ns, len(source)) + source


def parse_attachment(data: bytes | None) -> tuple[int, int, bytes]:
    """(sequence number, source timestamp ns, publisher GID); BadPayload for anything else."""
    if data is None or len(data) != ATTACHMENT.size + GID_BYTES:
        raise BadPayload(f"an attachment of {0 if data is None else len(data)} bytes, not "
                         f"{ATTACHMENT.size + GID_BYTES} (sequence number, timestamp, GID)")
    seq, stamp, n = ATTACHMENT.unpack_from(data)
    if n != GID_BYTES:
        raise BadPayload(f"a GID of {n} bytes, not {GID_BYTES}")
    return seq, stamp, bytes(data[ATTACHMENT.size:])


# --- the IR: epuck_ros2's Range values and the raw scale ---
_DIST = np.array([d for d, _ in INFRARED_TABLE])
_RAW = np.array([r for _, r in INFRARED_TABLE])


def ir_to_range(raw) -> np.ndarray:
    """Raw IR -> the Range value epuck_ros2 publishes: its table interpolated, extrapolated past both ends
    along the end segments. (The driver itself sends a reading of exactly 4095 down the far segment, -0.995
    m; here it is 0 m, the table's first point. `range_to_ir` maps both back to 4095.)"""
    v = np.asarray(raw, dtype=float)
    i = np.clip(np.searchsorted(-_RAW, -v, side="right") - 1, 0, len(_RAW) - 2)
    return _DIST[i] + (v - _RAW[i]) * (_DIST[i + 1] - _DIST[i]) / (_RAW[i + 1] - _RAW[i])


def range_to_ir(distance) -> np.ndarray:
    """A Range value -> the raw IR reading it came from (the inverse of the driver's table, the same end
    segments), rounded and held within the sensor's 0..4095. Exact for every raw value 0..4095 through the
    message's float32 (tested)."""
    d = np.asarray(distance, dtype=float)
    i = np.clip(np.searchsorted(_DIST, d, side="right") - 1, 0, len(_DIST) - 2)
    raw = _RAW[i] + (d - _DIST[i]) * (_RAW[i + 1] - _RAW[i]) / (_DIST[i + 1] - _DIST[i])
    return np.clip(np.rint(np.nan_to_num(raw, nan=0.0)), 0, _RAW[0]).astype(int)


# --- wheels: cmd_vel both ways ---
def wheels_to_twist(left: float, right: float) -> dict:
    """Paper speed units -> the Twist that makes epuck_ros2's driver run the motors at those speeds: each
    wheel's steps/s (bridge.sercom.units_to_steps) as the driver's rad/s (steps x 0.0068), half a step
    further out, so the driver's truncation lands on the step whatever the float rounding."""
    w = [(s + math.copysign(0.5, s)) * DRIVER_RAD_PER_STEP if s else 0.0
         for s in (units_to_steps(left), units_to_steps(right))]
    return {"linear": {"x": WHEEL_RADIUS * (w[0] + w[1]) / 2},
            "angular": {"z": WHEEL_RADIUS * (w[1] - w[0]) / WHEEL_DISTANCE}}


def twist_to_steps(linear_x: float, angular_z: float) -> tuple[int, int]:
    """A Twist -> the motors' steps/s, as epuck_ros2's driver computes them (onCmdVelReceived)."""
    out = []
    for sign in (-1.0, 1.0):
        w = (2.0 * linear_x + sign * angular_z * WHEEL_DISTANCE) / (2.0 * WHEEL_RADIUS)
        steps = w / DRIVER_RAD_PER_STEP
        out.append(int(max(-DRIVER_MAX_STEPS, min(DRIVER_MAX_STEPS, math.trunc(steps) if math.isfinite(steps)
                                                  else 0))))
    return out[0], out[1]


def _stamp(ns: int) -> dict:
    return {"sec": ns // 1_000_000_000, "nanosec": ns % 1_000_000_000}


def _ns(stamp) -> int:
    return int(stamp.sec) * 1_000_000_000 + int(stamp.nanosec)


def _yaw_quaternion(yaw: float) -> dict:
    return {"z": math.sin(yaw / 2), "w": math.cos(yaw / 2)}


def _yaw(q) -> float:
    return math.atan2(2 * (q.w * q.z + q.x * q.y), 1 - 2 * (q.y * q.y + q.z * q.z))


# --- one node on the ROS graph ---
@dataclasses.dataclass
class _Publisher:
    key: str
    token: str
    gid: bytes
    msgtype: str
    zpub: Any
    seq: int = 0


class Node:
    """A ROS 2 node on a zenoh session, as rmw_zenoh makes one: its NN token, an MP token per publisher
    and an MS token per subscription, data on `topic_key`s with rmw_zenoh's attachment."""

    def __init__(self, session: zenoh.Session, distro: Distro, domain: int, namespace: str, name: str) -> None:
        self.session, self.distro, self.domain, self.namespace, self.name = session, distro, domain, namespace, name
        self.types = types(distro.name)
        self.zid = str(session.info.zid())
        self._next_id = 0
        self._decl: list = []
        self.token = node_token(domain, self.zid, 0, namespace, name)
        self._decl.append(session.liveliness().declare_token(self.token))

    def fq(self, topic: str) -> str:
        return qualified(self.namespace, topic)

    def _entity(self, kind: str, topic: str, qos: str) -> str:
        self._next_id += 1
        msgtype = TOPICS[topic]
        return entity_token(self.domain, self.zid, 0, self._next_id, kind, self.namespace, self.name, self.fq(topic),
                            self.types.dds(msgtype), self.types.hash(msgtype), qos)

    def key(self, topic: str) -> str:
        msgtype = TOPICS[topic]
        return topic_key(self.domain, self.fq(topic), self.types.dds(msgtype), self.types.hash(msgtype))

    def publisher(self, topic: str, *, depth: int = DRIVER_DEPTH, durability: int = VOLATILE,
                  reliability: int = RELIABLE, express: bool = False) -> _Publisher:
        """express: sent at once, not batched (a lone command); a reading's messages are batched, which on a
        busy machine took 0.2 ms for sixteen where sending each at once took 3 ms (measured, zenoh 1.10)."""
        token = self._entity(PUBLISHER, topic, qos_chunk(self.distro, depth=depth, durability=durability,
                                                         reliability=reliability))
        key = self.key(topic)
        if durability == TRANSIENT_LOCAL:  # late joiners get the cache, as rmw_zenoh's AdvancedPublisher gives it
            from zenoh import ext

            try:
                zpub = ext.declare_advanced_publisher(self.session, key, cache=ext.CacheConfig(max_samples=depth),
                                                      publisher_detection=True)
            except zenoh.ZError as err:  # e.g. a config without timestamping
                raise UserError(f"cannot publish {self.fq(topic)} transient-local: {_zenoh_error(err)}") from None
        else:  # our choice: block rather than drop (rmw_zenoh drops on congestion but for KEEP_ALL), so that no
            # reading's odom and no wheel command is lost on a busy machine
            zpub = self.session.declare_publisher(key, express=express,
                                                  congestion_control=zenoh.CongestionControl.BLOCK)
        self._decl += [zpub, self.session.liveliness().declare_token(token)]
        return _Publisher(key, token, gid(token), TOPICS[topic], zpub)

    def put(self, pub: _Publisher, fields: dict) -> None:
        pub.seq += 1  # rmw_zenoh numbers a publisher's messages from 1
        pub.zpub.put(self.types.encode(pub.msgtype, fields), attachment=attachment(pub.seq, time.time_ns(), pub.gid))

    def subscribe(self, topic: str, callback: Callable[[str, zenoh.Sample], None], *, depth: int = 10) -> str:
        """Declare a subscription (its MS token) and hear every sample on the topic whatever its type and
        hash (key `<domain>/<topic>/*/*`), so that a wrong one is seen, not missed: callback(topic, sample)."""
        token = self._entity(SUBSCRIPTION, topic, qos_chunk(self.distro, depth=depth))
        every = f"{self.domain}/{self.fq(topic).strip('/')}/*/*"
        self._decl += [self.session.declare_subscriber(every, _callback(lambda s, t=topic: callback(t, s))),
                       self.session.liveliness().declare_token(token)]
        return token

    def read(self, topic: str, sample: zenoh.Sample) -> tuple[Any, bytes, int]:
        """(message, publisher GID, sequence number) of a sample on `topic`; BadPayload for a wrong type, hash,
        attachment or CDR."""
        msgtype = TOPICS[topic]
        *_, dds, type_hash = str(sample.key_expr).split("/")
        if dds != self.types.dds(msgtype):
            raise BadPayload(f"{self.fq(topic)} carries {dds}, not {self.types.dds(msgtype)}")
        if type_hash != self.types.hash(msgtype):
            raise BadPayload(f"{self.fq(topic)} carries {dds} with type hash {type_hash}, but {self.distro.name}'s "
                             f"is {self.types.hash(msgtype)}: is the other side on another ROS 2 distribution "
                             "(--ros-distro)?")
        seq, _, source = parse_attachment(None if sample.attachment is None else sample.attachment.to_bytes())
        return self.types.decode(msgtype, sample.payload.to_bytes()), source, seq

    def undeclare(self) -> None:
        for d in reversed(self._decl):
            try:
                d.undeclare()
            except Exception:
                pass
        self._decl.clear()


def _ros2_config(config, role: str, listen, connect) -> zenoh.Config:
    """--zenoh-config, else $ZENOH_SESSION_CONFIG_URI (rmw_zenoh's), else the shipped ros2_config.json5."""
    config = config or os.environ.get(CONFIG_VARIABLE) or ROS2_CONFIG
    return make_config(config, role=role, listen=listen, connect=connect)


class _Graph:
    """The ROS graph a session sees: every rmw_zenoh entity token of the domain, kept up to date."""

    def __init__(self, session: zenoh.Session, domain: int, on_change: Callable[[str, dict, bool], None]) -> None:
        self.entities: dict[str, dict] = {}
        self._lock = threading.Lock()
        self._on_change = on_change
        self._sub = session.liveliness().declare_subscriber(f"{ADMIN_SPACE}/{domain}/**", _callback(self._on_token),
                                                            history=True)

    def _on_token(self, sample: zenoh.Sample) -> None:
        key = str(sample.key_expr)
        fields = parse_token(key)
        if fields is None or "topic" not in fields:
            return
        alive = sample.kind == zenoh.SampleKind.PUT
        with self._lock:
            if alive:
                self.entities[key] = fields
            else:
                self.entities.pop(key, None)
        self._on_change(key, fields, alive)

    def find(self, kind: str, fq_topic: str) -> dict[str, dict]:
        with self._lock:
            return {k: f for k, f in self.entities.items() if f["kind"] == kind and f["topic"] == fq_topic}


# --- the robot side: any Robot behind epuck_ros2's topics ---
class Ros2Server:
    """Serves one Robot as epuck_ros2 would: after every step of the robot (one control period) its reading
    on ps0..ps7, scan, odom and /tf, its camera on image_raw while someone subscribes; /tf_static once; a
    served sim also /clock (its time) and seedtool/status, seedtool/pose. cmd_vel drives it (the motors'
    steps/s as epuck_ros2 computes them).

    One host at a time: the first cmd_vel publisher whose commands come holds the robot (`Guard`, keyed
    by its GID); another one's commands are ignored, in one log line every few seconds, until the holder's
    token goes (motors stopped at once) or it has sent nothing for LEASE_S. The motors stop WHEEL_TIMEOUT_S
    after the holder's last command, on a cmd_vel that is not Twist CDR, and on close. A sim (`reset`
    given) starts paused at its start, is reset (a fresh episode) by the first command of a host other than
    the last one, starts running with that host's next command (its first decision, however long the host
    took to make it), and pauses when the host leaves or the supervisor says done.

    pace_s: the least wall time between two steps (a sim's clock; 0 for a robot that keeps its own). While a
    host holds a paced sim, each step also waits, ANSWER_WAIT_S at most, for the host's command that answers
    the last reading, as Webots waits for its controllers: the host drives it lock-step, as in process.
    """

    def __init__(self, robot: Robot, namespace: str, config=None, *, distro: Distro | None = None, domain: int = 0,
                 pace_s: float = 0.0, camera_width: int = CAMERA_WIDTHS[0], listen=None, connect=None,
                 reset: Callable[[], None] | None = None) -> None:
        if camera_width not in CAMERA_WIDTHS:
            raise UserError(f"--camera-width {camera_width}: epuck_ros2_camera takes {', '.join(map(str, CAMERA_WIDTHS))}")
        self.robot, self.namespace = robot, namespace_of(namespace)
        self.distro = distro or distro_of(None)
        types(self.distro.name)  # rosbags is there, before anything is opened
        self.pace_s, self.camera = pace_s, (camera_width, camera_width * 3 // 4)
        self._reset, self.sim = reset, reset is not None
        self.config = _ros2_config(config, "serve", listen, connect)
        self.done = threading.Event()
        self.error: BaseException | None = None
        self._lock = threading.Lock()
        self._closed = False
        self._running = not self.sim  # a real robot is stepped always; a sim while a host holds it
        self._last_holder: str | None = None
        self._armed = False  # a sim reset for a new host, waiting for its next command to start
        self._fresh: dict | None = None  # a reset sim's first reading, for the stepping thread to publish
        self._wake = threading.Event()
        self._answered = threading.Event()  # the holder's command came since the last reading went out
        self._cmd_publishers: dict[bytes, str] = {}  # GID -> token of each cmd_vel publisher
        self._throttle = _Throttle()
        self._odom = _OdomOut()
        self.session = _open(self.config, "serve")
        try:
            self.node = Node(self.session, self.distro, domain, self.namespace, DRIVER_NODE)
            self.guard = Guard(robot, self._lock, f"/{self.namespace}", done=self.done, closed=lambda: self._closed,
                               fail=self._fail)
            self._declare()
        except BaseException:
            self.done.set()
            self.session.close()
            raise
        self._stepper = threading.Thread(target=self._run, name=f"ros2-{self.namespace}", daemon=True)
        self._stepper.start()

    def _declare(self) -> None:
        n = self.node
        self._pubs = {topic: n.publisher(topic) for topic in (*(f"ps{k}" for k in range(N_IR)), "scan", "odom")}
        self._pubs["/tf"] = n.publisher("/tf", depth=100, express=True)  # tf2_ros's DynamicBroadcasterQoS
        self._pubs["image_raw"] = n.publisher("image_raw")
        if self.sim:
            self._pubs["/clock"] = n.publisher("/clock", depth=1, reliability=BEST_EFFORT)  # rclcpp's ClockQoS
            self._pubs[STATUS_TOPIC] = n.publisher(STATUS_TOPIC)
            self._pubs[POSE_TOPIC] = n.publisher(POSE_TOPIC)
        self._cmd_fq = n.fq("cmd_vel")
        self._image_fq = n.fq("image_raw")
        self.graph = _Graph(self.session, n.domain, self._on_token)
        n.subscribe("cmd_vel", self._on_cmd, depth=DRIVER_DEPTH)
        static = n.publisher("/tf_static", depth=1, durability=TRANSIENT_LOCAL)  # StaticBroadcasterQoS
        n.put(static, {"transforms": self._static_frames()})

    def _static_frames(self) -> list[dict]:
        stamp = _stamp(time.time_ns())
        frames = [{"header": {"stamp": stamp, "frame_id": BASE_FRAME}, "child_frame_id": LASER_FRAME,
                   "transform": {"rotation": {"w": 1.0}}}]
        for k, a in enumerate(SENSOR_ANGLES):
            frames.append({"header": {"stamp": stamp, "frame_id": BASE_FRAME}, "child_frame_id": f"ps{k}",
                           "transform": {"translation": {"x": SENSOR_DIST_FROM_CENTER * math.cos(a),
                                                         "y": SENSOR_DIST_FROM_CENTER * math.sin(a)},
                                         "rotation": _yaw_quaternion(a)}})
        return frames

    def ready_line(self) -> str:
        return json.dumps({"ros2": f"/{self.namespace}", "distro": self.distro.name, "domain": self.node.domain,
                           "node": self.node.token, "zid": self.node.zid, "listen": endpoints(self.config, "listen"),
                           "connect": endpoints(self.config, "connect")})

    # --- zenoh's threads ---
    def _on_token(self, key: str, fields: dict, alive: bool) -> None:
        if fields["kind"] != PUBLISHER or fields["topic"] != self._cmd_fq:
            return
        source = gid(key)
        if alive:
            self._cmd_publishers[source] = key
            return
        self._cmd_publishers.pop(source, None)
        if source.hex() == self.guard.holder:
            self.guard.halt(f"host {fields['node']} ({fields['zid']}) left")
            self.guard.release("it left")
            if self.sim:
                self._running = self._armed = False

    def _on_cmd(self, topic: str, sample: zenoh.Sample) -> None:
        try:
            _, _, source = parse_attachment(None if sample.attachment is None else sample.attachment.to_bytes())
        except BadPayload as err:
            self._throttle.warn("cmd_vel", f"robot /{self.namespace}: ignored a cmd_vel: {err}")
            return
        who = self._cmd_publishers.get(source, f"GID {source.hex()}")
        with self._lock:
            if self._closed or self.error is not None:
                return
            holder = self.guard.holder
            if holder not in (None, source.hex()) and not self.guard.expired(time.monotonic()):
                self._throttle.warn("second cmd_vel", f"robot /{self.namespace}: ignored cmd_vel from a second "
                                    f"publisher ({who}); another host drives it (one host at a time)")
                return
            try:
                msg, _, _ = self.node.read("cmd_vel", sample)
            except BadPayload as err:
                self._throttle.warn("bad cmd_vel", f"robot /{self.namespace}: motors stopped: a cmd_vel that is "
                                    f"not what it should be ({err})")
                bad = True
            else:
                bad = False
            try:
                if source.hex() != self._last_holder:
                    self._new_host(source.hex(), who)
                elif self._armed:  # a reset sim starts with its host's next command
                    self._armed, self._running = False, True
                self.guard.seen(source.hex())
                if bad:
                    self.guard.drive(0.0, 0.0)
                    return
                left, right = twist_to_steps(float(msg.linear.x), float(msg.angular.z))
                self.guard.drive(steps_to_units(left), steps_to_units(right))  # the robot clamps its own range
                self._answered.set()
            except Exception as err:
                self._fail(err)

    def _new_host(self, host: str, who: str) -> None:
        """A host other than the last takes the robot (under the lock): a sim starts a fresh episode."""
        log.info("robot /%s: driven by %s", self.namespace, who)
        self._last_holder = host
        self.guard.moving = False
        if self.sim:
            self._reset()
            self._fresh = self._snapshot(reset=True)  # the stepping thread publishes it
            self._running, self._armed = False, True
            self._wake.set()

    # --- the stepping thread: the robot under the lock, the network outside it ---
    def _run(self) -> None:
        """Step and publish. Nothing is published under the lock: zenoh's threads take it to hand over a
        command, and one held while a put waits for the network could stall the link that brings them."""
        next_tick = time.monotonic()
        try:
            while not self.done.is_set():
                with self._lock:
                    fresh, self._fresh = self._fresh, None
                if fresh is not None:
                    self._publish(fresh)
                if not self._running:  # a sim waits for a host, then a whole period after its start
                    self._wake.wait(_POLL_S)
                    self._wake.clear()
                    next_tick = time.monotonic() + self.pace_s
                    continue
                if self.pace_s > 0:
                    now = time.monotonic()
                    if next_tick > now and self.done.wait(next_tick - now):
                        break
                    if self.guard.holder is not None:  # the host's answer to the last reading is waited for
                        self._answered.wait(ANSWER_WAIT_S)
                    next_tick = max(next_tick, time.monotonic()) + self.pace_s
                if not self.sim:  # a real robot's step is the wait for its tick: commands come meanwhile
                    self.robot.step()
                with self._lock:
                    if self._closed or not self._running or self._fresh is not None:
                        continue
                    if self.sim:
                        self.robot.step()
                    reading = self._snapshot()
                    status = reading["status"]
                    if status is not None and status.done:
                        self.robot.drive(0.0, 0.0)
                        self.guard.moving = False
                        self._running = False  # the episode is over; the next host starts another
                    self._answered.clear()
                self._publish(reading)
        except BaseException as err:
            self._fail(err)

    def _snapshot(self, reset: bool = False) -> dict:
        """What one reading publishes, taken from the robot (under the lock)."""
        camera = bool(self.graph.find(SUBSCRIPTION, self._image_fq))  # as epuck_ros2_camera: while someone listens
        return {"obs": self.robot.read(), "status": self.robot.status(), "reset": reset,
                "poses": tuple(getattr(self.robot, "poses", None) or ()),
                "view": np.asarray(self.robot.look(), np.uint8) if camera else None}

    def _publish(self, reading: dict) -> None:
        """One reading on every topic, stamped with the robot's time (a sim's own clock; else the wall's)."""
        n, p = self.node, self._pubs
        obs = reading["obs"]
        if reading["reset"]:
            self._odom = _OdomOut()
        stamp_ns = round(obs.t * 1e9) if self.sim else time.time_ns()
        stamp = _stamp(stamp_ns)
        ranges = ir_to_range(obs.prox)
        if self.sim:
            n.put(p["/clock"], {"clock": stamp})
        for k in range(N_IR):
            n.put(p[f"ps{k}"], {"header": {"stamp": stamp, "frame_id": f"ps{k}"}, "radiation_type": 1,
                                "field_of_view": INFRARED_FOV, "min_range": INFRARED_MIN_RANGE,
                                "max_range": INFRARED_MAX_RANGE, "range": float(ranges[k])})
        rays = np.zeros(21, np.float32)
        for ray, k in SCAN_SLOTS.items():
            rays[ray] = (0.0 if ranges[k] > INFRARED_MAX_RANGE else ranges[k]) + SENSOR_DIST_FROM_CENTER
        n.put(p["scan"], {"header": {"stamp": stamp, "frame_id": LASER_FRAME}, "angle_min": SCAN_ANGLES[0],
                          "angle_max": SCAN_ANGLES[1], "angle_increment": SCAN_ANGLES[2], "scan_time": IR_PERIOD_S,
                          "range_min": INFRARED_MIN_RANGE + SENSOR_DIST_FROM_CENTER,
                          "range_max": TOF_MAX_RANGE + SENSOR_DIST_FROM_CENTER, "ranges": rays})
        if obs.odometry is not None:
            pose, v, omega = self._odom.update(obs.odometry, obs.t)
            n.put(p["odom"], {"header": {"stamp": stamp, "frame_id": ODOM_FRAME}, "child_frame_id": BASE_FRAME,
                              "pose": {"pose": {"position": {"x": pose[0], "y": pose[1]},
                                                "orientation": _yaw_quaternion(pose[2])}},
                              "twist": {"twist": {"linear": {"x": v}, "angular": {"z": omega}}}})
        if reading["view"] is not None:
            from bridge.mock_link import camera_frame
            from seeds.vision import EPUCK_CAMERA_FOV_RAD

            w, h = self.camera
            frame = camera_frame(reading["view"], w, h, EPUCK_CAMERA_FOV_RAD)
            n.put(p["image_raw"], {"header": {"stamp": stamp, "frame_id": CAMERA_FRAME}, "height": h, "width": w,
                                   "encoding": "rgb8", "step": 3 * w, "data": frame.reshape(-1)})
        if self.sim:
            status = reading["status"]
            world = getattr(getattr(self.robot, "world", None), "name", "")
            values = [] if status is None else [{"key": k, "value": json.dumps(getattr(status, k))}
                                                for k in STATUS_FIELDS]
            n.put(p[STATUS_TOPIC], {"level": 0, "name": "seedtool supervisor", "hardware_id": world,
                                    "message": "done" if status is not None and status.done else "running",
                                    "values": [{"key": "stamp", "value": str(stamp_ns)}, {"key": "world", "value": world},
                                               *values]})
            poses = reading["poses"]
            n.put(p[POSE_TOPIC], {"header": {"stamp": stamp, "frame_id": WORLD_FRAME},
                                  "poses": [{"position": {"x": x, "y": y}, "orientation": _yaw_quaternion(h)}
                                            for x, y, h in poses]})
        if obs.odometry is not None:  # last, and sent at once: it flushes the reading's batch
            n.put(p["/tf"], {"transforms": [{"header": {"stamp": stamp, "frame_id": ODOM_FRAME},
                                             "child_frame_id": BASE_FRAME,
                                             "transform": {"translation": {"x": pose[0], "y": pose[1]},
                                                           "rotation": _yaw_quaternion(pose[2])}}]})

    # --- life cycle ---
    def _fail(self, err: BaseException) -> None:
        if self.error is None:
            self.error = err
            log.error("robot /%s: %s", self.namespace, err)
        self.done.set()

    def close(self) -> None:
        """Stop the motors and leave the graph, within a bounded time even if a robot call never returns."""
        locked = self._lock.acquire(timeout=LINK_GRACE_S)
        try:
            if not self._closed:
                self._closed = True
                if locked:
                    try:
                        self.robot.drive(0.0, 0.0)
                    except Exception as err:
                        log.error("robot /%s: could not stop the motors: %s", self.namespace, err)
                else:
                    log.error("robot /%s: busy for %g s; leaving without stopping the motors", self.namespace,
                              LINK_GRACE_S)
        finally:
            if locked:
                self._lock.release()
        self.done.set()
        self._stepper.join(timeout=LINK_GRACE_S)
        self.guard.join(timeout=LINK_GRACE_S)
        self.node.undeclare()
        self.session.close()

    def __enter__(self) -> Ros2Server:
        return self

    def __exit__(self, *exc) -> None:
        self.close()


class _OdomOut:
    """The served robot's odometry as epuck_ros2 publishes it: the wheels' steps since the last reading as
    the speed (v, omega) over the time between the readings, with the driver's wheel radius and distance,
    and the pose they integrate to (each change an arc at its mid heading)."""

    def __init__(self) -> None:
        self.pose = (0.0, 0.0, 0.0)
        self._last: tuple[tuple[int, int], float] | None = None

    def update(self, steps: tuple[int, int], t: float) -> tuple[tuple[float, float, float], float, float]:
        v = omega = 0.0
        if self._last is not None and t > self._last[1]:
            (l0, r0), t0 = self._last
            dl, dr = ((steps[0] - l0) * STEP_RAD * WHEEL_RADIUS, (steps[1] - r0) * STEP_RAD * WHEEL_RADIUS)
            dt = t - t0
            v, omega = (dl + dr) / 2 / dt, (dr - dl) / WHEEL_DISTANCE / dt
            x, y, h = self.pose
            mid = h + omega * dt / 2
            self.pose = (x + v * dt * math.cos(mid), y + v * dt * math.sin(mid), h + omega * dt)
        self._last = ((int(steps[0]), int(steps[1])), t)
        return self.pose, v, omega


# --- the host side: a Robot over ROS 2 ---
@dataclasses.dataclass(frozen=True)
class _Reading:
    stamp_ns: int
    prox: tuple[int, ...]
    steps: tuple[float, float]  # cumulative wheel steps, from odom
    status: Status | None
    poses: tuple | None


class Ros2Robot:
    """A `Robot` driven over ROS 2 (implements seeds.robot.Robot): reads ps0..ps7 (mapped back onto the raw
    IR scale, `range_to_ir`), odom (the wheels' steps it integrates back to) and image_raw (cut to the
    paper's 15 x 3 view by seeds.vision.paper_view), writes cmd_vel. One reading is the ps0..ps7 and odom
    of one stamp; `step()` waits for a reading one control period newer (a real epuck_ros2 publishes every
    64 ms; a served robot after each of its steps). A served sim's supervisor and poses come from
    seedtool/status and seedtool/pose, so `status()`, `pose`, `poses` and `world` work as for a sim.

    Refused (LinkRefused, exit 3) when another node publishes on the robot's cmd_vel, or a sample arrives
    with another type hash than the distribution's, or from a second publisher of a sensor topic; LinkLost
    for a payload that is not the type's CDR and for a robot silent LINK_GRACE_S.
    """

    def __init__(self, namespace: str, config=None, *, distro: Distro | None = None, domain: int | None = None,
                 listen=None, connect=None, connect_timeout: float = CONNECT_TIMEOUT_S,
                 grace: float = LINK_GRACE_S) -> None:
        self.namespace = namespace_of(namespace)
        self.name = f"/{self.namespace}"
        self.distro = distro or distro_of(None)
        types(self.distro.name)
        self.grace = grace
        self._cfg = _ros2_config(config, "host", listen, connect)
        self._cond = threading.Condition()
        self._pending: dict[int, dict] = {}
        self._latest: _Reading | None = None
        self._frame: tuple[int, np.ndarray] | None = None
        self._sources: dict[str, bytes] = {}  # topic -> the GID of its one publisher
        self._problem: BaseException | None = None
        self._odom: tuple[int, float, float] | None = None  # (stamp, left, right) cumulative
        self._odom_in: dict[int, tuple[int, Any]] = {}  # sequence number -> (stamp, odom) not yet taken
        self._odom_next: int | None = None
        self._closed = False
        self._obs: Observation | None = None
        self._reading: _Reading | None = None
        self._t0: int | None = None
        self._base = (0.0, 0.0)
        self._world = None
        self._world_name: str | None = None
        self._session = _open(self._cfg, "host")
        try:
            self._open(domain_of(domain), connect_timeout)
        except BaseException:
            self._session.close()
            raise

    def _open(self, domain: int, connect_timeout: float) -> None:
        n = self.node = Node(self._session, self.distro, domain, self.namespace, HOST_NODE)
        self._fq = {topic: n.fq(topic) for topic in TOPICS}
        self.graph = _Graph(self._session, domain, self._on_token)
        self._sensors = (*(f"ps{k}" for k in range(N_IR)), "odom")
        deadline = time.monotonic() + connect_timeout
        while not all(self.graph.find(PUBLISHER, self._fq[t]) for t in self._sensors):
            if time.monotonic() >= deadline:
                raise LinkLost(f"no robot publishes {self._fq['ps0']}..ps7 and {self._fq['odom']} on ROS domain "
                               f"{domain} after {connect_timeout:g} s (is epuck_ros2 or `seedtool serve --ros2 "
                               f"{self.namespace}` running, and does the zenoh config reach its router? connect = "
                               f"{endpoints(self._cfg, 'connect')})")
            time.sleep(_POLL_S)
        self.sim = bool(self.graph.find(PUBLISHER, self._fq[STATUS_TOPIC]))
        self._wait = self._sensors + ((STATUS_TOPIC, POSE_TOPIC) if self.sim else ())
        self._camera = bool(self.graph.find(PUBLISHER, self._fq["image_raw"]))
        for topic in (*self._wait, "image_raw"):
            n.subscribe(topic, self._on_sample)
        self._cmd = n.publisher("cmd_vel", depth=DRIVER_DEPTH, express=True)
        self._on_token("", {}, True)  # a cmd_vel publisher that was there before this one
        self._check()
        # the first command takes the robot (a served sim starts a fresh episode); resent until a reading comes
        while True:
            self.drive(0.0, 0.0)
            with self._cond:
                self._cond.wait_for(lambda: self._latest is not None or self._problem is not None, REPLY_TIMEOUT_S)
            self._check()
            if self._latest is not None:
                break
            if time.monotonic() >= deadline + self.grace:
                raise LinkLost(f"robot {self.name} sends no reading (its topics are there, but no ps0..ps7 and odom "
                               f"of one stamp came within {connect_timeout + self.grace:g} s)")
        self._take(self._latest)

    # --- zenoh's threads ---
    def _on_token(self, key: str, fields: dict, alive: bool) -> None:
        if not alive or self._problem is not None or not hasattr(self, "graph"):
            return  # (the tokens already there are looked at once the graph is up)
        others = [f for f in self.graph.find(PUBLISHER, self._fq["cmd_vel"]).values() if f["zid"] != self.node.zid]
        if others:
            f = others[0]
            self._refuse(LinkRefused(f"robot {self.name}: another node publishes on {self._fq['cmd_vel']} (node "
                                     f"{f['node']}, zenoh session {f['zid']}); one host drives a robot at a time"))

    def _refuse(self, err: BaseException) -> None:
        with self._cond:
            if self._problem is None:
                self._problem = err
            self._cond.notify_all()

    def _on_sample(self, topic: str, sample: zenoh.Sample) -> None:
        try:
            msg, source, seq = self.node.read(topic, sample)
        except BadPayload as err:
            if "type hash" in str(err) or "carries" in str(err):
                self._refuse(LinkRefused(f"robot {self.name}: {err}"))
            else:
                self._refuse(LinkLost(f"robot {self.name}: {self._fq[topic]}: {err}"))
            return
        known = self._sources.setdefault(topic, source)
        if known != source:
            self._refuse(LinkRefused(f"robot {self.name}: a second publisher on {self._fq[topic]} (GID "
                                     f"{source.hex()}, the robot's is {known.hex()}): another process answers "
                                     "in its name, or the robot was started again"))
            return
        if topic == "image_raw":
            self._on_image(msg)
            return
        if topic == STATUS_TOPIC:  # a DiagnosticStatus has no header: its reading's stamp is among its values
            self._world_name = msg.hardware_id
            values = {kv.key: kv.value for kv in msg.values}
            if not values.get("stamp", "").isdigit():
                self._refuse(LinkLost(f"robot {self.name}: {self._fq[topic]}: no stamp among its values"))
                return
            stamp = int(values["stamp"])
        else:
            stamp = _ns(msg.header.stamp)
        with self._cond:
            if topic == "odom":
                self._odom_in[seq] = (stamp, msg)
                self._integrate()
                return
            parts = self._pending.setdefault(stamp, {})
            if topic == STATUS_TOPIC:
                parts["status"] = _status_of(msg)
            elif topic == POSE_TOPIC:
                parts["poses"] = tuple((p.position.x, p.position.y, _yaw(p.orientation)) for p in msg.poses)
            else:
                parts[topic] = int(range_to_ir(float(msg.range)))
            self._complete(stamp)

    def _complete(self, stamp: int) -> None:
        """The reading of `stamp` is the latest once every part of it is in (under the lock)."""
        parts = self._pending.get(stamp, {})
        if all(t in parts for t in self._parts()):
            self._latest = _Reading(stamp, tuple(parts[f"ps{k}"] for k in range(N_IR)), parts["odom"],
                                    parts.get("status"), parts.get("poses"))
            for old in [old for old in self._pending if old <= stamp]:
                del self._pending[old]
            self._cond.notify_all()

    def _integrate(self) -> None:
        """Take odom messages in their sequence numbers' order (zenoh may hand two on different threads, or
        over the router and a direct link at once); one missing for ODOM_GAP messages is given up."""
        if self._odom_next is None or self._odom_next not in self._odom_in and len(self._odom_in) > ODOM_GAP:
            self._odom_next = min(self._odom_in)
        for old in [seq for seq in self._odom_in if seq < self._odom_next]:
            del self._odom_in[old]  # a duplicate
        while self._odom_next in self._odom_in:
            stamp, msg = self._odom_in.pop(self._odom_next)
            self._odom_next += 1
            self._pending.setdefault(stamp, {})["odom"] = self._odometry(stamp, msg)
            self._complete(stamp)

    def _parts(self) -> tuple[str, ...]:
        return (*(f"ps{k}" for k in range(N_IR)), "odom", *(("status", "poses") if self.sim else ()))

    def _odometry(self, stamp: int, msg) -> tuple[float, float]:
        """Cumulative wheel steps: each odom's speed over the time since the previous one, undone with the
        driver's wheel radius and distance (the steps the driver computed it from)."""
        v, omega = float(msg.twist.twist.linear.x), float(msg.twist.twist.angular.z)
        left = right = 0.0
        if self._odom is not None:
            last, left, right = self._odom
            dt = (stamp - last) / 1e9
            if dt > 0:
                k = dt / (WHEEL_RADIUS * STEP_RAD)
                left += (v - omega * WHEEL_DISTANCE / 2) * k
                right += (v + omega * WHEEL_DISTANCE / 2) * k
        self._odom = (stamp, left, right)
        return left, right

    def _on_image(self, msg) -> None:
        if msg.encoding != "rgb8" or msg.step != 3 * msg.width or len(msg.data) != msg.height * msg.step:
            self._refuse(LinkLost(f"robot {self.name}: {self._fq['image_raw']}: a {msg.encoding} image of "
                                  f"{msg.width} x {msg.height}, not rgb8 (epuck_ros2_camera's)"))
            return
        frame = np.asarray(msg.data, np.uint8).reshape(msg.height, msg.width, 3)
        with self._cond:
            self._frame = (_ns(msg.header.stamp), frame)
            self._cond.notify_all()

    # --- Robot ---
    def _check(self) -> None:
        if self._problem is not None:
            raise self._problem
        if self._closed:
            raise LinkLost(f"robot {self.name}: the ROS 2 link is closed")

    def _take(self, reading: _Reading) -> None:
        if self._t0 is None:
            self._t0, self._base = reading.stamp_ns, reading.steps
        steps = (round(reading.steps[0] - self._base[0]), round(reading.steps[1] - self._base[1]))
        self._reading = reading
        self._obs = Observation(round((reading.stamp_ns - self._t0) / 1e9, 9), reading.prox, steps)

    def read(self) -> Observation:
        self._check()
        return self._obs

    def look(self) -> np.ndarray:
        """The camera frame of this reading (one at most FRAME_SLACK_S older), as the paper's 15 x 3 view; a
        robot without a camera node gives dark frames (the marker is never seen)."""
        from seeds.vision import CAMERA_HEIGHT, CAMERA_WIDTH, EPUCK_CAMERA_FOV_RAD, paper_view

        self._check()
        if not self._camera:
            return np.zeros((CAMERA_HEIGHT, CAMERA_WIDTH, 3), np.uint8)
        oldest = self._reading.stamp_ns - round(FRAME_SLACK_S * 1e9)
        with self._cond:
            if not self._cond.wait_for(lambda: (self._frame is not None and self._frame[0] >= oldest)
                                       or self._problem is not None, self.grace):
                raise LinkLost(f"robot {self.name}: no frame on {self._fq['image_raw']} for {self.grace:g} s")
        self._check()
        return paper_view(self._frame[1], EPUCK_CAMERA_FOV_RAD)

    def drive(self, left: float, right: float) -> None:
        if not self._closed:
            self.node.put(self._cmd, wheels_to_twist(left, right))

    def step(self) -> None:
        """Wait for the reading one control period on (the newest one if several came meanwhile)."""
        self._check()
        due = self._reading.stamp_ns + round(_ADVANCE_S * 1e9)
        with self._cond:
            if not self._cond.wait_for(lambda: self._latest.stamp_ns >= due or self._problem is not None, self.grace):
                gone = not all(self.graph.find(PUBLISHER, self._fq[t]) for t in self._sensors)
                raise LinkLost(f"robot {self.name} " + ("left the ROS graph (its publishers' tokens went)" if gone
                               else "went silent") + f": no new reading for {self.grace:g} s")
            reading = self._latest
        self._check()
        self._take(reading)

    def status(self) -> Status | None:
        return self._reading.status if self._reading is not None else None

    @property
    def pose(self) -> tuple[float, float, float]:
        """A served sim's pose at this reading; an AttributeError for other robots."""
        if self._reading is None or not self._reading.poses:
            raise AttributeError(f"robot {self.name} sends no pose")
        return self._reading.poses[0]

    @property
    def poses(self) -> tuple[tuple[float, float, float], ...]:
        return (self.pose, *self._reading.poses[1:])

    @property
    def world(self):
        """A served sim's world, loaded here by the name its status gives; an AttributeError otherwise."""
        if self._world is None:
            self._world = served_world(self._world_name, self.name)
        return self._world

    def close(self) -> None:
        """Stop the motors (a zero cmd_vel; the robot side also stops when this node's token goes) and leave."""
        if self._closed:
            return
        try:
            self.drive(0.0, 0.0)
        finally:
            self._closed = True
            self.node.undeclare()
            self._session.close()

    def __enter__(self) -> Ros2Robot:
        return self

    def __exit__(self, *exc) -> None:
        self.close()


def _status_of(msg) -> Status | None:
    """A seedtool/status message -> the supervisor's Status (None without one, or for a real robot)."""
    if msg is None:
        return None
    values = {kv.key: kv.value for kv in msg.values}
    if not all(k in values for k in STATUS_FIELDS):
        return None
    return Status(**{k: json.loads(values[k]) for k in STATUS_FIELDS})


def parse_spec(target: str) -> dict:
    """What follows `ros2:` in `ros2:[NAMESPACE][,distro=D][,domain=N]` -> Ros2Robot keyword arguments."""
    namespace, *options = target.split(",")
    kw: dict = {"namespace": namespace_of(namespace)}
    for option in options:
        key, _, value = option.partition("=")
        if key == "distro":
            kw["distro"] = distro_of(value)
        elif key == "domain":
            kw["domain"] = domain_of(value)
        else:
            raise UserError(f"ros2:{target}: unknown option {option!r}; expected distro=NAME or domain=N")
    return kw
