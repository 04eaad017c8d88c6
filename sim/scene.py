"""A World built in one pybullet client: static solids, doors, markers and e-puck bodies, and the
ray and contact queries the robots use.

The robots are kinematic: pybullet gives their collision geometry, contact normals and depths, and
the rays of their IR sensors and camera; their motion is the exact differential-drive arc, pushed
out of any penetration along the contact normal (so a robot slides along a wall, never through it).
"""

from __future__ import annotations

import math

import numpy as np
import pybullet as p

from sim.epuck import BODY_HEIGHT, BODY_RADIUS
from sim.world import MARKER_DEPTH, Colour, Wall, World

RAYS = 1  # pybullet's ray tests are group 1 (Bullet's DefaultFilter): every body's mask has it, or rays miss it
MARKERS = 2  # collision groups: paint on the walls, seen by the camera only
ROBOT_GROUPS = (4, 8, 16, 32, 64, 128)  # one group per e-puck, so rays can skip their own body
SOLID = 256  # walls, doors and obstacles
_PARKED = (0.0, 0.0, -10.0)  # where an open door waits, out of everything's way
FLOOR_COLOUR: Colour = (110, 110, 105)
BACKGROUND_COLOUR: Colour = (235, 235, 235)
ROBOT_COLOUR: Colour = (70, 75, 70)
_FLOOR_PIXEL, _BACKGROUND_PIXEL = bytes(FLOOR_COLOUR), bytes(BACKGROUND_COLOUR)


class Scene:
    def __init__(self, world: World, n_robots: int, gui: bool = False):
        if n_robots > len(ROBOT_GROUPS):
            raise ValueError(f"at most {len(ROBOT_GROUPS)} robots per scene")
        self.world = world
        self.cid = p.connect(p.GUI if gui else p.DIRECT)
        if gui:
            p.configureDebugVisualizer(p.COV_ENABLE_GUI, 0, physicsClientId=self.cid)
            x0, y0, x1, y1 = world.bounds
            p.resetDebugVisualizerCamera(max(x1 - x0, y1 - y0) * 0.9, 0, -75,
                                         [(x0 + x1) / 2, (y0 + y1) / 2, 0], physicsClientId=self.cid)
            floor = p.createVisualShape(p.GEOM_BOX, halfExtents=[(x1 - x0) / 2, (y1 - y0) / 2, 0.0005],
                                        rgbaColor=_rgba(FLOOR_COLOUR), physicsClientId=self.cid)
            p.createMultiBody(0, -1, floor, [(x0 + x1) / 2, (y0 + y1) / 2, -0.0005], physicsClientId=self.cid)
        self.looks: dict[int, tuple[Colour, float, float]] = {}  # body -> (colour, bottom z, top z)
        self.wall_colour = world.walls[0].colour if world.walls else BACKGROUND_COLOUR
        for w in world.walls:
            self._wall(w, SOLID)
        for o in world.obstacles:
            if o.shape == "box":
                half = [o.size[0] / 2, o.size[1] / 2, o.height / 2]
                self._body(p.GEOM_BOX, half, (o.center[0], o.center[1]), o.yaw, o.height, o.colour, SOLID)
            else:
                self._body(p.GEOM_CYLINDER, o.radius, o.center, 0.0, o.height, o.colour, SOLID)
        markers = set()
        for m in world.markers:
            body = self._body(p.GEOM_BOX, [m.seg.length / 2, MARKER_DEPTH / 2, (m.z[1] - m.z[0]) / 2],
                              m.seg.midpoint, m.seg.angle, m.z[1] - m.z[0], m.colour, MARKERS, z0=m.z[0])
            self.looks[body] = (m.colour, m.z[0], m.z[1])
            markers.add(body)
        self.doors = [self._wall(d, SOLID) for d in world.doors]
        self.solids = {b for b, look in self.looks.items() if b not in markers}
        self._door_poses = [p.getBasePositionAndOrientation(b, physicsClientId=self.cid) for b in self.doors]
        self.robots = []
        for k in range(n_robots):
            self.robots.append(self._body(p.GEOM_CYLINDER, BODY_RADIUS, (0.0, 0.0), 0.0, BODY_HEIGHT,
                                          ROBOT_COLOUR, ROBOT_GROUPS[k], mass=0.15, z0=0.001))
        self.robot_mask = [SOLID | sum(g for j, g in enumerate(ROBOT_GROUPS[:n_robots]) if j != k)
                           for k in range(n_robots)]
        self._pixel_looks = {b: (bytes(c), z0, z1) for b, (c, z0, z1) in self.looks.items()}
        self._wall_pixel = bytes(self.wall_colour)
        self.open_doors()

    def _wall(self, w: Wall, group: int) -> int:
        half = [w.seg.length / 2 + w.thickness / 2, w.thickness / 2, w.height / 2]
        return self._body(p.GEOM_BOX, half, w.seg.midpoint, w.seg.angle, w.height, w.colour, group)

    def _body(self, geom, size, centre, yaw, height, colour, group, mass=0.0, z0=0.0) -> int:
        cid = self.cid
        if geom == p.GEOM_BOX:
            col = p.createCollisionShape(geom, halfExtents=size, physicsClientId=cid)
            vis = p.createVisualShape(geom, halfExtents=size, rgbaColor=_rgba(colour), physicsClientId=cid)
        else:
            col = p.createCollisionShape(geom, radius=size, height=height, physicsClientId=cid)
            vis = p.createVisualShape(geom, radius=size, length=height, rgbaColor=_rgba(colour), physicsClientId=cid)
        body = p.createMultiBody(mass, col, vis, [centre[0], centre[1], z0 + height / 2],
                                 p.getQuaternionFromEuler([0, 0, yaw]), physicsClientId=cid)
        # a robot collides with solids and robots; solids and markers only with robots, so overlapping
        # obstacles never form pairs in the broadphase (500 of them cost 70 ms per contact query)
        mask = RAYS | sum(ROBOT_GROUPS) | (SOLID if group in ROBOT_GROUPS else 0)
        p.setCollisionFilterGroupMask(body, -1, group, mask, physicsClientId=cid)
        self.looks[body] = (colour, z0, z0 + height)
        return body

    # Doors

    def open_doors(self) -> None:
        for body in self.doors:
            p.resetBasePositionAndOrientation(body, _PARKED, (0, 0, 0, 1), physicsClientId=self.cid)

    def refresh(self) -> None:
        """Bring pybullet's broadphase and contact caches up to date with bodies moved by hand."""
        p.performCollisionDetection(physicsClientId=self.cid)

    def close_door(self, k: int) -> None:
        pos, orn = self._door_poses[k]
        p.resetBasePositionAndOrientation(self.doors[k], pos, orn, physicsClientId=self.cid)
        self.refresh()  # near_solid reads the broadphase

    # Robots

    def place(self, k: int, x: float, y: float, heading: float) -> None:
        p.resetBasePositionAndOrientation(self.robots[k], (x, y, 0.001 + BODY_HEIGHT / 2),
                                          (0.0, 0.0, math.sin(heading / 2), math.cos(heading / 2)),
                                          physicsClientId=self.cid)

    def near_solid(self, k: int, x: float, y: float, margin: float) -> bool:
        """Could robot k at (x, y) touch a wall, door or obstacle? A cheap broadphase AABB query."""
        r = BODY_RADIUS + margin
        hits = p.getOverlappingObjects((x - r, y - r, 0.0), (x + r, y + r, BODY_HEIGHT), physicsClientId=self.cid)
        return hits is not None and any(h[0] in self.solids for h in hits)

    def contacts(self, k: int) -> list[tuple[float, float, float]]:
        """(depth, nx, ny) for everything within the contact threshold of robot k; depth < 0 = inside.

        The normal points from the other body towards the robot: moving along it separates them.
        """
        p.performCollisionDetection(physicsClientId=self.cid)
        out = []
        body = self.robots[k]
        for c in p.getContactPoints(bodyA=body, physicsClientId=self.cid):
            n = c[7]
            out.append((c[8], n[0], n[1]) if c[1] == body else (c[8], -n[0], -n[1]))
        return out

    def rays(self, k: int, starts, ends, mask: int):
        """pybullet ray hits (object id, fraction, normal) for robot k's rays, its own body skipped."""
        return p.rayTestBatch(starts, ends, collisionFilterMask=mask, physicsClientId=self.cid)

    def render_row(self, hits, cam_z: float, distances, tan_rows, cos_cols, lighting: float = 1.0) -> np.ndarray:
        """A rows x columns RGB image from one horizontal ray per column: every solid is a vertical
        extrusion, so row r of column c sees the hit surface at height cam_z + d cos_c tan_r (d the
        ray's length to the hit), the floor below that and the background above the solid's top."""
        looks = self._pixel_looks
        floor, background, wall = _FLOOR_PIXEL, _BACKGROUND_PIXEL, self._wall_pixel
        lowest, highest = min(tan_rows), max(tan_rows)
        columns = []
        for hit, length, cos_c in zip(hits, distances, cos_cols):
            depth = hit[2] * length * cos_c
            look = looks.get(hit[0])
            if look is not None and look[1] <= cam_z + depth * lowest and cam_z + depth * highest <= look[2]:
                columns.append(look[0] * len(tan_rows))  # the whole column sees the hit surface
                continue
            column = []
            for tan_r in tan_rows:
                z = cam_z + depth * tan_r
                if z < 0.0:
                    column.append(floor)
                elif look is None or z > look[2]:
                    column.append(background)
                elif z < look[1]:  # below a marker: the wall it is painted on
                    column.append(wall)
                else:
                    column.append(look[0])
            columns.append(b"".join(column))
        img = np.frombuffer(b"".join(columns), dtype=np.uint8).reshape(len(hits), len(tan_rows), 3).transpose(1, 0, 2)
        if lighting != 1.0:
            img = np.clip(img * lighting, 0, 255).astype(np.uint8)
        return img

    def close(self) -> None:
        if p.isConnected(self.cid):
            p.disconnect(self.cid)


def _rgba(colour: Colour) -> list[float]:
    return [colour[0] / 255, colour[1] / 255, colour[2] / 255, 1.0]
