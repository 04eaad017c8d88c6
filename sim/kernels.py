"""The simulator's compiled kernels (numba, cached on disk so that worker processes load them instead
of compiling them): the geometry of the compiled engine, and what every engine shares — the
differential-drive arc, the e-puck's ray layout, the IR response lookup with its noise and the
camera's row renderer.

A world is one float array of shapes, one row each (SHAPE_* columns): walls, doors and box obstacles
are oriented rectangles, cylinders are circles, markers are thin rectangles that the camera sees
and the IR does not; every shape is a vertical extrusion from z0 to z1, and exists while its SHAPE_ON is 1 (a door
is 0 while it is open). The robots are circles of BODY_RADIUS at `poses` (rows x, y, heading), from
ROBOT_Z0 to ROBOT_Z0 + BODY_HEIGHT. A ray is a horizontal segment at height z, a row (x0, y0, dx, dy);
its hit is the fraction of the segment to the nearest surface it enters from outside (a ray that
starts inside a shape does not see that shape, as pybullet's rays do not).

The e-puck's constants below are module globals, which numba compiles in (a kernel's call costs
about 0.25 us per array argument, the same order as its work). Numba's disk cache notices a change
to this file, not to the modules these constants come from (sim/epuck.py, seeds/vision.py), so at
import the constants compiled in are compared with the current ones and, if any differs, every
kernel is compiled afresh.
"""

from __future__ import annotations

import math

import numpy as np
from seeds.jit import njit

from seeds.vision import CAMERA_FOV_RAD, CAMERA_HEIGHT, CAMERA_WIDTH
from sim import epuck
from sim.epuck import BODY_HEIGHT, BODY_RADIUS, IR_MAX

BOX, CIRCLE, MARKER = 0, 1, 2  # SHAPE_KIND values: solid rectangle, solid circle, marker plate (no IR sees it)
# the columns of a shape row: kind, centre, orientation, half extents (a circle: radius, 0), z range,
# look (its row of the camera's looks: colour and z range), bounding box, and whether it exists now
SHAPE_KIND, SHAPE_X, SHAPE_Y, SHAPE_COS, SHAPE_SIN, SHAPE_HX, SHAPE_HY, SHAPE_Z0, SHAPE_Z1, SHAPE_LOOK = range(10)
SHAPE_XMIN, SHAPE_YMIN, SHAPE_XMAX, SHAPE_YMAX, SHAPE_ON = range(10, 15)
SHAPE_COLUMNS = 15
ROBOT_Z0 = 0.001  # a robot's body floats 1 mm above the floor
ROBOT_LOOK = 0  # the row of the looks that every robot has
NO_HIT = 2.0  # the fraction of a ray that hit nothing (any value above 1)
MAX_SUBSTEP_M = 0.012  # kinematic motion: travel per substep, under the 2 cm wall thickness and a third of the robot radius
PUSH_ITERATIONS = 6  # contact resolutions per substep (a corner needs two or three)

# The IR rays: each sensor's position and unit direction (x, y, ux, uy) in the robot's frame (sim/epuck.py).
IR_SENSORS = np.array([(px, py, math.cos(a), math.sin(a)) for (px, py), a in zip(epuck.IR_POSITIONS, epuck.IR_HEADINGS)])
IR_RANGE, IR_HEIGHT = epuck.IR_RANGE, epuck.IR_HEIGHT
# The camera's rays: one per column (column 0 the left edge), each long enough to reach CAMERA_RANGE
# deep; row r sees at height tan_r times the depth (square pixels).
_HALF = math.tan(CAMERA_FOV_RAD / 2)
CAMERA_ANGLES = np.array([-math.atan((((c + 0.5) / CAMERA_WIDTH) * 2 - 1) * _HALF) for c in range(CAMERA_WIDTH)])
CAMERA_COS = np.cos(CAMERA_ANGLES)
CAMERA_LENGTHS = epuck.CAMERA_RANGE / CAMERA_COS
_VHALF = _HALF * CAMERA_HEIGHT / CAMERA_WIDTH
CAMERA_TAN_ROWS = np.array([(1 - (r + 0.5) / CAMERA_HEIGHT * 2) * _VHALF for r in range(CAMERA_HEIGHT)])
(CAMERA_X, CAMERA_Y), CAMERA_Z = epuck.CAMERA_POSITION, epuck.CAMERA_HEIGHT_M
_CACHE = True  # numba caches the machine code next to this file (or in NUMBA_CACHE_DIR)


@njit(cache=_CACHE)
def arc(x: float, y: float, heading: float, v: float, w: float, dt: float):
    """Exact differential-drive motion over dt at constant forward speed v (m/s) and turn rate w (rad/s)."""
    if abs(w) < 1e-12:
        return x + v * dt * math.cos(heading), y + v * dt * math.sin(heading), heading
    h1 = heading + w * dt
    r = v / w
    return x + r * (math.sin(h1) - math.sin(heading)), y - r * (math.cos(h1) - math.cos(heading)), h1


@njit(cache=_CACHE)
def spread(path):
    """(mean x, mean y, largest squared distance from the mean) of the positions in path (rows x, y);
    the sums run in row order, as numpy's mean(axis=0) does, so the figures equal numpy's bit for bit."""
    sx, sy = 0.0, 0.0
    for i in range(path.shape[0]):
        sx += path[i, 0]
        sy += path[i, 1]
    cx, cy = sx / path.shape[0], sy / path.shape[0]
    far = 0.0
    for i in range(path.shape[0]):
        dx, dy = path[i, 0] - cx, path[i, 1] - cy
        far = max(far, dx * dx + dy * dy)
    return cx, cy, far


# --- IR: the response curve, its noise, the e-puck's range --------------------------------------


@njit(cache=_CACHE)
def ir_response(distance: float, curve: np.ndarray):
    """(mean raw value, relative noise sigma) at a distance on curve rows (distance, value, sigma),
    linearly interpolated; beyond the last row the last row's values, as in Webots' lookup tables."""
    n = curve.shape[0]
    if distance >= curve[n - 1, 0]:
        return curve[n - 1, 1], curve[n - 1, 2]
    if distance <= 0.0:
        return curve[0, 1], curve[0, 2]
    k = 1
    while curve[k, 0] <= distance:
        k += 1
    w = (distance - curve[k - 1, 0]) / (curve[k, 0] - curve[k - 1, 0])
    return curve[k - 1, 1] + w * (curve[k, 1] - curve[k - 1, 1]), curve[k - 1, 2] + w * (curve[k, 2] - curve[k - 1, 2])


@njit(cache=_CACHE)
def ir_values(fractions, curve, noise, gain, noise_gain, offset, out) -> None:
    """Raw IR values into out: each ray's hit distance (fraction * IR_RANGE; NO_HIT: nothing in range)
    through the curve, times 1 + sigma * noise_gain * noise, times gain, plus offset, rounded, clipped
    to 0..IR_MAX."""
    for i in range(fractions.shape[0]):
        d = fractions[i] * IR_RANGE if fractions[i] <= 1.0 else curve[curve.shape[0] - 1, 0]
        mean, sigma = ir_response(d, curve)
        value = int(mean * (1.0 + sigma * noise_gain * noise[i]) * gain + offset + 0.5)
        out[i] = IR_MAX if value > IR_MAX else (0 if value < 0 else value)


@njit(cache=_CACHE)
def ir_segments(x, y, h, segments) -> None:
    """The IR rays of a robot at pose (x, y, h) into segments: IR_RANGE from each sensor along its direction."""
    c, s = math.cos(h), math.sin(h)
    for i in range(IR_SENSORS.shape[0]):
        px, py, ux, uy = IR_SENSORS[i, 0], IR_SENSORS[i, 1], IR_SENSORS[i, 2], IR_SENSORS[i, 3]
        segments[i, 0], segments[i, 1] = x + px * c - py * s, y + px * s + py * c
        segments[i, 2], segments[i, 3] = IR_RANGE * (ux * c - uy * s), IR_RANGE * (ux * s + uy * c)


# --- the camera ---------------------------------------------------------------------------------


@njit(cache=_CACHE)
def camera_segments(x, y, h, segments) -> None:
    """The camera's rays of a robot at pose (x, y, h) into segments, one per column."""
    c, s = math.cos(h), math.sin(h)
    sx, sy = x + CAMERA_X * c - CAMERA_Y * s, y + CAMERA_X * s + CAMERA_Y * c
    for i in range(CAMERA_ANGLES.shape[0]):
        a = h + CAMERA_ANGLES[i]
        segments[i, 0], segments[i, 1] = sx, sy
        segments[i, 2], segments[i, 3] = CAMERA_LENGTHS[i] * math.cos(a), CAMERA_LENGTHS[i] * math.sin(a)


@njit(cache=_CACHE)
def render(looks, colours, hit_looks, fractions, lighting, shift, img) -> None:
    """The CAMERA_HEIGHT x CAMERA_WIDTH RGB frame into img from one horizontal ray per column: every
    solid is a vertical extrusion, so row r of column c sees the hit surface at height
    CAMERA_Z + d cos_c tan_r (d the ray's length to the hit), the floor below that, the background
    above the solid's top and, below a marker (a look whose z range starts above the floor), the wall
    it is painted on. Then every channel times lighting (truncated) plus shift, clipped to 0..255.
    looks: rows (r, g, b, z0, z1); colours: rows wall, floor, background."""
    for c in range(hit_looks.shape[0]):
        look = hit_looks[c]
        depth = (fractions[c] if fractions[c] <= 1.0 else 1.0) * CAMERA_LENGTHS[c] * CAMERA_COS[c]
        for r in range(CAMERA_TAN_ROWS.shape[0]):
            z = CAMERA_Z + depth * CAMERA_TAN_ROWS[r]
            if z < 0.0:
                colour = colours[1]
            elif look < 0 or z > looks[look, 4]:
                colour = colours[2]
            elif z < looks[look, 3]:
                colour = colours[0]
            else:
                colour = looks[look, :3]
            for ch in range(3):
                v = colour[ch]
                if lighting != 1.0:
                    v = float(int(min(max(v * lighting, 0.0), 255.0)))
                v += shift[ch]
                img[r, c, ch] = 255 if v > 255.0 else (0 if v < 0.0 else int(v))


# --- the compiled engine's geometry -------------------------------------------------------------


@njit(cache=_CACHE)
def _ray_box(ox, oy, dx, dy, s):
    """Fraction along o + t d (0 <= t <= 1) where the ray enters rectangle row s; NO_HIT if it does not
    or starts inside."""
    c, sn, hx, hy = s[SHAPE_COS], s[SHAPE_SIN], s[SHAPE_HX], s[SHAPE_HY]
    rx, ry = ox - s[SHAPE_X], oy - s[SHAPE_Y]
    px, py = rx * c + ry * sn, -rx * sn + ry * c
    if abs(px) <= hx and abs(py) <= hy:
        return NO_HIT
    ux, uy = dx * c + dy * sn, -dx * sn + dy * c
    t0, t1 = 0.0, 1.0
    for p, u, h in ((px, ux, hx), (py, uy, hy)):
        if u == 0.0:
            if abs(p) > h:
                return NO_HIT
        else:
            ta, tb = (-h - p) / u, (h - p) / u
            if ta > tb:
                ta, tb = tb, ta
            t0, t1 = max(t0, ta), min(t1, tb)
            if t0 > t1:
                return NO_HIT
    return t0


@njit(cache=_CACHE)
def _ray_circle(ox, oy, dx, dy, cx, cy, r):
    fx, fy = ox - cx, oy - cy
    cc = fx * fx + fy * fy - r * r
    if cc <= 0.0:
        return NO_HIT
    a = dx * dx + dy * dy
    b = fx * dx + fy * dy
    disc = b * b - a * cc
    if b >= 0.0 or disc < 0.0:
        return NO_HIT
    t = (-b - math.sqrt(disc)) / a
    return t if t <= 1.0 else NO_HIT


@njit(cache=_CACHE)
def cast(shapes, poses, me, markers, ox, oy, z, dx, dy):
    """(fraction, look) of the nearest hit of the ray o + t d at height z, robot `me`'s own body
    skipped, markers seen only if `markers`; (NO_HIT, -1) if nothing is hit."""
    best, look = NO_HIT, -1
    xmin, xmax = min(ox, ox + dx), max(ox, ox + dx)
    ymin, ymax = min(oy, oy + dy), max(oy, oy + dy)
    for i in range(shapes.shape[0]):
        s = shapes[i]
        if s[SHAPE_ON] == 0.0 or not s[SHAPE_Z0] < z < s[SHAPE_Z1] or (s[SHAPE_KIND] == MARKER and not markers):
            continue
        if s[SHAPE_XMIN] > xmax or s[SHAPE_XMAX] < xmin or s[SHAPE_YMIN] > ymax or s[SHAPE_YMAX] < ymin:
            continue
        if s[SHAPE_KIND] == CIRCLE:
            t = _ray_circle(ox, oy, dx, dy, s[SHAPE_X], s[SHAPE_Y], s[SHAPE_HX])
        else:
            t = _ray_box(ox, oy, dx, dy, s)
        if t < best:
            best, look = t, int(s[SHAPE_LOOK])
    if ROBOT_Z0 < z < ROBOT_Z0 + BODY_HEIGHT:
        for j in range(poses.shape[0]):
            if j != me:
                t = _ray_circle(ox, oy, dx, dy, poses[j, 0], poses[j, 1], BODY_RADIUS)
                if t < best:
                    best, look = t, ROBOT_LOOK
    return best, look


@njit(cache=_CACHE)
def cast_all(shapes, poses, me, markers, z, segments, fractions, hit_looks) -> None:
    """cast() every segment at height z into fractions and hit_looks."""
    for i in range(segments.shape[0]):
        fractions[i], hit_looks[i] = cast(shapes, poses, me, markers, segments[i, 0], segments[i, 1], z,
                                          segments[i, 2], segments[i, 3])


@njit(cache=_CACHE)
def ir_reading(shapes, poses, curve, me, x, y, h, noise, gain, noise_gain, offset, out) -> None:
    """Robot me's raw IR values at (x, y, h) into out: ir_segments, cast_all and ir_values in one call."""
    segments, fractions = np.empty((IR_SENSORS.shape[0], 4)), np.empty(IR_SENSORS.shape[0])
    ir_segments(x, y, h, segments)
    cast_all(shapes, poses, me, False, IR_HEIGHT, segments, fractions, np.empty(IR_SENSORS.shape[0], np.int64))
    ir_values(fractions, curve, noise, gain, noise_gain, offset, out)


@njit(cache=_CACHE)
def camera_frame(shapes, poses, looks, colours, x, y, h, lighting, shift, img) -> None:
    """Robot 0's camera frame at (x, y, h) into img: camera_segments, cast_all and render in one call."""
    n = CAMERA_ANGLES.shape[0]
    segments, fractions, hit_looks = np.empty((n, 4)), np.empty(n), np.empty(n, np.int64)
    camera_segments(x, y, h, segments)
    cast_all(shapes, poses, 0, True, CAMERA_Z, segments, fractions, hit_looks)
    render(looks, colours, hit_looks, fractions, lighting, shift, img)


@njit(cache=_CACHE)
def deepest(shapes, poses, me, x, y):
    """(signed distance, nx, ny) of the deepest contact of robot me's body at (x, y): the most negative
    distance to any solid, marker (a 4 mm plate on its wall, as in pybullet) or robot, with the normal
    that points from it towards the robot; a distance >= 0 means no penetration."""
    best, bx, by = 1.0, 0.0, 0.0
    r = BODY_RADIUS
    for i in range(shapes.shape[0]):
        s = shapes[i]
        if s[SHAPE_ON] == 0.0 or s[SHAPE_Z1] <= ROBOT_Z0 or s[SHAPE_Z0] >= ROBOT_Z0 + BODY_HEIGHT:
            continue
        if x + r < s[SHAPE_XMIN] or x - r > s[SHAPE_XMAX] or y + r < s[SHAPE_YMIN] or y - r > s[SHAPE_YMAX]:
            continue
        if s[SHAPE_KIND] == CIRCLE:
            d, nx, ny = _circle_circle(x, y, s[SHAPE_X], s[SHAPE_Y], r + s[SHAPE_HX])
        else:
            d, nx, ny = _circle_box(x, y, r, s)
        if d < best:
            best, bx, by = d, nx, ny
    for j in range(poses.shape[0]):
        if j != me:
            d, nx, ny = _circle_circle(x, y, poses[j, 0], poses[j, 1], 2.0 * r)
            if d < best:
                best, bx, by = d, nx, ny
    return best, bx, by


@njit(cache=_CACHE)
def _circle_circle(x, y, cx, cy, reach):
    dx, dy = x - cx, y - cy
    d = math.sqrt(dx * dx + dy * dy)
    if d == 0.0:
        return -reach, 1.0, 0.0
    return d - reach, dx / d, dy / d


@njit(cache=_CACHE)
def _circle_box(x, y, r, s):
    c, sn, hx, hy = s[SHAPE_COS], s[SHAPE_SIN], s[SHAPE_HX], s[SHAPE_HY]
    rx, ry = x - s[SHAPE_X], y - s[SHAPE_Y]
    px, py = rx * c + ry * sn, -rx * sn + ry * c
    qx, qy = min(max(px, -hx), hx), min(max(py, -hy), hy)
    if qx != px or qy != py:  # the centre is outside: the nearest point of the rectangle
        ex, ey = px - qx, py - qy
        d = math.sqrt(ex * ex + ey * ey)
        lx, ly = ex / d, ey / d
        dist = d - r
    elif hx - abs(px) < hy - abs(py):  # inside: out through the nearest side
        lx, ly = (1.0 if px >= 0.0 else -1.0), 0.0
        dist = -(hx - abs(px)) - r
    else:
        lx, ly = 0.0, (1.0 if py >= 0.0 else -1.0)
        dist = -(hy - abs(py)) - r
    return dist, lx * c - ly * sn, lx * sn + ly * c


@njit(cache=_CACHE)
def move(shapes, poses, me, x, y, h, v, w, dt):
    """Robot me along the exact arc for dt in substeps of at most MAX_SUBSTEP_M of travel, pushed out of
    the deepest penetration along its normal after each (up to PUSH_ITERATIONS times); its pose is
    stored in poses. (x, y, heading not wrapped, whether it touched anything)."""
    n = max(1, int(math.ceil(abs(v) * dt / MAX_SUBSTEP_M)))
    sub = dt / n
    touched = False
    for _ in range(n):
        x, y, h = arc(x, y, h, v, w, sub)
        for _ in range(PUSH_ITERATIONS):
            depth, nx, ny = deepest(shapes, poses, me, x, y)
            if depth >= 0.0:
                break
            touched = True
            x -= depth * nx
            y -= depth * ny
    poses[me, 0], poses[me, 1], poses[me, 2] = x, y, h
    return x, y, h, touched


# --- the cache's constants ------------------------------------------------------------------------


def _constants() -> np.ndarray:
    return np.concatenate((IR_SENSORS.ravel(), CAMERA_ANGLES, CAMERA_LENGTHS, CAMERA_COS, CAMERA_TAN_ROWS, np.array(
        [BODY_RADIUS, BODY_HEIGHT, IR_MAX, IR_RANGE, IR_HEIGHT, CAMERA_X, CAMERA_Y, CAMERA_Z, ROBOT_Z0, NO_HIT,
         MAX_SUBSTEP_M, PUSH_ITERATIONS], dtype=np.float64)))


_compiled_constants = njit(cache=_CACHE)(_constants)  # the same values as they are compiled in


def _refresh_stale_cache() -> None:
    if not np.array_equal(_compiled_constants(), _constants()):
        for value in list(globals().values()):
            if hasattr(value, "recompile") and hasattr(value, "py_func"):
                value.recompile()  # flushes its disk cache; the next call compiles and caches afresh


_refresh_stale_cache()
