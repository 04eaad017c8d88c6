"""Wheel odometry: the e-puck's step counters, unwrapped on the host, and the pose they integrate to.

Every e-puck link reports each wheel's stepper-motor position as a signed 16-bit counter that wraps
(research/epuck.md 4b, 5; GCtronic's e-puck library keeps it in a 16-bit `int`, `e_motors.c`, and
their ROS driver counts the overflows, `epuck2_driver_cpp.cpp`). `StepCounters` turns successive raw
readings into steps since the first one; `Odometer` dead-reckons a pose from the cumulative steps.

A stepper's counter counts the steps it was commanded, not the ground it covered: a wheel that slips
against a wall still counts (docs/runtime.md, *Cycle evidence*). So a change of the counts larger than
the commanded speeds allow is impossible (a damaged reply, a counter that jumps): `OdometryCheck` flags
such readings and leaves their change out of the steps it passes on.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

from seeds.robot import IR_PERIOD_S, SPEED_UNIT_RAD_S

STEPS_PER_REV = 1000  # research/epuck.md 1: 20 steps/rev stepper x 50:1 gear
STEP_RAD = 2 * math.pi / STEPS_PER_REV  # one step of the wheel in radians
STEPS_PER_UNIT = SPEED_UNIT_RAD_S / STEP_RAD  # 1.0870 steps/s per paper speed unit (section 3)
WHEEL_RADIUS = 0.0205  # research/epuck.md 1: wheel radius 20.5 mm (Webots guide)
AXLE = 0.052  # research/epuck.md 1: wheels 52 mm apart
STEP_M = STEP_RAD * WHEEL_RADIUS  # travel of one step at the rim, 0.129 mm
COUNTER_SPAN = 1 << 16  # the counters are signed 16-bit on the robot
COUNTER_MIN, COUNTER_MAX = -(1 << 15), (1 << 15) - 1
# Our choice: between two readings a wheel may turn up to (1 + ODOMETRY_TOLERANCE) times the steps its
# commanded speed makes in the time between them (a reading delayed by up to two periods on a slow
# link, a command that takes effect a period late) plus ODOMETRY_SLACK_STEPS (whole steps/s on the
# link, clock jitter); a reading whose change is larger is impossible. Counters that jump every reply
# exceed it 20-fold or more (the probe: 45 m of path in 6 s, where the top speed allows 0.8 m).
ODOMETRY_TOLERANCE = 2.0
ODOMETRY_SLACK_STEPS = 10


def wrap16(steps: int) -> int:
    """A cumulative count as the robot's signed 16-bit counter holds it."""
    return (int(steps) - COUNTER_MIN) % COUNTER_SPAN + COUNTER_MIN


class StepCounters:
    """Raw (left, right) counters -> steps since the first reading, across any number of wrap-arounds.

    Between two readings a wheel must turn less than half the counter's span (32 768 steps, 33 s at the
    firmware's top speed), which every control period does. After `rebase()` (a reconnect: the robot may
    have rebooted and zeroed its counters) the next reading continues the total without a jump.
    """

    def __init__(self) -> None:
        self.total = [0, 0]
        self._last: tuple[int, int] | None = None

    def update(self, raw: tuple[int, int]) -> tuple[int, int]:
        if self._last is not None:
            for k in (0, 1):
                self.total[k] += wrap16(raw[k] - self._last[k])
        self._last = (int(raw[0]), int(raw[1]))
        return self.total[0], self.total[1]

    def rebase(self) -> None:
        self._last = None


class Odometer:
    """The pose (x, y, heading) that cumulative (left, right) steps integrate to, from (0, 0, 0) at the
    first reading: each change of the counts is an arc, integrated at its mid heading."""

    def __init__(self) -> None:
        self.pose = (0.0, 0.0, 0.0)
        self._last: tuple[int, int] | None = None

    def update(self, steps: tuple[int, int]) -> tuple[float, float, float]:
        if self._last is not None:
            dl, dr = (steps[0] - self._last[0]) * STEP_M, (steps[1] - self._last[1]) * STEP_M
            x, y, h = self.pose
            dh = (dr - dl) / AXLE
            d, mid = (dl + dr) / 2, h + dh / 2
            self.pose = (x + d * math.cos(mid), y + d * math.sin(mid), math.remainder(h + dh, math.tau))
        self._last = (steps[0], steps[1])
        return self.pose


@dataclass(frozen=True, slots=True)
class OdometryVerdict:
    """One reading's change of the counts (left, right steps) against the most the commands allow."""

    change: tuple[int, int]
    allowed: tuple[float, float]

    @property
    def impossible(self) -> bool:
        return any(abs(c) > a for c, a in zip(self.change, self.allowed))


class OdometryCheck:
    """Flags readings whose wheel travel exceeds what the commanded speeds allow (ODOMETRY_TOLERANCE).

    Tell it every command (`commanded`, in the paper's speed units) and every reading's cumulative steps
    (`check`); it returns the steps to use: the robot's own while every change is possible, a flagged
    reading's None (no motion known), and after one the robot's less every impossible change, so the
    pose never takes a jump. `flagged` counts the impossible readings, `last` is the last verdict and
    `reported` the last reading's steps as the robot reported them."""

    def __init__(self) -> None:
        self.flagged = 0
        self.last: OdometryVerdict | None = None
        self.reported: tuple[int, int] | None = None
        self._commands = ((0.0, 0.0), (0.0, 0.0))  # the two last commands: one may still act a period late
        self._raw: tuple[int, int] | None = None
        self._t = 0.0
        self._total = (0, 0)

    def commanded(self, left: float, right: float) -> None:
        self._commands = (self._commands[1], (left, right))

    def check(self, t: float, raw: tuple[int, int] | None) -> tuple[int, int] | None:
        self.reported = raw
        if raw is None:
            self.last = None
            return None
        if self._raw is None:  # the first reading: nothing to compare with
            self._raw, self._t, self._total = raw, t, raw
            self.last = OdometryVerdict((0, 0), (0.0, 0.0))
            return raw
        dt = max(t - self._t, IR_PERIOD_S)  # a lock-step robot's time counts periods; a late reading covers more
        change = (raw[0] - self._raw[0], raw[1] - self._raw[1])
        allowed = tuple(max(abs(a[k]) for a in self._commands) * STEPS_PER_UNIT * dt * (1 + ODOMETRY_TOLERANCE)
                        + ODOMETRY_SLACK_STEPS for k in (0, 1))
        self._raw, self._t = raw, t
        self.last = OdometryVerdict(change, allowed)
        if self.last.impossible:
            self.flagged += 1
            return None
        self._total = (self._total[0] + change[0], self._total[1] + change[1])
        return self._total
