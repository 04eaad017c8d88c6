"""Stalls as the supervisor measures them (sim/supervisor.py): no progress over a window, and the
escape; in the Status of a real simulated run."""

from __future__ import annotations

import math

import pytest

from seeds.robot import IR_PERIOD_S
from sim.supervisor import STALL_ESCAPE_M, STALL_RADIUS_M, STALL_WINDOW_S, Supervisor
from sim.world import load_world


def drive(sup: Supervisor, path) -> None:
    """Feed positions as SimRobot.step does: tick, then the move."""
    before = sup.world.start[:2]
    for pos in path:
        sup.tick(IR_PERIOD_S)
        sup.moved(before, pos)
        before = pos


def steps(seconds: float) -> int:
    return round(seconds / IR_PERIOD_S)


@pytest.fixture
def sup():
    return Supervisor(load_world("world1"))


def test_a_pinned_robot_stalls_once_after_the_window_and_the_stall_lasts(sup):
    drive(sup, [(0.5, 0.5)] * steps(30))
    assert sup.stalls == 1 and sup.status().stalls == 1
    (duration,) = sup.stall_durations()
    assert duration == pytest.approx(30 - STALL_WINDOW_S, abs=1.0)  # detected once the window was full
    assert sup.status().stalled_s == pytest.approx(duration)
    assert sup.stall_intervals == []  # still going


def test_a_robot_that_keeps_moving_never_stalls(sup):
    v = 0.05  # m/s, slower than any useful behaviour
    drive(sup, [(0.3 + v * IR_PERIOD_S * i, 0.5) for i in range(steps(100))])
    assert sup.stalls == 0 and sup.stall_durations() == []


def test_looping_in_a_small_area_is_a_stall_and_leaving_it_is_the_escape(sup):
    r = STALL_RADIUS_M * 0.8
    loop = [(1.0 + r * math.cos(0.3 * i), 1.0 + r * math.sin(0.3 * i)) for i in range(steps(40))]
    away = [(1.0 + 0.02 * i, 1.0) for i in range(1, 60)]
    drive(sup, loop + away)
    assert sup.stalls == 1
    ((start, end),) = sup.stall_intervals
    assert start == pytest.approx(STALL_WINDOW_S, abs=1.0)
    escaped_at = len(loop) + math.floor(STALL_ESCAPE_M / 0.02) + 1  # first point farther than STALL_ESCAPE_M
    assert end == pytest.approx(escaped_at * IR_PERIOD_S, abs=2 * IR_PERIOD_S)
    assert sup.stall_durations() == [pytest.approx(end - start)]


def test_a_wider_loop_is_not_a_stall(sup):
    r = STALL_RADIUS_M * 1.3
    drive(sup, [(1.0 + r * math.cos(0.05 * i), 1.0 + r * math.sin(0.05 * i)) for i in range(steps(60))])
    assert sup.stalls == 0


def test_reset_forgets_the_stalls(sup):
    drive(sup, [(0.5, 0.5)] * steps(25))
    sup.reset()
    assert sup.stalls == 0 and sup.stall_durations() == [] and sup.status().stalled_s == 0


def test_a_simulated_robot_driving_into_a_wall_stalls():
    from sim.robot import SimRobot

    robot = SimRobot("world1", seed=0)
    try:
        for _ in range(steps(60)):  # backing into the west wall 25 cm behind the start, then pinned against it
            robot.read()
            robot.drive(-600, -600)
            robot.step()
        status = robot.status()
    finally:
        robot.close()
    assert status.stalls == 1 and status.stalled_s > 10
