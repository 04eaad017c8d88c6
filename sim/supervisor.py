"""The supervisor (section 4.2): times the run, counts collisions, opens and closes the doors, keeps
the dummy robots in the mission robot's room, detects the finish and applies the time limit.

A collision is the onset of Table 1's collision distance in the mission robot's own IR readings: a
control step whose reading has V_max >= 2400 after one with V_max < 2400. The paper says "the control
code also records the number of collisions" (section 4.2), i.e. from the sensors, and counting from
the readings means a real e-puck's runs are scored exactly like simulated ones. Pressing against a
wall is one collision; backing off and bumping into it again is another.

A stall is a period without progress: every position of the mission robot over the last
STALL_WINDOW_S lies within STALL_RADIUS_M of their mean (checked every STALL_CHECK_STEPS control
periods). It is stuck, turning on the spot, or cycling in a small area. The stall ends (the robot has
escaped) once the robot is farther than STALL_ESCAPE_M from that mean, the centre of the area it was
confined to. The constants are our choice (docs/sim.md).
"""

from __future__ import annotations

import numpy as np

from seeds.antigens import COLLISION_THRESHOLD
from seeds.robot import IR_PERIOD_S, Status
from sim.world import Segment, World

TIME_LIMIT_S = 1250.0  # section 4.2: "Each robot is given 1250 seconds to reach the end-point"
PENALTY_BY_DOORS_S = (1000.0, 750.0, 500.0)  # section 4.2: penalties for 0, 1 and 2 doors passed
STALL_WINDOW_S = 20.0  # our choice: 20 s at a modest 400 speed units (0.056 m/s) is 1.1 m of travel
STALL_RADIUS_M = 0.35  # our choice: a 70 cm disc holds a robot pinned, spinning or looping in a dead end
STALL_CHECK_STEPS = 5  # our choice: test the window about once a second (0.96 s)
STALL_ESCAPE_M = 0.5  # our choice: out of the confining disc by more than a robot length, so no flicker


def penalty(doors: int) -> float:
    """Section 4.2; a world with more doors keeps the two-door penalty for two or more."""
    return PENALTY_BY_DOORS_S[min(doors, len(PENALTY_BY_DOORS_S) - 1)]


def crosses(a: tuple[float, float], b: tuple[float, float], seg: Segment) -> bool:
    """Does the move a -> b cross the segment?"""

    def side(p, q, r) -> float:
        return (q[0] - p[0]) * (r[1] - p[1]) - (q[1] - p[1]) * (r[0] - p[0])

    d1, d2 = side(seg.a, seg.b, a), side(seg.a, seg.b, b)
    d3, d4 = side(a, b, seg.a), side(a, b, seg.b)
    return d1 * d2 <= 0 and d3 * d4 <= 0 and (d1 != 0 or d2 != 0)


class Supervisor:
    def __init__(self, world: World):
        self.world = world
        self.reset()

    def reset(self) -> None:
        self.steps = 0
        self.time_s = 0.0
        self.room = 0
        self.doors = 0
        self.collisions = 0
        self.completed = False
        self.pending_door: int | None = None  # passed, but the robot is still in the doorway
        self._colliding = False
        self._counted_step = -1
        self.stalls = 0
        self.stall_intervals: list[tuple[float, float]] = []  # (detected, escaped) times of finished stalls
        self._path = np.zeros((round(STALL_WINDOW_S / IR_PERIOD_S), 2))  # the last window's positions, a ring
        self._stalled_since: float | None = None
        self._stall_centre = (0.0, 0.0)

    def reading(self, v_max: int) -> None:
        """Count a collision at the onset of V_max >= 2400; one reading per control step counts."""
        if self._counted_step == self.steps:
            return
        self._counted_step = self.steps
        colliding = v_max >= COLLISION_THRESHOLD
        if colliding and not self._colliding:
            self.collisions += 1
        self._colliding = colliding

    def moved(self, before: tuple[float, float], after: tuple[float, float]) -> bool:
        """Update for the mission robot's move; True if it has just changed room."""
        self._track(after)
        if not self.completed and crosses(before, after, self.world.finish):
            self.completed = True
        room = self.world.room_of(*after)
        if room == self.room + 1:
            self.room = room
            self.doors = room
            self.pending_door = room - 1
            return True
        return False

    def _track(self, pos: tuple[float, float]) -> None:
        """Stall detection over the ring of the last STALL_WINDOW_S of positions (one per control step)."""
        path, n = self._path, self.steps
        path[n % len(path)] = pos
        if self._stalled_since is not None:
            cx, cy = self._stall_centre
            if (pos[0] - cx) ** 2 + (pos[1] - cy) ** 2 > STALL_ESCAPE_M ** 2:
                self.stall_intervals.append((self._stalled_since, self.time_s))
                self._stalled_since = None
        elif n >= len(path) and n % STALL_CHECK_STEPS == 0:
            centre = path.mean(axis=0)
            if float(np.square(path - centre).sum(axis=1).max()) <= STALL_RADIUS_M ** 2:
                self._stalled_since, self._stall_centre = self.time_s, (float(centre[0]), float(centre[1]))
                self.stalls += 1

    def stall_spans(self) -> list[tuple[float, float]]:
        """(detected, escaped) times of every stall so far; one still going ends now."""
        open_ = [] if self._stalled_since is None else [(self._stalled_since, self.time_s)]
        return self.stall_intervals + open_

    def stall_durations(self) -> list[float]:
        """Seconds from detection to escape of every stall so far; one still going counts until now."""
        return [b - a for a, b in self.stall_spans()]

    def tick(self, dt: float) -> None:
        self.steps += 1
        self.time_s = self.steps * dt  # no drift from summing the period thousands of times

    @property
    def done(self) -> bool:
        return self.completed or self.time_s >= TIME_LIMIT_S - 1e-9

    def status(self) -> Status:
        t_i = self.time_s if self.completed else TIME_LIMIT_S + penalty(self.doors)
        return Status(self.time_s, self.doors, self.collisions, self.completed, self.done, t_i,
                      stalls=self.stalls, stalled_s=sum(self.stall_durations()))
