"""The control loop every controller runs in, on any Robot (section 4.2's sensing schedule).

Each control period: read the IR; if no obstacle is sensed and CAMERA_PERIOD_S has passed since the
last frame, read the camera and find the marker; classify the antigen (Table 1); let the controller
choose wheel speeds; drive; step. `Senses` is the sensing part, which the Gymnasium environment
(gymenv) shares; `step_record` is one step as `seedtool run` logs it and a film draws it.
"""

from __future__ import annotations

from collections.abc import Callable
from typing import Protocol

from seeds.antigens import OBSTACLE_THRESHOLD, Perception, Sensed
from seeds.odometry import OdometryCheck
from seeds.robot import CAMERA_PERIOD_S, IR_PERIOD_S, Observation, Robot, Status
from seeds.vision import CAMERA_HEIGHT, CAMERA_WIDTH, find_marker

_CLOCK_SLACK = 1e-6  # IR ticks are multiples of 192 ms; absorb float round-off in the camera schedule


class Controller(Protocol):
    """Chooses wheel speeds from the sensed antigen; learns from the sequence it is shown."""

    def act(self, sensed: Sensed, t: float) -> tuple[float, float]: ...


class Senses:
    """One control period's sensing: the IR, and the camera when no obstacle is sensed and CAMERA_PERIOD_S
    has passed since the last frame, classified into the antigen (Table 1). With an OdometryCheck, the
    reading's wheel steps are passed on as it judges them (None for an impossible reading)."""

    def __init__(self, odometry: OdometryCheck | None = None) -> None:
        self.perception = Perception()
        self.odometry = odometry
        self._last_frame = -CAMERA_PERIOD_S

    def sense(self, robot: Robot) -> tuple[Observation, Sensed]:
        obs = robot.read()
        marker, camera = False, None
        if max(obs.prox) < OBSTACLE_THRESHOLD and obs.t - self._last_frame >= CAMERA_PERIOD_S - _CLOCK_SLACK:
            marker, camera = seen(robot.look())
            self._last_frame = obs.t
        steps = obs.odometry if self.odometry is None else self.odometry.check(obs.t, obs.odometry)
        return obs, self.perception.update(obs.prox, marker, steps, camera)


def seen(frame) -> tuple:
    """(the marker found in a camera frame or None, the frame's bytes for the log when it is of the paper's
    size, which every Robot gives, else None)."""
    camera = frame.tobytes() if frame.shape == (CAMERA_HEIGHT, CAMERA_WIDTH, 3) else None
    return find_marker(frame), camera


def run(
    robot: Robot,
    controller: Controller,
    *,
    max_time: float | None = None,
    on_step: Callable[[float, Sensed, tuple[float, float]], bool | None] | None = None,
    odometry: OdometryCheck | None = None,
) -> Status | None:
    """Run until the supervisor says done (sim), max_time seconds have passed or on_step returns True (True
    itself: any other value goes on); the final Status. odometry: judges each reading's wheel steps
    against the commands (seeds.odometry)."""
    senses = Senses(odometry)
    while True:
        obs, sensed = senses.sense(robot)
        speeds = controller.act(sensed, obs.t)
        robot.drive(*speeds)
        if odometry is not None:
            odometry.commanded(*speeds)
        if on_step is not None and on_step(obs.t, sensed, speeds) is True:
            return robot.status()
        robot.step()
        status = robot.status()
        if status is not None and status.done:
            return status
        if max_time is not None and obs.t + IR_PERIOD_S >= max_time - _CLOCK_SLACK:
            return status


def step_record(t: float, sensed: Sensed, speeds, poses=None, status: Status | None = None,
                odometer=None) -> dict:
    """The step record `seedtool run` logs (a line of steps.jsonl) and a frame is drawn from: the time,
    the antigen, the wheels, the odometry (the reading's wheel steps, or None) and, with an odometer
    (seeds.odometry.Odometer, one per run), the pose they integrate to (odometry_pose, else None), the
    IR, the marker (x, size) as sensed and the camera frame when one was read this
    period (hex, RGB row by row); with poses (the mission robot's first, then its dummies'), where the
    robots were; with a supervisor's status, its doors, collisions and stalls."""
    marker = sensed.marker
    odometry = sensed.odometry
    record = {"t": round(t, 3), "antigen": int(sensed.antigen), "left": speeds[0], "right": speeds[1],
              "odometry": None if odometry is None else list(odometry),
              "odometry_pose": None if odometry is None or odometer is None else
              [round(v, 4) for v in odometer.update(odometry)],
              "prox": list(sensed.prox),
              "marker": None if marker is None else [round(marker.x, 4), round(marker.size, 4)],
              "camera": None if sensed.camera is None else sensed.camera.hex()}
    if poses:
        record["pose"] = _rounded(poses[0])
        if len(poses) > 1:
            record["dummies"] = [_rounded(p) for p in poses[1:]]
    if status is not None:
        record["doors"], record["collisions"] = status.doors, status.collisions
        record["stalls"], record["stalled_s"] = status.stalls, round(status.stalled_s, 3)
    return record


def _rounded(pose) -> list[float]:
    return [round(float(v), 5) for v in pose]  # 10 um: far below a pixel
