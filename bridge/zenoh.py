"""Robots on zenoh: `RobotServer`/`serve` put any `Robot` on the network, `ZenohRobot` drives one from elsewhere.

Key space, one per robot, under `seedtool/@v1/robots/<name>/` (docs/zenoh.md has the payloads):

    alive               liveliness token of the robot side
    hosts/<zid>         liveliness token of each host driving it
    cmd/lease           queryable: a host takes the robot (one host at a time) and gets its lease
    sensors/proximity   queryable (a fresh reading) and publication (every reading the robot side takes)
    camera              queryable: one RGB frame
    cmd/wheels          subscription: wheel speeds in the paper's units
    cmd/step            queryable: advance one control period, reply with the new reading and Status
    status              queryable and publication (after every step): the supervisor's Status, or nil
    info                queryable: what the robot is and how it is served

Stepping: the host's `step()` is a request carrying the latest wheel command; the robot side applies
it, calls its robot's `step()` and replies with the next reading. A sim therefore runs lock-step, as
fast as the host decides (or paced to the wall clock with `pace_s`); a real e-puck's `step()` waits
for its own next 192 ms tick, so the same host loop runs in real time.

Safety: the robot side stops the motors WHEEL_TIMEOUT_S after the last wheel command, at once when the
driving host's liveliness token disappears, and when it shuts down (Ctrl-C included). The host side
raises LinkLost when the robot's token is gone or it stops answering for LINK_GRACE_S.

One host at a time, and only the robot answers: a host takes the robot with `cmd/lease` and sends the
lease with every request that reads or drives it; another host is refused (LinkRefused, naming the
holder) until the lease ends, LEASE_S after the holder's last request or at once when its token goes.
A served sim is reset only when a host other than the last one takes it, so the holder's episode is
never reset under it; a holder whose lease ended and was taken meanwhile is refused, never spliced into
another episode. The host binds to the zenoh session that answered its first `info` and ends the link
(LinkRefused) on a reply from any other session.
"""

from __future__ import annotations

import contextlib
import dataclasses
import json
import logging
import math
import os
import re
import secrets
import threading
import time
from collections.abc import Callable
from pathlib import Path
from typing import Any

import msgpack
import numpy as np
import zenoh
from zenoh.handlers import Callback

from seeds.errors import LinkLost, LinkRefused, UserError
from seeds.files import FileRefused, read_bounded
from seeds.robot import IR_PERIOD_S, MOTOR_WATCHDOG_S, N_IR, Observation, Robot, Status

KEY_ROOT = "seedtool/@v1/robots"  # "@v1" is a verbatim chunk: `robots/**` never matches a future @v2
DEFAULT_CONFIG = Path(__file__).with_name("zenoh_config.json5")
USRPWD_CONFIG = Path(__file__).with_name("zenoh_usrpwd.json5")
SHIPPED_CONFIGS = {"loopback": DEFAULT_CONFIG, "usrpwd": USRPWD_CONFIG}  # --zenoh-config NAME (docs/zenoh.md)
MAX_CREDENTIALS_BYTES = 64 * 1024  # our choice: a credentials file of a thousand users fits in a tenth of this
ENCODING = zenoh.Encoding("application/msgpack")

WHEEL_TIMEOUT_S = MOTOR_WATCHDOG_S  # wall-clock time on the robot side
LINK_GRACE_S = 3.0  # issue 6 "a few seconds": how long a host waits for a lost robot to come back
REPLY_TIMEOUT_S = 1.0  # one request's deadline; requests are retried (idempotently) within LINK_GRACE_S
CONNECT_TIMEOUT_S = 5.0  # how long a new ZenohRobot waits for its robot's liveliness token
LEASE_S = WHEEL_TIMEOUT_S  # our choice: a host's lease ends when the watchdog would stop its motors
LEASE_BYTES = 16  # random bytes of a lease token
_WATCHDOG_POLL_S = 0.02  # how often the robot side's watchdog looks at the time of the last wheel command
_RETRY_PAUSE_S = 0.05  # between a request nobody answered and its retry
MAX_REQUEST_BYTES = 4096  # our choice: a wheel command or step request is ~60 bytes; a larger one is refused unread
MAX_HOST_ID = 64  # characters of the host id a step request carries (a zenoh id is 32 hex digits)
LOG_EVERY_S = 5.0  # a kind of bad request is logged in one line at most this often, with a count of the rest

_NAME = re.compile(r"[A-Za-z0-9][A-Za-z0-9_.-]*")
_MODE_BY_ROLE = {"serve": "peer", "host": "client"}

log = logging.getLogger(__name__)


SUFFIXES = {  # what -> key under seedtool/@v1/robots/<name>/
    "alive": "alive",
    "hosts": "hosts/*",
    "proximity": "sensors/proximity",
    "camera": "camera",
    "wheels": "cmd/wheels",
    "step": "cmd/step",
    "lease": "cmd/lease",
    "status": "status",
    "info": "info",
}
_QUERYABLES = ("proximity", "camera", "step", "status", "info", "lease")
_LEASED = ("proximity", "camera", "step")  # the requests (and cmd/wheels) that only the lease holder may make


@dataclasses.dataclass(frozen=True)
class Keys:
    """The key expressions of one robot: `Keys("epuck-3")["step"]` is `seedtool/@v1/robots/epuck-3/cmd/step`."""

    name: str

    def __post_init__(self) -> None:
        if not _NAME.fullmatch(self.name):
            raise UserError(f"robot name {self.name!r}: use letters, digits, '.', '_' and '-' (one key chunk)")

    @property
    def root(self) -> str:
        return f"{KEY_ROOT}/{self.name}"

    def __getitem__(self, what: str) -> str:
        return f"{self.root}/{SUFFIXES[what]}"

    def host(self, zid: str) -> str:
        return f"{self.root}/hosts/{zid}"


def pack(obj: Any) -> bytes:
    return msgpack.packb(obj, use_bin_type=True)


def unpack(data: bytes) -> Any:
    return msgpack.unpackb(data, raw=False)


class BadRequest(ValueError):
    """A request or wheel command the robot side refuses: not msgpack, the wrong shape, absurd values."""


class Refused(Exception):
    """A request from a host that does not hold the robot's lease."""


def _request(data: bytes | None) -> dict:
    """A request's payload as a map ({} for none); BadRequest for anything else, never more work than its size."""
    if not data:
        return {}
    if len(data) > MAX_REQUEST_BYTES:
        raise BadRequest(f"{len(data)} bytes is above the limit of {MAX_REQUEST_BYTES}")
    try:
        msg = msgpack.unpackb(data, raw=False, max_str_len=MAX_REQUEST_BYTES, max_bin_len=MAX_REQUEST_BYTES,
                              max_array_len=64, max_map_len=64)
    except Exception as err:  # whatever the unpacker raises on hostile bytes
        raise BadRequest(f"not msgpack ({type(err).__name__})") from None
    if not isinstance(msg, dict):
        raise BadRequest(f"expected a map, got {type(msg).__name__}")
    return msg


class _Throttle:
    """One log line per kind of message at most every `every_s`; the next one says how many were skipped."""

    def __init__(self, every_s: float = LOG_EVERY_S) -> None:
        self.every_s = every_s
        self._last: dict[str, float] = {}
        self._skipped: dict[str, int] = {}
        self._lock = threading.Lock()

    def warn(self, kind: str, message: str) -> None:
        now = time.monotonic()
        with self._lock:
            if now - self._last.get(kind, -math.inf) < self.every_s:
                self._skipped[kind] = self._skipped.get(kind, 0) + 1
                return
            self._last[kind] = now
            skipped = self._skipped.pop(kind, 0)
        log.warning("%s%s", message, f" (and {skipped} more since the last such line)" if skipped else "")


def make_config(
    config: str | Path | zenoh.Config | None,
    *,
    role: str,
    listen: list[str] | None = None,
    connect: list[str] | None = None,
) -> zenoh.Config:
    """A zenoh Config: the user's file (or Config; else the file $ZENOH_CONFIG names) as it is, else a
    shipped one (the default, or one of SHIPPED_CONFIGS by name) in the role's mode ("serve" = peer,
    "host" = client); `listen` / `connect` endpoints replace the file's. A user/password section with a
    credentials file and no user gets its user and password from the file (`_credentials`)."""
    where = "--zenoh-config"
    if config is None and os.environ.get("ZENOH_CONFIG"):
        config, where = os.environ["ZENOH_CONFIG"], "ZENOH_CONFIG="
    if isinstance(config, zenoh.Config):
        cfg = config
    else:
        path = DEFAULT_CONFIG if config is None else SHIPPED_CONFIGS.get(str(config), Path(config))
        shown = f"{where}{'' if where.endswith('=') else ' '}{config if config is not None else path}"
        if not path.is_file():
            raise UserError(f"{shown}: no such file")
        try:
            cfg = zenoh.Config.from_file(str(path))
        except Exception as err:  # zenoh raises a bare ZError with the parser's message
            raise UserError(f"{shown}: {_zenoh_error(err)}") from None
        if path in SHIPPED_CONFIGS.values():
            cfg.insert_json5("mode", json.dumps(_MODE_BY_ROLE[role]))
        _credentials(cfg, shown)
    for key, eps in (("listen/endpoints", listen), ("connect/endpoints", connect)):
        if eps:
            try:
                cfg.insert_json5(key, json.dumps(list(eps)))
            except Exception as err:
                raise UserError(f"--{key.split('/')[0]} {' '.join(eps)}: {_zenoh_error(err)}") from None
    return cfg


def _credentials(cfg: zenoh.Config, shown: str) -> None:
    """Complete the config's user/password authentication from its credentials file (zenoh's dictionary:
    `user:password` lines): `~` expanded, and, where the config names no user, this node's own user and
    password from the file's first line. UserError for a file that is missing, readable by other users,
    or without such a line."""
    auth = json.loads(cfg.get_json("transport/auth/usrpwd"))
    if not auth.get("dictionary_file"):
        return
    path = Path(auth["dictionary_file"]).expanduser()
    try:
        mode = path.stat().st_mode
    except OSError as err:
        raise UserError(f"{shown}: credentials file {path}: {err.strerror}; make it with `mkdir -p {path.parent} && "
                        f"umask 077 && echo \"$USER:$(openssl rand -hex 16)\" > {path}` (docs/zenoh.md)") from None
    if mode & 0o077:
        raise UserError(f"{shown}: credentials file {path} can be read by other users (mode {mode & 0o777:o}); "
                        f"chmod 600 {path}")
    cfg.insert_json5("transport/auth/usrpwd/dictionary_file", json.dumps(str(path)))
    if auth.get("user") is None and auth.get("password") is None:
        try:
            first = read_bounded(path, MAX_CREDENTIALS_BYTES).decode("utf-8").splitlines()[:1]
        except (FileRefused, UnicodeDecodeError) as err:
            raise UserError(f"{shown}: credentials file {path}: {getattr(err, 'problem', 'not UTF-8')}") from None
        user, sep, password = (first[0] if first else "").partition(":")
        if not (sep and user and password):
            raise UserError(f"{shown}: credentials file {path}: its first line is not user:password")
        cfg.insert_json5("transport/auth/usrpwd/user", json.dumps(user))
        cfg.insert_json5("transport/auth/usrpwd/password", json.dumps(password))


def _zenoh_error(err: Exception) -> str:
    """zenoh's message in one line, without the Rust source locations it carries; a JSON5 syntax error's
    caret diagram as the place and what was expected there."""
    text = re.sub(r"\s*at /\S+?\.rs:\d+\.?", "", str(err))
    m = re.search(r'msg: "(.*?)"', text)
    if m:
        return m.group(1)
    where, what = re.search(r"-->\s*(\d+):(\d+)", text), re.search(r"^\s*=\s*(.+)$", text, re.M)
    if where and what:
        return f"line {where[1]}, column {where[2]}: {what[1].strip()}"
    return " ".join(text.split())


def endpoints(cfg: zenoh.Config, key: str) -> list[str]:
    """A config's endpoints for its own mode (`key` is "listen" or "connect")."""
    value = json.loads(cfg.get_json(f"{key}/endpoints"))
    return value.get(json.loads(cfg.get_json("mode")), []) if isinstance(value, dict) else value


def _open(cfg: zenoh.Config, role: str) -> zenoh.Session:
    try:
        return zenoh.open(cfg)
    except Exception as err:
        what = (f"cannot open a zenoh session (listen {endpoints(cfg, 'listen')}, connect {endpoints(cfg, 'connect')}): "
                f"{_zenoh_error(err)}")
        if role == "serve":  # e.g. the port is taken: another robot served here needs its own --listen
            raise UserError(what) from None
        raise LinkLost(f"{what} (is a robot served there?)") from None


def _callback(fn: Callable[[Any], None]) -> Callback:
    # Run on zenoh's own thread: no extra Python thread, which would keep the interpreter from exiting.
    return Callback(fn, indirect=False)


def _replier(reply: zenoh.Reply) -> str | None:
    """The zenoh session a reply came from."""
    rid = reply.replier_id
    return None if rid is None else str(rid.zid)


def _repliers(replies) -> set[str]:
    """The sessions that answered a query (error replies and zenoh's own timeouts left out)."""
    return {zid for reply in replies if reply.ok is not None and (zid := _replier(reply)) is not None}


def _status_dict(status: Status | None) -> dict | None:
    return None if status is None else dataclasses.asdict(status)


def _status(d: dict | None) -> Status | None:
    return None if d is None else Status(**d)


def _speeds(left: Any, right: Any) -> tuple[float, float]:
    """Two wheel speeds as floats; BadRequest unless both are finite numbers (the robot clamps their range)."""
    for v in (left, right):
        if isinstance(v, bool) or not isinstance(v, int | float):
            raise BadRequest(f"a wheel speed must be a number, got {type(v).__name__}")
    try:
        left, right = float(left), float(right)
    except OverflowError:
        raise BadRequest("a wheel speed is too large for a float") from None
    if not (math.isfinite(left) and math.isfinite(right)):
        raise BadRequest(f"wheel speeds must be finite, got {left}, {right}")
    return left, right


def _host(msg: dict) -> str:
    """The host a request comes from; BadRequest unless it names one."""
    host = msg.get("host")
    if not isinstance(host, str) or not 0 < len(host) <= MAX_HOST_ID:
        raise BadRequest(f"host must be a string of 1-{MAX_HOST_ID} characters")
    return host


def _step_request(msg: dict) -> tuple[tuple[str, int | None], tuple[float, float] | None]:
    """((host, seq), wheels or None) of a step request; BadRequest if any of them is malformed."""
    host, seq, wheels = _host(msg), msg.get("seq"), msg.get("wheels")
    if seq is not None and type(seq) is not int:
        raise BadRequest(f"seq must be an integer, got {type(seq).__name__}")
    if wheels is not None:
        if not isinstance(wheels, list) or len(wheels) != 2:
            raise BadRequest("wheels must be [left, right]")
        wheels = _speeds(*wheels)
    return (host, seq), wheels


def _observation(d: dict) -> Observation:
    prox = tuple(int(v) for v in d["prox"])
    if len(prox) != N_IR:
        raise ValueError(f"{len(prox)} proximity values, not {N_IR}")
    odometry = d.get("odometry")  # absent from a robot side older than the odometry, or one without it
    if odometry is not None:
        left, right = odometry
        if type(left) is not int or type(right) is not int:
            raise TypeError("odometry must be two integers")
        odometry = (left, right)
    return Observation(float(d["t"]), prox, odometry)


def _obs_dict(obs: Observation, seq: int) -> dict:
    odometry = None if obs.odometry is None else [int(v) for v in obs.odometry]
    return {"seq": seq, "stamp": time.time_ns(), "t": float(obs.t), "prox": [int(v) for v in obs.prox],
            "odometry": odometry}


class Guard:
    """The robot side's motor safety and one-host rule, shared by `RobotServer` and `bridge.ros2.Ros2Server`.

    Every wheel command goes through `drive` (called under `lock`, which the server holds for every robot
    call); a watchdog thread stops the motors WHEEL_TIMEOUT_S after the last one and ends the holder's
    lease LEASE_S after its last request (`seen`); `halt` stops them at once. `closed()` says the server
    is shutting down (nothing is driven then); `fail(err)` is called when the robot itself fails.
    """

    def __init__(self, robot: Robot, lock: threading.Lock, name: str, *, done: threading.Event,
                 closed: Callable[[], bool], fail: Callable[[BaseException], None]) -> None:
        self.robot, self.lock, self.name = robot, lock, name
        self.holder: str | None = None  # the host that holds the lease now (None: nobody, or it lapsed)
        self.last_seen = 0.0  # when the holder's last request came
        self.moving = False
        self.last_wheels = 0.0
        self._done, self._closed, self._fail = done, closed, fail
        self._thread = threading.Thread(target=self._watch, name=f"watchdog-{name}", daemon=True)
        self._thread.start()

    def drive(self, left: float, right: float) -> None:
        """Drive the robot (the caller holds the lock) and restart the watchdog's count."""
        self.robot.drive(float(left), float(right))
        self.last_wheels = time.monotonic()
        self.moving = left != 0 or right != 0

    def halt(self, why: str) -> None:
        """Stop the motors now (takes the lock); a note when they were moving."""
        with self.lock:
            if self._closed():
                return
            try:
                self.robot.drive(0.0, 0.0)
            except Exception as err:
                self._fail(err)
                return
            if self.moving:
                log.warning("robot %s: motors stopped: %s", self.name, why)
            self.moving = False

    def seen(self, host: str) -> None:
        """A request from `host`, who holds the lease (the caller holds the lock)."""
        self.holder, self.last_seen = host, time.monotonic()

    def expired(self, now: float) -> bool:
        return self.holder is not None and now - self.last_seen >= LEASE_S

    def release(self, why: str) -> None:
        """End the holder's lease."""
        with self.lock:
            if self.holder is not None:
                log.info("robot %s: host %s's lease ended: %s", self.name, self.holder, why)
                self.holder = None

    def join(self, timeout: float) -> None:
        self._thread.join(timeout=timeout)

    def _watch(self) -> None:
        while not self._done.wait(_WATCHDOG_POLL_S):
            now = time.monotonic()
            if self.moving and now - self.last_wheels >= WHEEL_TIMEOUT_S:
                self.halt(f"no wheel command for {WHEEL_TIMEOUT_S} s")
            if self.expired(now):
                self.release(f"no request from it for {LEASE_S} s")


class RobotServer:
    """Serves one robot on zenoh; `close()` leaves the motors stopped.

    Messages are handled on zenoh's threads as they arrive, every robot call under one lock (a hand-off
    to a worker thread costs a wake-up per message, a millisecond on a busy 2-core machine); a
    watchdog thread stops the motors WHEEL_TIMEOUT_S after the last wheel command and ends a lease
    LEASE_S after its holder's last request (`Guard`).

    pace_s: the least wall time between two steps (0: lock-step, as fast as the host asks; IR_PERIOD_S:
    real time). A real e-puck paces itself. on_new_host: called (under the lock) when a host other than
    the last one takes the lease, e.g. to reset a sim for a fresh episode. The server does not close
    the robot.
    """

    def __init__(
        self,
        robot: Robot,
        name: str,
        config: str | Path | zenoh.Config | None = None,
        *,
        listen: list[str] | None = None,
        connect: list[str] | None = None,
        pace_s: float = 0.0,
        info: dict | None = None,
        on_new_host: Callable[[], None] | None = None,
    ) -> None:
        self.keys = Keys(name)
        self._on_new_host = on_new_host
        self._lease: tuple[str, str] | None = None  # (host, token) of the last lease handed out
        self.robot = robot
        self.pace_s = pace_s
        self.config = make_config(config, role="serve", listen=listen, connect=connect)
        world = getattr(robot, "world", None)
        self.info = {"name": name, "key": self.keys.root, "pace_s": pace_s, "period_s": IR_PERIOD_S,
                     "wheel_timeout_s": WHEEL_TIMEOUT_S, "world": getattr(world, "name", None), **(info or {})}
        self.error: BaseException | None = None  # what failed the robot, if anything did
        self.done = threading.Event()  # set by close() or when the robot fails
        self._lock = threading.Lock()  # held for every call into the robot
        self._closed = False
        self._seq = 0
        self._last_step: tuple[tuple, bytes] | None = None  # ((host, seq), reply): a retried step is not re-run
        self._tick_lock = threading.Lock()
        self._next_tick = 0.0
        self._throttle = _Throttle()
        self.session = _open(self.config, "serve")
        try:
            self._declare()
        except BaseException:
            self.session.close()
            raise
        self.guard = Guard(robot, self._lock, name, done=self.done, closed=lambda: self._closed, fail=self._fail)
        self._token = self.session.liveliness().declare_token(self.keys["alive"])  # last: the robot is ready

    def _declare(self) -> None:
        s, k = self.session, self.keys
        if list(s.liveliness().get(k["alive"], timeout=REPLY_TIMEOUT_S)):
            robots = _repliers(s.get(k["info"], timeout=REPLY_TIMEOUT_S, target=zenoh.QueryTarget.ALL,
                                     consolidation=zenoh.ConsolidationMode.NONE))
            if robots:
                raise UserError(f"--name {k.name}: a robot of that name is already on this zenoh network "
                                f"(zenoh session {', '.join(sorted(robots))})")
            log.warning("robot %s: a liveliness token on %s has no robot behind it (another process's); "
                        "serving all the same", k.name, k["alive"])
        self._decl = [
            s.declare_subscriber(k["wheels"], _callback(self._on_wheels)),
            s.liveliness().declare_subscriber(k["hosts"], _callback(self._on_host), history=True),
        ]
        for what in _QUERYABLES:
            handler = getattr(self, f"_on_{what}")
            self._decl.append(s.declare_queryable(k[what], _callback(lambda q, h=handler: self._answer(h, q))))
        self._pub_prox = s.declare_publisher(k["proximity"], encoding=ENCODING)
        self._pub_status = s.declare_publisher(k["status"], encoding=ENCODING)

    @property
    def holder(self) -> str | None:
        """The host that holds the robot's lease now (None: nobody)."""
        return self.guard.holder

    def ready_line(self) -> str:
        """The JSON line `seedtool serve` prints once the robot is on zenoh."""
        return json.dumps({"name": self.keys.name, "key": self.keys.root, "zid": str(self.session.info.zid()),
                           "listen": endpoints(self.config, "listen"), "connect": endpoints(self.config, "connect")})

    # --- zenoh's threads call these as messages arrive; every robot call holds the lock ---

    def _on_wheels(self, sample: zenoh.Sample) -> None:
        try:
            msg = _request(sample.payload.to_bytes())
            if "left" not in msg or "right" not in msg:
                raise BadRequest("a wheel command needs left and right")
            left, right = _speeds(msg["left"], msg["right"])
            host = _host(msg)
        except BadRequest as err:
            self._throttle.warn("wheels", f"robot {self.keys.name}: ignored a wheel command: {err}")
            return
        with self._lock:
            if not self._closed:
                try:
                    self._check_lease(host, msg.get("lease"))
                    self.guard.drive(left, right)
                except Refused as err:
                    self._throttle.warn("wheels refused", f"robot {self.keys.name}: ignored a wheel command: {err}")
                except Exception as err:
                    self._fail(err)

    def _on_host(self, sample: zenoh.Sample) -> None:
        """The holder's token gone: motors stopped and the lease ended at once (others' tokens change nothing)."""
        host = str(sample.key_expr).rsplit("/", 1)[-1]
        if sample.kind == zenoh.SampleKind.DELETE and host == self.guard.holder:
            self.guard.halt(f"host {host} left")
            self.guard.release(f"host {host} left")

    # --- the lease: one host at a time ---

    def _on_lease(self, query: zenoh.Query) -> bytes:
        """Give the lease to the host that asks, unless another holds it: the holder again (the same
        token, a lapsed lease renewed), or a new host (a fresh episode for a sim, a new token)."""
        host = _host(_request(query.payload.to_bytes() if query.payload is not None else None))
        with self._lock:
            now = time.monotonic()
            if self.guard.holder not in (None, host) and not self.guard.expired(now):
                raise Refused(f"robot {self.keys.name} is driven by host {self.guard.holder} (one host at a time)")
            if self._lease is None or self._lease[0] != host:
                if self._on_new_host is not None:
                    try:
                        self._on_new_host()
                    except Exception as err:
                        self._fail(err)
                        raise
                self.guard.moving = False
                self._last_step = None
                self._lease = (host, secrets.token_hex(LEASE_BYTES))
                log.info("robot %s: driven by host %s", self.keys.name, host)
            self.guard.seen(host)
            return pack({"lease": self._lease[1], "host": host, "stamp": time.time_ns(),
                         "status": _status_dict(self.robot.status()), **self._poses()})

    def _check_lease(self, host: str, lease) -> None:
        """Refused unless (host, lease) is the lease handed out last and no other host took the robot
        since; renews it (a lapsed one included). Called under the lock."""
        if self._lease != (host, lease):
            if self._lease is not None and self._lease[0] != host and lease is not None:
                raise Refused(f"robot {self.keys.name}: the lease of host {host} ended and host {self._lease[0]} "
                              "took the robot since")
            holder = self.guard.holder
            if holder is not None and holder != host and not self.guard.expired(time.monotonic()):
                raise Refused(f"robot {self.keys.name} is driven by host {holder} (one host at a time)")
            raise Refused(f"robot {self.keys.name}: host {host} holds no lease (ask {self.keys['lease']} first)")
        self.guard.seen(host)

    def _fail(self, err: BaseException) -> None:
        if self.error is None:
            self.error = err
            log.error("robot %s: %s", self.keys.name, err)
        self.done.set()

    def _answer(self, handler: Callable[[zenoh.Query], bytes], query: zenoh.Query) -> None:
        what = handler.__name__[4:]
        try:
            if self._closed or self.error is not None:
                raise LinkLost(f"robot {self.keys.name} is {'shutting down' if self._closed else 'out of order'}")
            reply = handler(query)
        except Exception as err:
            if isinstance(err, LinkLost):
                self._fail(err)
            elif isinstance(err, BadRequest | Refused):
                self._throttle.warn(what, f"robot {self.keys.name}: refused a {what} request: {err}")
            else:  # one line, not a traceback per request: a flood of them must not flood the log
                self._throttle.warn(f"{what} failed", f"robot {self.keys.name}: {what} failed: "
                                    f"{type(err).__name__}: {' '.join(str(err).split())[:200]}")
            error = {"error": f"{type(err).__name__}: {str(err)[:200]}"}
            if isinstance(err, Refused):
                error = {"error": str(err)[:200], "refused": True}
            query.reply_err(pack(error), encoding=ENCODING)
            return
        query.reply(query.key_expr, reply, encoding=ENCODING, express=True)

    def _read(self) -> dict:
        self._seq += 1
        obs = _obs_dict(self.robot.read(), self._seq)
        self._pub_prox.put(pack(obs))
        return obs

    def _leased(self, query: zenoh.Query) -> None:
        """Refused unless the query comes from the lease holder. Called under the lock."""
        msg = _request(query.payload.to_bytes() if query.payload is not None else None)
        self._check_lease(_host(msg), msg.get("lease"))

    def _on_proximity(self, query: zenoh.Query) -> bytes:
        with self._lock:
            self._leased(query)
            return pack(self._read())

    def _on_camera(self, query: zenoh.Query) -> bytes:
        with self._lock:
            self._leased(query)
            frame = np.ascontiguousarray(self.robot.look(), dtype=np.uint8)
        return pack({"seq": self._seq, "stamp": time.time_ns(), "shape": list(frame.shape), "rgb": frame.tobytes()})

    def _on_status(self, query: zenoh.Query) -> bytes:
        with self._lock:
            return pack({"stamp": time.time_ns(), "status": _status_dict(self.robot.status())})

    def _on_info(self, query: zenoh.Query) -> bytes:
        with self._lock:
            return pack({**self.info, "stamp": time.time_ns(), "status": _status_dict(self.robot.status()),
                         "holder": self.guard.holder, **self._poses()})

    def _poses(self) -> dict:
        """{pose, dummies}: a served sim's pose and its dummy robots' (nil and [] for other robots)."""
        pose = getattr(self.robot, "pose", None)
        others = getattr(self.robot, "poses", [pose])[1:]
        return {"pose": None if pose is None else [float(v) for v in pose],
                "dummies": [[float(v) for v in p] for p in others]}

    def _on_step(self, query: zenoh.Query) -> bytes:
        msg = _request(query.payload.to_bytes() if query.payload is not None else None)
        request, wheels = _step_request(msg)
        if self.pace_s > 0:
            self._wait_tick()
        with self._lock:
            self._check_lease(request[0], msg.get("lease"))
            if self._last_step is not None and request[1] is not None and self._last_step[0] == request:
                return self._last_step[1]
            if wheels is not None:
                self.guard.drive(*wheels)  # the robot clamps them to its range (sim.robot.SimRobot, sercom)
            self.robot.step()
            obs = self._read()
            status = _status_dict(self.robot.status())
            reply = pack({"seq": request[1], "stamp": obs["stamp"], "obs": obs, "status": status,
                          **self._poses()})
            self._last_step = (request, reply)
        if status is not None:
            self._pub_status.put(pack({"stamp": obs["stamp"], "status": status}))
        return reply

    def _wait_tick(self) -> None:
        with self._tick_lock:
            now = time.monotonic()
            if self._next_tick > now:
                time.sleep(self._next_tick - now)
            self._next_tick = max(self._next_tick, now) + self.pace_s  # a late step does not shorten the next

    # --- life cycle ---

    def close(self) -> None:
        """Stop the motors and leave zenoh (the robot's token goes with the session), within a bounded time
        even if a robot call never returns."""
        locked = self._lock.acquire(timeout=LINK_GRACE_S)
        try:
            if not self._closed:
                self._closed = True
                if not locked:
                    log.error("robot %s: busy for %g s; leaving without stopping the motors", self.keys.name,
                              LINK_GRACE_S)
                else:
                    try:
                        self.robot.drive(0.0, 0.0)
                    except Exception as err:
                        log.error("robot %s: could not stop the motors: %s", self.keys.name, err)
        finally:
            if locked:
                self._lock.release()
        self.done.set()
        self.guard.join(timeout=LINK_GRACE_S)
        self.session.close()

    def __enter__(self) -> RobotServer:
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()


def serve(
    robot: Robot,
    name: str,
    config: str | Path | zenoh.Config | None = None,
    *,
    listen: list[str] | None = None,
    connect: list[str] | None = None,
    pace_s: float = 0.0,
    info: dict | None = None,
    on_new_host: Callable[[], None] | None = None,
    ready: Callable[[RobotServer], None] | None = None,
) -> None:
    """Serve `robot` as `name` until Ctrl-C or its robot fails; the motors end stopped and the robot closed."""
    until_done(lambda: RobotServer(robot, name, config, listen=listen, connect=connect, pace_s=pace_s, info=info,
                                   on_new_host=on_new_host), robot, name, ready)


def until_done(make_server: Callable[[], Any], robot: Robot, name: str, ready: Callable | None = None) -> None:
    """Run the server `make_server()` opens (a RobotServer, a bridge.ros2.Ros2Server) until Ctrl-C, SIGTERM
    or its robot fails (its `done`, its `error`); whatever happens, the motors end stopped and the robot closed."""
    try:
        with make_server() as server:
            if ready is not None:
                ready(server)
            while not server.done.wait(timeout=0.5):  # a timed wait keeps Ctrl-C responsive
                pass
            if server.error is not None:
                raise server.error
    finally:
        for last in (lambda: robot.drive(0.0, 0.0), robot.close):
            try:
                last()
            except Exception as err:  # the robot's own link may be what failed; keep the first error
                log.error("robot %s: %s", name, err)


def served_world(world: str | None, robot: str):
    """The world a served sim names (sim.world.World), loaded here; an AttributeError (so `hasattr` says no)
    when there is none."""
    try:
        from sim.world import load_world

        return load_world(world)
    except Exception:
        raise AttributeError(f"robot {robot}: no world known here") from None


class ZenohRobot:
    """A `Robot` served elsewhere by `seedtool serve --name NAME` (implements seeds.robot.Robot).

    Opening it takes the robot's lease (LinkRefused if another host drives it) and binds it to the
    zenoh session that answers for the robot (LinkRefused on any reply from another). `read()` and
    `status()` return what the last `step()` brought back (the first `read()` asks); `drive()`
    publishes at once and rides along with the next `step()`. A served sim also sends its `pose` and
    names its `world`; for other robots those attributes do not exist.
    """

    def __init__(
        self,
        name: str,
        config: str | Path | zenoh.Config | None = None,
        *,
        listen: list[str] | None = None,
        connect: list[str] | None = None,
        connect_timeout: float = CONNECT_TIMEOUT_S,
        grace: float = LINK_GRACE_S,
    ) -> None:
        self.keys = Keys(name)
        self.name = name
        self.grace = grace
        self._cfg = make_config(config, role="host", listen=listen, connect=connect)
        self._alive = threading.Event()
        self.lost = threading.Event()  # set while the robot's liveliness token is gone
        self._lost_at: float | None = None
        self._obs: Observation | None = None
        self._pose: tuple[float, float, float] | None = None
        self._dummies: tuple[tuple[float, float, float], ...] = ()
        self._world = None
        self._wheels: list[float] | None = None
        self._seq = 0
        self._closed = False
        self._robot_zid: str | None = None  # the zenoh session that answers for the robot, once found
        self._lease: str | None = None
        self._session = _open(self._cfg, "host")
        try:
            s, k = self._session, self.keys
            self._zid = str(s.info.zid())
            self._watch = s.liveliness().declare_subscriber(k["alive"], _callback(self._on_alive), history=True)
            self._token = s.liveliness().declare_token(k.host(self._zid))
            self._pub_wheels = s.declare_publisher(k["wheels"], encoding=ENCODING, express=True)
            # every queryable is asked and every reply kept, so that one from an impostor is seen, not merged away
            self._ask = {what: s.declare_querier(k[what], timeout=REPLY_TIMEOUT_S, express=True,
                                                 target=zenoh.QueryTarget.ALL, consolidation=zenoh.ConsolidationMode.NONE)
                         for what in _QUERYABLES}
            if not self._alive.wait(connect_timeout):
                raise LinkLost(
                    f"no robot named {name!r} on zenoh after {connect_timeout:g} s (is `seedtool serve --name {name}` "
                    f"running, and does the zenoh config connect to it? connect = {endpoints(self._cfg, 'connect')})"
                )
            self.info = self._call("info")  # binds to the one session that answers
            lease = self._call("lease", {"host": self._zid})
            with self._parsing("lease"):
                if not isinstance(lease["lease"], str):
                    raise TypeError("the lease is not a string")
                self._lease = lease["lease"]
                self._status = _status(lease.get("status"))
                self._take_poses(lease)
        except BaseException:
            self._session.close()
            raise

    def _on_alive(self, sample: zenoh.Sample) -> None:
        if sample.kind == zenoh.SampleKind.PUT:
            self._lost_at = None
            self.lost.clear()
            self._alive.set()
        else:
            self._lost_at = time.monotonic()
            self._alive.clear()
            self.lost.set()

    def _check_alive(self) -> None:
        if self._alive.is_set():
            return
        lost_at = self._lost_at if self._lost_at is not None else time.monotonic()
        if not self._alive.wait(max(0.0, lost_at + self.grace - time.monotonic())):
            raise LinkLost(f"robot {self.name!r} left zenoh (its liveliness token disappeared) and was not back "
                           f"within {self.grace:g} s")

    def _call(self, what: str, request: dict | None = None) -> dict:
        """One request/reply, retried until it is answered or LINK_GRACE_S has passed; the lease rides
        along with the requests that need it. Every reply is checked, however many come: the first one
        binds the host to the session that gave it (the robot's), and one from any other session ends
        the link."""
        if self._closed:
            raise LinkLost(f"robot {self.name!r}: the zenoh link is closed")
        if what in _LEASED:
            request = {**(request or {}), "host": self._zid, "lease": self._lease}
        payload = pack(request) if request is not None else None
        deadline = time.monotonic() + self.grace
        while True:
            self._check_alive()
            binding = self._robot_zid is None
            answers = [a for reply in self._ask[what].get(payload=payload)
                       if (a := self._answer(what, reply, binding)) is not None]
            if answers:
                return answers[0]
            if time.monotonic() >= deadline:
                raise LinkLost(f"robot {self.name!r} did not answer {self.keys[what]} for {self.grace:g} s")
            time.sleep(_RETRY_PAUSE_S)

    def _answer(self, what: str, reply: zenoh.Reply, binding: bool) -> dict | None:
        """A reply's map; None for zenoh's own timeout (ask again); LinkRefused for a reply from another
        session than the robot's, or a refusal; LinkLost for the robot side's own error."""
        if reply.ok is None and not str(reply.err.encoding).startswith(str(ENCODING)):
            return None
        replier = _replier(reply)
        if self._robot_zid is None and reply.ok is not None:
            self._robot_zid = replier
        elif self._robot_zid is not None and replier != self._robot_zid:
            raise LinkRefused(f"robot {self.name!r}: two zenoh sessions answer for it ({self._robot_zid}, {replier}); "
                              "another process answers in its name" if binding else
                              f"a reply to {self.keys[what]} came from zenoh session {replier}, not from robot "
                              f"{self.name!r} (session {self._robot_zid}): another process answers in its name, or "
                              "the robot was served again (its episode is gone)")
        with self._parsing(what):
            answer = unpack((reply.ok or reply.err).payload.to_bytes())
            if not isinstance(answer, dict):
                raise TypeError(f"a {type(answer).__name__}, not a map")
        if reply.ok is not None:
            return answer
        error = str(answer.get("error", "?"))[:200]
        if answer.get("refused") is True:
            raise LinkRefused(error)
        raise LinkLost(f"robot {self.name!r} failed: {error}")

    @contextlib.contextmanager
    def _parsing(self, what: str):
        """A reply that is not what the protocol says ends the link, in one line."""
        try:
            yield
        except (KeyError, TypeError, ValueError, IndexError, AttributeError) as err:
            raise LinkLost(f"robot {self.name!r} sent a malformed reply to {self.keys[what]} "
                           f"({type(err).__name__}: {str(err)[:80]})") from None

    def read(self) -> Observation:
        if self._obs is None:
            obs = self._call("proximity")
            with self._parsing("proximity"):
                self._obs = _observation(obs)
        return self._obs

    def look(self) -> np.ndarray:
        frame = self._call("camera")
        with self._parsing("camera"):
            return np.frombuffer(frame["rgb"], dtype=np.uint8).reshape(frame["shape"]).copy()

    def drive(self, left: float, right: float) -> None:
        self._wheels = [float(left), float(right)]
        if not self._closed:
            self._seq += 1
            self._pub_wheels.put(pack({"seq": self._seq, "stamp": time.time_ns(), "left": self._wheels[0],
                                       "right": self._wheels[1], "host": self._zid, "lease": self._lease}))

    def step(self) -> None:
        self._seq += 1
        reply = self._call("step", {"seq": self._seq, "stamp": time.time_ns(), "wheels": self._wheels})
        with self._parsing("step"):
            self._obs = _observation(reply["obs"])
            self._status = _status(reply["status"])
            self._take_poses(reply)

    def status(self) -> Status | None:
        return self._status

    def _take_poses(self, reply: dict) -> None:
        if reply.get("pose") is not None:
            self._pose = tuple(float(v) for v in reply["pose"])
            self._dummies = tuple(tuple(float(v) for v in p) for p in reply.get("dummies") or ())

    @property
    def pose(self) -> tuple[float, float, float]:
        """The served sim's pose after the last step (x, y, heading); an AttributeError for real robots."""
        if self._pose is None:
            raise AttributeError(f"robot {self.name!r} sends no pose")
        return self._pose

    @property
    def poses(self) -> tuple[tuple[float, float, float], ...]:
        """The served sim's robots after the last step, the mission robot first, then its dummies (as
        sim.robot.SimRobot.poses); an AttributeError for real robots."""
        return (self.pose, *self._dummies)

    @property
    def world(self):
        """The served sim's world (sim.world.World), loaded here by name; an AttributeError otherwise."""
        if self._world is None:
            self._world = served_world(self.info["world"], repr(self.name))
        return self._world

    def close(self) -> None:
        """Stop the motors (best effort: the robot side also stops when this host's token goes) and leave."""
        if self._closed:
            return
        try:
            self.drive(0.0, 0.0)
        finally:
            self._closed = True
            self._session.close()

    def __enter__(self) -> ZenohRobot:
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()
