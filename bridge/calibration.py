"""A real e-puck's IR response measured against a wall and mapped onto the simulated one (`seedtool
calibrate`, docs/serial.md): so that Table 1's thresholds (250 near, 2400 collision), which are in the
simulated e-puck's units, fall at the same distances on that robot as in the sim.

The stand: the robot's front touches a flat wall, square to it. `record` backs it away from the wall in
STATION_STEP_M steps on its own odometry and turns it once on the spot at each station, so every sensor
sweeps past the wall at every distance; each reading is kept with the pose the wheel steps integrate to.
The robot's odometry is checked as it goes, so a robot whose counters do not follow its wheels (frozen,
jumping, wrapping every reply, a mock on a clock that runs faster than the host's) stops at once with
one line, never drives on: a reading whose change the commands cannot explain (seeds.odometry.
OdometryCheck) is left out, and MAX_IMPOSSIBLE of them, or MAX_IMPOSSIBLE_IN_A_ROW one after the
other, end the measurement; every FOLLOW_READINGS
readings each wheel must have counted FOLLOW_FRACTION of the steps commanded in them, in their
direction; and the whole stand ends after MAX_READINGS.
`expected` is what the simulated e-puck reads in that pose (its rays against the wall's plane, the
sim's mean response curve); `fit` finds per sensor the gain and offset of the robot's readings against
it (least squares, raw = gain * sim + offset), and `Calibrated` maps a robot's readings back,
sim = (raw - offset) / gain.
"""

from __future__ import annotations

import json
import math
from dataclasses import dataclass
from datetime import datetime, timezone
from pathlib import Path

import numpy as np

from seeds import __version__
from seeds.errors import UserError
from seeds.files import FileRefused, load_json, show, write_atomic
from seeds.odometry import AXLE, STEP_M, STEPS_PER_UNIT, Odometer, OdometryCheck
from seeds.robot import IR_PERIOD_S, N_IR, Observation, Robot
from sim import epuck

FORMAT, VERSION = "seedtool.calibration", 1
MAX_BYTES = 64 * 1024  # our choice: a calibration file is about 1 KiB
STATION_STEP_M = 0.005  # our choice: the gap to the wall grows 5 mm between two turns on the spot ...
STATIONS = 12  # ... up to 6 cm, where only the front sensors still see the wall, at 6.7 cm
BACK_STEPS_S = 100  # wheel speed while backing away (13 mm/s)
SPIN_STEPS_S = 150  # wheel speed while turning on the spot: 43 degrees/s, 8 degrees a reading
MIN_SAMPLES = 20  # readings with the wall in a sensor's range that a fit needs
GAIN_RANGE = (0.05, 20.0)  # a robot whose IR differs from the sim's by more is broken or not facing the wall
SATURATED = epuck.IR_MAX  # a reading at the ADC's top says nothing about the gain ...
CLIPPED = 0  # ... nor one at its bottom (a robot clips the offset-corrected value at 0; docs/serial.md)
# Our choice: the fit keeps the readings whose expected raw value, gain x sim x (1 -+ CLIP_MARGIN) + offset,
# stays clear of both limits (the sim's IR noise is at most 12 % of the value, docs/sim.md), chosen by
# the sim's value so that the noise clipped away biases nothing; it starts from the readings between
# the limits and is refitted REFITS times
CLIP_MARGIN = 0.4
REFITS = 3
# The stand's readings as planned: backing STATION_STEP_M and turning once on the spot at each station
PLANNED_READINGS = math.ceil(STATIONS * (STATION_STEP_M / BACK_STEPS_S + math.pi * AXLE / SPIN_STEPS_S)
                             / (STEP_M * IR_PERIOD_S))
MAX_READINGS = 2 * PLANNED_READINGS  # our choice: a stand that takes twice its plan is not following its wheels
MAX_IMPOSSIBLE = 10  # our choice: readings with wheel travel the commands cannot explain (left out) before the
MAX_IMPOSSIBLE_IN_A_ROW = 3  # stand stops, or this many one after the other (a glitch of the link is one)
FOLLOW_READINGS = 10  # our choice: every 10 readings (about 2 s on a robot) each wheel must have counted ...
FOLLOW_FRACTION = 0.5  # ... at least half of the steps commanded in them, in the commanded direction ...
FOLLOW_MIN_STEPS = 20  # ... once that is this many steps (the last ones of a move are small)
TOP_KEYS = ("format", "version", "robot", "ir_curve", "created", "tool_version", "sensors")


@dataclass(frozen=True)
class Sample:
    pose: tuple[float, float, float]  # dead-reckoned, in the start's frame: x towards the wall
    prox: tuple[int, ...]


@dataclass(frozen=True)
class Calibration:
    """Per sensor ps0..ps7: the gain and offset of the robot's raw readings against the sim's, the fit's
    RMS error in the sim's units over the readings with the wall in range, and how many those were."""

    gains: tuple[float, ...]
    offsets: tuple[float, ...]
    rms: tuple[float, ...]
    samples: tuple[int, ...]
    robot: str = ""
    ir_curve: str = epuck.DEFAULT_IR_CURVE
    created: str = ""
    tool_version: str = __version__

    def apply(self, prox) -> tuple[int, ...]:
        """Raw readings -> the sim's units, within the sensor's 0..4095."""
        return tuple(min(epuck.IR_MAX, max(0, round((v - o) / g)))
                     for v, g, o in zip(prox, self.gains, self.offsets))

    def to_json(self) -> str:
        sensors = [{"gain": round(g, 5), "offset": round(o, 2), "rms": round(r, 1), "samples": n}
                   for g, o, r, n in zip(self.gains, self.offsets, self.rms, self.samples)]
        doc = {"format": FORMAT, "version": VERSION, "robot": self.robot, "ir_curve": self.ir_curve,
               "created": self.created, "tool_version": self.tool_version, "sensors": sensors}
        return json.dumps(doc, indent=2) + "\n"


def save(calibration: Calibration, path: str | Path) -> None:
    write_atomic(path, calibration.to_json())


def load(path: str | Path) -> Calibration:
    """A calibration file, read strictly: UserError naming the file and the field for anything wrong."""
    try:
        doc = load_json(path, MAX_BYTES)
    except FileRefused as err:
        raise UserError(f"--calibration {err}") from None

    def bad(where: str, what: str) -> UserError:
        return UserError(f"--calibration {path}: {where}: {what}")

    if not isinstance(doc, dict) or doc.get("format") != FORMAT:
        raise bad("format", f"not a {FORMAT} file")
    if unknown := sorted(set(doc) - set(TOP_KEYS)):
        raise bad(unknown[0], f"unknown key; known: {', '.join(TOP_KEYS)}")
    if doc.get("version") != VERSION:
        raise bad("version", f"{show(doc.get('version'))} is not {VERSION}")
    if doc.get("ir_curve", epuck.DEFAULT_IR_CURVE) not in epuck.IR_CURVES:
        raise bad("ir_curve", f"{show(doc.get('ir_curve'))} is not one of {', '.join(epuck.IR_CURVES)}")
    sensors = doc.get("sensors")
    if not isinstance(sensors, list) or len(sensors) != N_IR:
        raise bad("sensors", f"expected a list of {N_IR}")
    fields: dict[str, list] = {"gain": [], "offset": [], "rms": [], "samples": []}
    for k, sensor in enumerate(sensors):
        if not isinstance(sensor, dict):
            raise bad(f"sensors[{k}]", "not a table")
        if unknown := sorted(set(sensor) - set(fields)):
            raise bad(f"sensors[{k}].{unknown[0]}", f"unknown key; known: {', '.join(fields)}")
        for name, values in fields.items():
            v = sensor.get(name)
            if isinstance(v, bool) or not isinstance(v, int | float) or not _finite(v):
                raise bad(f"sensors[{k}].{name}", f"{show(v)} is not a number")
            values.append(v)
        gain, offset = fields["gain"][-1], fields["offset"][-1]
        if not GAIN_RANGE[0] <= gain <= GAIN_RANGE[1]:
            raise bad(f"sensors[{k}].gain", f"{gain:g} is outside [{GAIN_RANGE[0]:g}, {GAIN_RANGE[1]:g}]")
        if abs(offset) > epuck.IR_MAX:
            raise bad(f"sensors[{k}].offset", f"{offset:g} is outside [-{epuck.IR_MAX}, {epuck.IR_MAX}]")
    text = {key: doc.get(key, "") for key in ("robot", "created", "tool_version")}
    for key, value in text.items():
        if not isinstance(value, str):
            raise bad(key, f"{show(value)} is not text")
    return Calibration(tuple(map(float, fields["gain"])), tuple(map(float, fields["offset"])),
                       tuple(map(float, fields["rms"])), tuple(map(int, fields["samples"])),
                       ir_curve=doc.get("ir_curve", epuck.DEFAULT_IR_CURVE), **text)


def _finite(v: int | float) -> bool:
    """A number a float holds (JSON integers have any number of digits)."""
    try:
        return math.isfinite(v)
    except OverflowError:
        return False


class Calibrated:
    """A Robot whose IR readings are mapped by a Calibration; everything else is the robot's own."""

    def __init__(self, robot: Robot, calibration: Calibration) -> None:
        self.robot = robot
        self.calibration = calibration

    def read(self) -> Observation:
        obs = self.robot.read()
        return Observation(obs.t, self.calibration.apply(obs.prox), obs.odometry)

    def __getattr__(self, name: str):
        return getattr(self.robot, name)  # look, drive, step, status, close; pose or world where there are any


# --- the measurement ---
def record(robot: Robot) -> list[Sample]:
    """Back away from the wall and turn once at each station; every reading with its pose. The motors
    are stopped at the end (the caller closes the robot); UserError as soon as the robot's odometry
    does not follow its wheels (see the module docstring)."""
    samples: list[Sample] = []
    odometer = Odometer()
    check = OdometryCheck()
    follow = _Follow()

    def reading() -> tuple[float, float, float]:
        obs = robot.read()
        if obs.odometry is None:
            raise UserError("calibration: the robot reports no wheel steps, so it cannot measure distances")
        follow.readings += 1
        if follow.readings > MAX_READINGS:
            raise UserError(f"calibration: {MAX_READINGS} readings and not done (the stand takes about "
                            f"{PLANNED_READINGS}); do the robot's wheel step counters follow its wheels?")
        steps = check.check(obs.t, obs.odometry)
        verdict = check.last
        follow.impossible = follow.impossible + 1 if steps is None else 0
        if steps is None:
            if check.flagged >= MAX_IMPOSSIBLE or follow.impossible >= MAX_IMPOSSIBLE_IN_A_ROW:
                raise UserError(f"calibration: the wheels' step counters moved {verdict.change} steps in one "
                                f"reading where the commanded speeds allow at most ({verdict.allowed[0]:.0f}, "
                                f"{verdict.allowed[1]:.0f}), {check.flagged} times; are the robot's counters and "
                                "link sound, and its clock the host's?")
            return odometer.pose  # where this reading was taken is not known: it is left out
        follow.update(obs.t, verdict.change)
        pose = odometer.update(steps)
        samples.append(Sample(pose, tuple(obs.prox)))
        return pose

    def drive_steps(left: float, right: float) -> None:
        robot.drive(left / STEPS_PER_UNIT, right / STEPS_PER_UNIT)
        check.commanded(left / STEPS_PER_UNIT, right / STEPS_PER_UNIT)
        follow.commanded = (left, right)
        robot.step()

    pose = reading()
    for k in range(1, STATIONS + 1):
        while (left := pose[0] + k * STATION_STEP_M) > STEP_M / 2:  # metres still to back away
            v = min(BACK_STEPS_S, left / STEP_M / IR_PERIOD_S)
            drive_steps(-v, -v)
            pose = reading()
        turned, heading = 0.0, pose[2]
        while (left := 2 * math.pi - turned) > STEP_M / AXLE:  # radians still to turn, clockwise
            v = min(SPIN_STEPS_S, left * AXLE / 2 / STEP_M / IR_PERIOD_S)
            drive_steps(v, -v)
            pose = reading()
            turned += -math.remainder(pose[2] - heading, math.tau)
            heading = pose[2]
    robot.drive(0.0, 0.0)
    return samples


class _Follow:
    """Whether each wheel's counts follow its commands, over windows of FOLLOW_READINGS readings."""

    def __init__(self) -> None:
        self.readings = 0
        self.impossible = 0  # impossible readings in a row
        self.commanded = (0.0, 0.0)  # steps/s, since the last reading
        self._t: float | None = None
        self._n = 0
        self._wanted = [0.0, 0.0]  # steps commanded in this window, each wheel
        self._made = [0.0, 0.0]  # steps counted in the commanded direction

    def update(self, t: float, change: tuple[int, int]) -> None:
        if self._t is not None:
            dt = max(t - self._t, IR_PERIOD_S)
            for k in (0, 1):
                self._wanted[k] += abs(self.commanded[k]) * dt
                self._made[k] += math.copysign(1.0, self.commanded[k]) * change[k] if self.commanded[k] else 0.0
            self._n += 1
        self._t = t
        if self._n < FOLLOW_READINGS:
            return
        for k, wheel in enumerate(("left", "right")):
            if self._wanted[k] >= FOLLOW_MIN_STEPS and self._made[k] < FOLLOW_FRACTION * self._wanted[k]:
                raise UserError(f"calibration: the {wheel} wheel's step counter does not follow the wheel: "
                                f"{self._made[k]:.0f} steps counted its way in {self._n} readings where "
                                f"{self._wanted[k]:.0f} were commanded (a blocked wheel, a dead or frozen counter?)")
        self._n, self._wanted, self._made = 0, [0.0, 0.0], [0.0, 0.0]


def expected(pose: tuple[float, float, float], curve: np.ndarray) -> tuple[tuple[float, bool], ...]:
    """Per sensor, the simulated e-puck's mean reading in that pose in front of the wall, and whether the
    wall is within its range; curve: the rows of sim.epuck.curve_table. The wall's face is the plane
    x = BODY_RADIUS of the start's frame."""
    from sim.kernels import ir_response  # numba: loaded only when a calibration is fitted

    x, y, h = pose
    c, s = math.cos(h), math.sin(h)
    out = []
    for (px, py), a in zip(epuck.IR_POSITIONS, epuck.IR_HEADINGS):
        ux = math.cos(h + a)
        d = (epuck.BODY_RADIUS - (x + px * c - py * s)) / ux if ux > 1e-9 else math.inf
        out.append((float(ir_response(d, curve)[0]), d < epuck.IR_RANGE))
    return tuple(out)


def fit(samples: list[Sample], robot: str = "", ir_curve: str = epuck.DEFAULT_IR_CURVE) -> Calibration:
    """Each sensor's raw = gain * sim + offset by least squares over its readings clear of the ADC's limits
    (CLIP_MARGIN: a clipped reading says nothing of the gain); UserError, one line naming every sensor
    at fault, for sensors that saw the wall in too few such readings or whose readings do not rise as
    they come nearer."""
    curve = epuck.curve_table(ir_curve)
    sim = np.array([expected(s.pose, curve) for s in samples])  # samples x sensors x (mean, in range)
    exp, hit = sim[..., 0], sim[..., 1].astype(bool)
    raw = np.array([s.prox for s in samples], dtype=float)
    gains, offsets, rms, counts = [], [], [], []
    few, steep = [], []
    for k in range(N_IR):
        x, y = exp[:, k], raw[:, k]
        use = (y > CLIPPED) & (y < SATURATED)
        near = use & hit[:, k]
        gain = offset = 0.0
        if near.sum() >= MIN_SAMPLES and np.ptp(x[near]) > 0:
            gain, offset = np.polyfit(x[use], y[use], 1)
            for _ in range(REFITS if gain > 0 else 0):
                use = (gain * x * (1 - CLIP_MARGIN) + offset > CLIPPED) & (gain * x * (1 + CLIP_MARGIN) + offset < SATURATED)
                near = use & hit[:, k]
                if near.sum() < MIN_SAMPLES or np.ptp(x[near]) == 0:
                    break
                gain, offset = np.polyfit(x[use], y[use], 1)
        if near.sum() < MIN_SAMPLES or np.ptp(x[near]) == 0:
            clipped = int((hit[:, k] & ((y <= CLIPPED) | (y >= SATURATED))).sum())
            few.append(f"ps{k} {int(near.sum())}" + (f" ({clipped} more clipped at 0 or {SATURATED})" if clipped else ""))
            continue
        if not GAIN_RANGE[0] <= gain <= GAIN_RANGE[1]:
            steep.append(f"ps{k} {gain:.3g}")
            continue
        mapped = (y[near] - offset) / gain
        gains.append(float(gain))
        offsets.append(float(offset))
        rms.append(float(np.sqrt(np.mean((mapped - x[near]) ** 2))))
        counts.append(int(near.sum()))
    if few or steep:
        problems = ([f"readings with the wall in range, between the ADC's limits (at least {MIN_SAMPLES} needed): "
                     + ", ".join(few)] if few else []) + \
                   ([f"gain against the sim outside [{GAIN_RANGE[0]:g}, {GAIN_RANGE[1]:g}]: " + ", ".join(steep)]
                    if steep else [])
        raise UserError(f"calibration: {'; '.join(problems)}; was the robot's front touching a flat wall?")
    created = datetime.now(timezone.utc).isoformat(timespec="seconds")
    return Calibration(tuple(gains), tuple(offsets), tuple(rms), tuple(counts), robot, ir_curve, created)
