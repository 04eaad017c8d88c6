"""Antigens: what the sensors say, coded 0-7 as in Table 1 (section 4.1)."""

from __future__ import annotations

from dataclasses import dataclass
from enum import IntEnum

from seeds.vision import Blob

OBSTACLE_THRESHOLD = 250  # section 4.1: an obstacle is detected if V_max is "250 or more"
COLLISION_THRESHOLD = 2400  # section 4.1: the distance is "collision" if V_max is "2400 or more"
RIGHT_SENSORS = (0, 1, 2)  # section 4.1: orientation "right" if I_max is sensor 0, 1 or 2
REAR_SENSORS = (3, 4)  # section 4.1: "rear" if it is 3 or 4
LEFT_SENSORS = (5, 6, 7)  # section 4.1: "left" if it is 5, 6 or 7


class Antigen(IntEnum):
    """Table 1: antigen codes and names."""

    MARKER_UNSEEN = 0
    MARKER_SEEN = 1
    NEAR_RIGHT = 2
    NEAR_REAR = 3
    NEAR_LEFT = 4
    COLLISION_RIGHT = 5
    COLLISION_REAR = 6
    COLLISION_LEFT = 7

    @property
    def label(self) -> str:
        return ANTIGEN_NAMES[self]

    @property
    def is_obstacle(self) -> bool:
        return self >= Antigen.NEAR_RIGHT


ANTIGEN_NAMES = {  # Table 1, "Name" column
    Antigen.MARKER_UNSEEN: "Marker unseen",
    Antigen.MARKER_SEEN: "Marker seen",
    Antigen.NEAR_RIGHT: "Obstacle near right",
    Antigen.NEAR_REAR: "Obstacle near rear",
    Antigen.NEAR_LEFT: "Obstacle near left",
    Antigen.COLLISION_RIGHT: "Collision right",
    Antigen.COLLISION_REAR: "Collision rear",
    Antigen.COLLISION_LEFT: "Collision left",
}
N_ANTIGENS = len(Antigen)  # y = 8 (section 4.2)

_SIDE_OFFSET = {i: 0 for i in RIGHT_SENSORS} | {i: 1 for i in REAR_SENSORS} | {i: 2 for i in LEFT_SENSORS}
_NEAR = (Antigen.NEAR_RIGHT, Antigen.NEAR_REAR, Antigen.NEAR_LEFT)  # by side offset
_COLLISION = (Antigen.COLLISION_RIGHT, Antigen.COLLISION_REAR, Antigen.COLLISION_LEFT)


def strongest(prox) -> tuple[int, int]:
    """(I_max, V_max): the sensor with the maximum reading and that reading (lowest index on ties)."""
    v_max = max(prox)
    return list(prox).index(v_max), int(v_max)


def is_obstacle(prox) -> bool:
    return max(prox) >= OBSTACLE_THRESHOLD


def classify(prox, marker_seen: bool) -> Antigen:
    """Table 1 from 8 raw IR values and the blob finder's verdict; an obstacle overrides the marker."""
    return _classified(*strongest(prox), marker_seen)


def _classified(i_max: int, v_max: int, marker_seen: bool) -> Antigen:
    if v_max < OBSTACLE_THRESHOLD:
        return Antigen.MARKER_SEEN if marker_seen else Antigen.MARKER_UNSEEN
    if v_max >= COLLISION_THRESHOLD:
        return _COLLISION[_SIDE_OFFSET[i_max]]
    return _NEAR[_SIDE_OFFSET[i_max]]


@dataclass(frozen=True, slots=True)
class Sensed:
    """One control step's antigen with the context that Table 4's context-dependent rows need."""

    antigen: Antigen
    i_max: int
    v_max: int
    marker: Blob | None  # the marker as last seen by the camera; None when unseen
    nears: int  # consecutive "near" readings, this one included (0 if this is not a near)
    collisions: int  # consecutive "collision" readings, this one included
    odometry: tuple[int, int] | None = None  # the reading's cumulative wheel steps, where the robot has them
    prox: tuple[int, ...] = ()  # the 8 raw IR values it was classified from
    camera: bytes | None = None  # the frame read this period (RGB, row by row), None when the camera was not read


class Perception:
    """Turns successive readings into Sensed values, remembering the last camera verdict.

    The camera is only read every CAMERA_PERIOD_S and never while an obstacle is sensed (section 4.2);
    between frames the last blob stands.
    """

    def __init__(self) -> None:
        self.marker: Blob | None = None
        self._nears = 0
        self._collisions = 0

    def update(self, prox, marker: Blob | None | bool = False, odometry: tuple[int, int] | None = None,
               camera: bytes | None = None) -> Sensed:
        """prox: 8 raw IR values; marker: a new blob verdict (Blob or None), or False if no frame was read;
        odometry: the reading's wheel steps (seeds.robot.Observation) and camera: the frame the verdict came
        from, passed on."""
        if marker is not False:
            self.marker = marker
        i_max, v_max = strongest(prox)
        antigen = _classified(i_max, v_max, self.marker is not None)
        if antigen >= Antigen.COLLISION_RIGHT:
            self._collisions += 1
            self._nears = 0
        elif antigen >= Antigen.NEAR_RIGHT:
            self._nears += 1
            self._collisions = 0
        else:
            self._nears = self._collisions = 0
        return Sensed(antigen, i_max, v_max, self.marker, self._nears, self._collisions, odometry, tuple(prox), camera)
