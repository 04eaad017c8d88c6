"""Films of a run: the world from above at the run's own geometry, the robots, and what the controller
sensed and chose, one frame per logged control step (or per few, at high speed), written as MP4 or as
an animated GIF (docs/video.md).

A frame is drawn from one step record (`seeds.loop.step_record`, a line of the steps.jsonl that
`seedtool run` writes): t, antigen, left, right, pose, and where the run has them prox, marker, dummies,
doors, collisions and the network's introspection (chosen, behaviour, candidates, concentration,
activation, reward, event).
`Film` follows every record (the trail, the doors that have closed) and draws the ones it is asked for.
"""

from __future__ import annotations

import contextlib
import errno
import itertools
import math
import os
import struct
import sys
import tempfile
from collections.abc import Iterable
from pathlib import Path

import cv2
import numpy as np

from seeds.antigens import ANTIGEN_NAMES, COLLISION_THRESHOLD, OBSTACLE_THRESHOLD, Antigen
from seeds.behaviours import ATTRIBUTES
from seeds.errors import WriteFailed
from seeds.files import temp_prefix
from seeds.seedfile import ANTIBODIES_PER_ANTIGEN
from seeds.vision import CAMERA_FOV_RAD, CAMERA_WIDTH
from sim import epuck
from sim.world import World

PX_PER_M = 160  # our choice: a 6 m x 2 m building is a 960 x 320 pixel map ...
MAX_MAP_PX = (1600, 640)  # ... and no map is wider or taller (a larger world is scaled down to fit)
MIN_WIDTH_PX = 960  # the overlay's three columns need this much
MARGIN_PX = 12
PANEL_PX = 150  # the overlay below the map
MAX_FPS = 6  # our choice: about the control rate (5.2 steps/s); faster playback films every k-th step (an MP4
# frame costs 5-11 KB however little moves: OpenCV's mp4v writer takes no bitrate or key-frame interval)
FOURCC = "mp4v"  # MPEG-4 part 2: the encoder OpenCV's own FFmpeg build always has (its H.264 often is not there)
FOV_RAY_M = 0.5  # the camera's field of view is drawn as two rays this long
IR_SCALE = math.sqrt  # the overlay's IR bars: on a square-root scale 250 and 2400 are both legible

# Colours, RGB. ROBOT is used for nothing else, so a test can find the robot in a frame.
BACKGROUND = (250, 250, 247)
ROBOT = (220, 30, 30)
HEADING = (20, 20, 20)
DUMMY = (95, 95, 95)
TRAIL = (0, 150, 170)
FINISH = (40, 160, 60)
OPEN_DOOR = (170, 170, 165)
FOV = (150, 170, 230)
TEXT = (25, 25, 25)
DIM = (120, 120, 120)
CHOSEN = (0, 110, 200)
IR_FAR, IR_COLLISION = (170, 200, 170), (200, 0, 200)
IR_NEAR = ((235, 165, 0), (255, 80, 0))  # from Table 1's obstacle threshold to its collision threshold


def _bgr(rgb) -> tuple[int, int, int]:
    return int(rgb[2]), int(rgb[1]), int(rgb[0])


def ir_colours(values) -> np.ndarray:
    """RGB (uint8, ... x 3) of IR rays by their readings: green-grey below Table 1's obstacle threshold, amber
    to orange while near, magenta from the collision threshold on."""
    v = np.asarray(values, dtype=float)[..., None]
    w = np.clip((v - OBSTACLE_THRESHOLD) / (COLLISION_THRESHOLD - OBSTACLE_THRESHOLD), 0.0, 1.0)
    near = np.rint(np.add(IR_NEAR[0], w * np.subtract(IR_NEAR[1], IR_NEAR[0])))  # half to even, as round()
    return np.where(v >= COLLISION_THRESHOLD, IR_COLLISION, np.where(v < OBSTACLE_THRESHOLD, IR_FAR, near)).astype(np.uint8)


def ir_colour(value: float) -> tuple[int, int, int]:
    """RGB of one IR ray (ir_colours)."""
    return tuple(int(c) for c in ir_colours(value))


def blob_columns(marker) -> tuple[float, float]:
    """The columns [a, b) of the camera's row a blob [x, size] covers: centred at x, as wide as its size (a
    fraction of all pixels; a marker spans the rows), at least one pixel."""
    cols = max(1.0, marker[1] * CAMERA_WIDTH)
    centre = (marker[0] + 1) / 2 * CAMERA_WIDTH
    return max(0.0, centre - cols / 2), min(float(CAMERA_WIDTH), centre + cols / 2)


def doors_closing(world: World, closed, record: dict) -> list[int]:
    """The doors (indices) not yet in `closed` that close at this step record: the supervisor's rule
    (sim.robot.SimRobot.step), a door is shut once the robot has passed it and is clear of the doorway."""
    if "pose" not in record:
        return []
    x, y, _ = record["pose"]
    return [k for k in range(len(world.doors))
            if k not in closed and record.get("doors", k + 1) > k and world.beyond_door(k, x, y)]


def playback(speed: float, period_s: float) -> tuple[int, float]:
    """(k, fps): film every k-th step at fps frames a second, so that the video plays `speed` times real
    time (steps are period_s apart) at no more than MAX_FPS."""
    wanted = speed / period_s
    k = max(1, math.ceil(wanted / MAX_FPS - 1e-9))
    return k, wanted / k


def behaviour_text(text: str) -> str:
    """'STATIC_TURN(300, NULL, 100, LEFT, NULL, NULL)' (seeds.behaviours.Behaviour's str) -> 'STATIC_TURN
    S 300 A 100 D LEFT'."""
    name, _, args = text.partition("(")
    values = [v.strip() for v in args.rstrip(")").split(",")]
    if len(values) != len(ATTRIBUTES):
        return text
    return " ".join([name, *(f"{a} {v}" for a, v in zip(ATTRIBUTES, values) if v != "NULL")])


class Film:
    """Frames of one run in one world: call `frame(record, draw)` for every step record in order."""

    def __init__(self, world: World, title: str = ""):
        self.world, self.title = world, title
        x0, y0, x1, y1 = world.bounds
        self.scale = min(PX_PER_M, MAX_MAP_PX[0] / (x1 - x0), MAX_MAP_PX[1] / (y1 - y0))
        map_w, map_h = round((x1 - x0) * self.scale), round((y1 - y0) * self.scale)
        width = max(map_w + 2 * MARGIN_PX, MIN_WIDTH_PX)
        self.size = (-(-width // 8) * 8, -(-(map_h + 2 * MARGIN_PX + PANEL_PX) // 8) * 8)  # codecs like multiples of 8
        self._origin = ((self.size[0] - map_w) / 2 - x0 * self.scale, MARGIN_PX + y1 * self.scale)
        self.panel_top = map_h + 2 * MARGIN_PX
        self._canvas = self._background()  # the world and the trail so far
        self._closed: set[int] = set()
        self._last: tuple[int, int] | None = None

    def px(self, x: float, y: float) -> tuple[float, float]:
        """The pixel (column, row) of a world point (x right, y up)."""
        return self._origin[0] + x * self.scale, self._origin[1] - y * self.scale

    def _pt(self, x: float, y: float) -> tuple[int, int]:
        c, r = self.px(x, y)
        return round(c), round(r)

    def _poly(self, img, corners, colour, filled: bool = True) -> None:
        pts = np.array([self._pt(*p) for p in corners], np.int32)
        if filled:
            cv2.fillPoly(img, [pts], _bgr(colour), cv2.LINE_AA)
        else:
            cv2.polylines(img, [pts], True, _bgr(colour), 1, cv2.LINE_AA)

    def _background(self) -> np.ndarray:
        w = self.world
        img = np.empty((self.size[1], self.size[0], 3), np.uint8)
        img[:] = _bgr(BACKGROUND)
        for room in w.rooms:
            _text(img, room.name, self._pt(room.area[0] + 0.04, room.area[3] - 0.1), DIM, 0.4)
        for wall in w.walls:
            self._poly(img, wall.corners, wall.colour)
        for door in w.doors:
            self._poly(img, door.corners, OPEN_DOOR, filled=False)
        for o in w.obstacles:
            if o.shape == "cylinder":
                cv2.circle(img, self._pt(*o.center), round(o.radius * self.scale), _bgr(o.colour), -1, cv2.LINE_AA)
            else:
                self._poly(img, o.corners, o.colour)
        for m in w.markers:
            cv2.line(img, self._pt(*m.seg.a), self._pt(*m.seg.b), _bgr(m.colour), 4)
        (ax, ay), (bx, by) = w.finish.a, w.finish.b
        dashes = max(1, round(math.dist(w.finish.a, w.finish.b) / 0.05))
        for k in range(0, dashes, 2):  # a dashed line: every other 5 cm
            f0, f1 = k / dashes, min(1.0, (k + 1) / dashes)
            cv2.line(img, self._pt(ax + f0 * (bx - ax), ay + f0 * (by - ay)),
                     self._pt(ax + f1 * (bx - ax), ay + f1 * (by - ay)), _bgr(FINISH), 2)
        cv2.circle(img, self._pt(*w.start[:2]), round(epuck.BODY_RADIUS * self.scale), _bgr(DIM), 1, cv2.LINE_AA)
        img[self.panel_top:] = 255
        cv2.line(img, (0, self.panel_top), (self.size[0], self.panel_top), _bgr(DIM), 1)
        return img

    def frame(self, record: dict, draw: bool = True) -> np.ndarray | None:
        """Follow one step record (the trail, the doors); its picture, BGR uint8, if draw."""
        x, y, h = record["pose"]
        here = self._pt(x, y)
        if self._last is not None and here != self._last:
            cv2.line(self._canvas, self._last, here, _bgr(TRAIL), 1, cv2.LINE_AA)
        self._last = here
        self._closed.update(doors_closing(self.world, self._closed, record))
        if not draw:
            return None
        img = self._canvas.copy()
        for k in self._closed:
            self._poly(img, self.world.doors[k].corners, self.world.doors[k].colour)
        for pose in record.get("dummies") or ():
            self._robot(img, pose, DUMMY)
        self._camera(img, (x, y, h), record.get("marker"))
        self._rays(img, (x, y, h), record.get("prox"))
        self._robot(img, (x, y, h), ROBOT)
        self._panel(img, record)
        return img

    def _robot(self, img, pose, colour) -> None:
        x, y, h = pose
        r = epuck.BODY_RADIUS
        cv2.circle(img, self._pt(x, y), round(r * self.scale), _bgr(colour), -1, cv2.LINE_AA)
        cv2.line(img, self._pt(x, y), self._pt(x + r * math.cos(h), y + r * math.sin(h)), _bgr(HEADING), 2, cv2.LINE_AA)

    def _rays(self, img, pose, prox) -> None:
        if not prox:
            return
        for (start, end), value in zip(ir_rays(np.array([pose]))[0], prox):
            cv2.line(img, self._pt(*start), self._pt(*end), _bgr(ir_colour(value)), 2, cv2.LINE_AA)

    def _camera(self, img, pose, marker) -> None:
        (origin, *edges), = camera_rays(np.array([pose]))
        for end in edges:
            cv2.line(img, self._pt(*origin), self._pt(*end), _bgr(FOV), 1, cv2.LINE_AA)
        if marker is not None:
            end, colour = blob_ray(self.world, pose, marker)
            cv2.line(img, self._pt(*origin), self._pt(*end), _bgr(colour or FOV), 1, cv2.LINE_AA)

    def _panel(self, img, r: dict) -> None:
        top, width = self.panel_top, self.size[0]
        _text(img, self.title, (10, top + 20), DIM)
        _text(img, f"t {r['t']:7.1f} s", (width - 140, top + 22), TEXT, 0.6)
        antigen = Antigen(r["antigen"])
        lines = [f"antigen {int(antigen)}  {ANTIGEN_NAMES[antigen]}"]
        if "chosen" in r:
            lines.append(f"antibody {r['chosen'][0]}.{r['chosen'][1]}  {behaviour_text(r['behaviour'])}")
        else:
            lines.append("hand-designed controller")
        reward = "" if r.get("reward") is None else f"   reward {r['reward']:+d}"
        lines.append(f"wheels L {r['left']:+.0f}  R {r['right']:+.0f}{reward}  {r.get('event') or ''}")
        if "doors" in r:
            lines.append(f"doors {r['doors']}   collisions {r.get('collisions', '-')}")
        marker = r.get("marker")
        lines.append("marker unseen" if marker is None else
                     f"marker x {marker[0]:+.2f}, {100 * marker[1]:.0f} % of the view")
        for k, line in enumerate(lines):
            _text(img, line, (10, top + 44 + 22 * k), CHOSEN if k == 1 else TEXT)
        if "candidates" in r:
            self._candidates(img, r, (int(width * 0.52), top + 44))
        if r.get("prox"):
            self._ir_bars(img, r["prox"], (width - 175, top + 52))
        if marker is not None:
            self._camera_strip(img, marker, (width - 175, top + 140))

    def _candidates(self, img, r: dict, at) -> None:
        x0, y0 = at
        _text(img, "candidates: concentration | activation", (x0, y0 - 8), DIM, 0.4)
        c_max = max(max(r["concentration"], default=0.0), 1e-9)
        a_max = max(max(map(abs, r["activation"]), default=0.0), 1e-9)
        chosen = r["chosen"][0] * ANTIBODIES_PER_ANTIGEN + r["chosen"][1]
        for k, (i, c, a) in enumerate(zip(r["candidates"], r["concentration"], r["activation"])):
            y = y0 + 18 * k + 10
            colour = CHOSEN if i == chosen else TEXT
            a_, k_ = divmod(i, ANTIBODIES_PER_ANTIGEN)
            _text(img, f"{a_}.{k_}", (x0, y), colour, 0.42)
            cv2.rectangle(img, (x0 + 36, y - 10), (x0 + 36 + round(90 * c / c_max), y - 2), _bgr(colour), -1)
            _text(img, f"{c:.3g}", (x0 + 132, y), colour, 0.38)
            cv2.rectangle(img, (x0 + 180, y - 10), (x0 + 180 + round(60 * max(a, 0) / a_max), y - 2), _bgr(DIM), -1)
            _text(img, f"{a:.3g}", (x0 + 246, y), colour, 0.38)

    def _ir_bars(self, img, prox, at) -> None:
        x0, y0 = at
        height, top = 64, epuck.IR_MAX
        _text(img, "IR ps0-ps7", (x0, y0 - 6), DIM, 0.4)
        base = y0 + height
        for level in (OBSTACLE_THRESHOLD, COLLISION_THRESHOLD):
            ly = base - round(height * IR_SCALE(level / top))
            cv2.line(img, (x0, ly), (x0 + 8 * 20, ly), _bgr(DIM), 1)
        for k, v in enumerate(prox):
            bar = round(height * IR_SCALE(min(max(v, 0), top) / top))
            cv2.rectangle(img, (x0 + 20 * k + 3, base - bar), (x0 + 20 * k + 16, base), _bgr(ir_colour(v)), -1)

    def _camera_strip(self, img, marker, at) -> None:
        """The camera's row of CAMERA_WIDTH pixels with the blob: centred at its x, as wide as its size."""
        x0, y0 = at
        cell = 10
        cv2.rectangle(img, (x0, y0 - 8), (x0 + cell * CAMERA_WIDTH, y0), _bgr(DIM), 1)
        a, b = blob_columns(marker)
        colour = self.world.markers[0].colour if self.world.markers else CHOSEN
        cv2.rectangle(img, (x0 + round(a * cell), y0 - 7), (x0 + round(b * cell), y0 - 1), _bgr(colour), -1)


def ir_rays(poses: np.ndarray) -> np.ndarray:
    """The eight IR rays of robots at poses (n x [x, y, heading]), from each sensor out to IR_RANGE, in the
    world: n x 8 x (start, end) x (x, y)."""
    x, y, h = (poses[:, k, None] for k in range(3))
    c, s = np.cos(h), np.sin(h)
    px, py = np.array(epuck.IR_POSITIONS).T
    sx, sy = x + px * c - py * s, y + px * s + py * c
    a = h + np.array(epuck.IR_HEADINGS)
    ends = np.stack([sx + epuck.IR_RANGE * np.cos(a), sy + epuck.IR_RANGE * np.sin(a)], -1)
    return np.stack([np.stack([sx, sy], -1), ends], -2)


def camera_rays(poses: np.ndarray) -> np.ndarray:
    """The camera of robots at poses: n x (its position, the ends of its field of view's two edges, FOV_RAY_M
    out) x (x, y)."""
    x, y, h = (poses[:, k] for k in range(3))
    cx, cy = epuck.CAMERA_POSITION
    sx, sy = x + cx * np.cos(h) - cy * np.sin(h), y + cx * np.sin(h) + cy * np.cos(h)
    edges = [h + side * CAMERA_FOV_RAD / 2 for side in (-1, 1)]
    return np.stack([np.stack([sx, sy], -1)] + [np.stack([sx + FOV_RAY_M * np.cos(a), sy + FOV_RAY_M * np.sin(a)], -1)
                                                 for a in edges], 1)


def blob_ray(world: World, pose, marker) -> tuple[tuple[float, float], tuple[int, int, int] | None]:
    """Where the blob's bearing from the camera of a robot at pose meets the nearest marker, and that
    marker's colour (blob_rays for one pose; None where it meets none)."""
    ends, which = blob_rays(world, np.array([pose]), [marker[0]])
    return (float(ends[0, 0]), float(ends[0, 1])), None if which[0] < 0 else world.markers[which[0]].colour


def blob_rays(world: World, poses: np.ndarray, xs) -> tuple[np.ndarray, np.ndarray]:
    """Where the blobs' bearings (seeds.vision.Blob.bearing, from each blob's x) from the cameras of robots at
    poses meet the nearest marker: (n x (x, y), n indices into world.markers); FOV_RAY_M out and -1 where a
    bearing meets none."""
    origins = camera_rays(poses)[:, 0]
    a = poses[:, 2] - np.arctan(np.asarray(xs, dtype=float) * math.tan(CAMERA_FOV_RAD / 2))
    d = np.stack([np.cos(a), np.sin(a)], -1)
    best, which = np.full(len(poses), np.inf), np.full(len(poses), -1)
    for k, m in enumerate(world.markers):  # the ray (origin + t d, t >= 0) against the segment a-b
        (ax, ay), (bx, by) = m.seg.a, m.seg.b
        ex, ey = bx - ax, by - ay
        den = d[:, 0] * ey - d[:, 1] * ex
        wx, wy = ax - origins[:, 0], ay - origins[:, 1]
        with np.errstate(divide="ignore", invalid="ignore"):
            t, u = (wx * ey - wy * ex) / den, (wx * d[:, 1] - wy * d[:, 0]) / den
        hit = (np.abs(den) >= 1e-12) & (t >= 0) & (u >= 0) & (u <= 1) & (t < best)
        best, which = np.where(hit, t, best), np.where(hit, k, which)
    best = np.where(which < 0, FOV_RAY_M, best)
    return origins + best[:, None] * d, which


def _text(img, text: str, at, colour, scale: float = 0.45) -> None:
    cv2.putText(img, text, at, cv2.FONT_HERSHEY_SIMPLEX, scale, _bgr(colour), 1, cv2.LINE_AA)


# --- writing ---------------------------------------------------------------------------------------


def write_video(path: str | os.PathLike, frames: Iterable[np.ndarray], fps: float) -> tuple[Path, int]:
    """Write BGR frames (all of one size) to path (see VideoFile): (the path written, frames)."""
    frames = iter(frames)
    first = next(frames, None)
    if first is None:
        raise ValueError("no frames to write")
    video = VideoFile(path, fps, (first.shape[1], first.shape[0]))
    try:
        for frame in itertools.chain([first], frames):
            video.write(frame)
    except BaseException:
        video.discard()
        raise
    return video.close()


class VideoFile:
    """A film written a frame at a time: MP4 (OpenCV's VideoWriter), or an animated GIF if path ends in
    .gif or no MP4 codec opens (then at path with .gif). Frames go to a hidden file beside path, which
    close() puts in place, an MP4 only once decoded back whole (every frame, the last one readable);
    discard() (or a failed close) leaves nothing: the film appears complete or not at all, and a file
    of its name is replaced only by a complete one. WriteFailed (naming path) when the disk refuses."""

    def __init__(self, path: str | os.PathLike, fps: float, size: tuple[int, int]) -> None:
        """size: (width, height) of every frame."""
        self.path = Path(path)
        kind = "gif" if self.path.suffix.lower() == ".gif" else "mp4"
        try:
            fd, self._tmp = tempfile.mkstemp(dir=self.path.parent, prefix=temp_prefix(self.path), suffix=f".{kind}")
        except OSError as err:
            raise WriteFailed.of(self.path, err) from None
        os.close(fd)
        self.frames = 0
        try:
            self._writer = _Mp4(self._tmp, fps, size) if kind == "mp4" else None
            if self._writer is not None and not self._writer.ok:
                self._writer, self.path = None, self.path.with_suffix(".gif")
            if self._writer is None:
                self._writer = _Gif(self._tmp, fps, size)
        except BaseException as err:
            Path(self._tmp).unlink(missing_ok=True)
            if isinstance(err, OSError) and not isinstance(err, WriteFailed):
                raise WriteFailed.of(self.path, err) from None
            raise

    def write(self, frame: np.ndarray) -> None:
        try:
            self._writer.write(frame)
        except OSError as err:
            raise WriteFailed.of(self.path, err) from None
        self.frames += 1

    def close(self) -> tuple[Path, int]:
        """Finish the film and put it in place: (the path written, frames)."""
        try:
            self._writer.close()
            if isinstance(self._writer, _Mp4):
                _check_mp4(self._tmp, self.frames)
            umask = os.umask(0)
            os.umask(umask)
            os.chmod(self._tmp, 0o666 & ~umask)  # mkstemp makes it private; a saved file is not
            os.replace(self._tmp, self.path)
        except BaseException as err:
            self.discard()
            if isinstance(err, OSError) and not isinstance(err, WriteFailed):
                raise WriteFailed.of(self.path, err) from None
            raise
        return self.path, self.frames

    def discard(self) -> None:
        """Leave nothing behind."""
        try:
            self._writer.close()
        except Exception:
            pass
        Path(self._tmp).unlink(missing_ok=True)


@contextlib.contextmanager
def _quiet():
    """OpenCV's warnings and FFmpeg's own messages (written to stderr's descriptor) kept off stderr."""
    level = cv2.utils.logging.getLogLevel()
    cv2.utils.logging.setLogLevel(cv2.utils.logging.LOG_LEVEL_SILENT)
    sys.stderr.flush()
    saved, devnull = os.dup(2), os.open(os.devnull, os.O_WRONLY)
    os.dup2(devnull, 2)
    try:
        yield
    finally:
        os.dup2(saved, 2)
        os.close(saved)
        os.close(devnull)
        cv2.utils.logging.setLogLevel(level)


def _check_mp4(tmp: str, frames: int) -> None:
    """The MP4 decoded back: OSError unless it holds every frame (OpenCV's writer loses a refused write
    and writes on; a file cut short has no index, or fewer frames)."""
    with _quiet():
        cap = cv2.VideoCapture(tmp)
        try:
            found = int(cap.get(cv2.CAP_PROP_FRAME_COUNT)) if cap.isOpened() else 0
            last = found == frames and cap.set(cv2.CAP_PROP_POS_FRAMES, frames - 1) and cap.read()[0]
        finally:
            cap.release()
    if not last:
        raise OSError(errno.EIO, f"the film came out incomplete, {max(found, 0)} of {frames} frames readable; "
                      "is the disk full?")


class _Mp4:
    def __init__(self, path: str, fps: float, size: tuple[int, int]):
        with _quiet():
            self._w = cv2.VideoWriter(path, cv2.VideoWriter_fourcc(*FOURCC), fps, size)
        self.ok = self._w.isOpened()

    def write(self, frame: np.ndarray) -> None:
        level = cv2.utils.logging.getLogLevel()
        cv2.utils.logging.setLogLevel(cv2.utils.logging.LOG_LEVEL_SILENT)  # "Failed to write frame", per frame
        try:
            written = self._w.write(frame)
        finally:
            cv2.utils.logging.setLogLevel(level)
        if written is False:  # OpenCV 5 says so; OpenCV 4 returns None, and _check_mp4 finds it
            raise OSError(errno.EIO, "the encoder could not write a frame; is the disk full?")

    def close(self) -> None:
        with _quiet():
            self._w.release()


# GIF: a fixed palette (the 6 x 6 x 6 colour cube) so that frames stream to the file one by one, each
# only the rectangle that changed; Pillow's LZW encoder writes the pixels.
_LEVELS = np.arange(6) * 51
_PALETTE = bytes(np.stack(np.meshgrid(_LEVELS, _LEVELS, _LEVELS, indexing="ij"), -1).reshape(-1, 3).astype(np.uint8)) \
    + bytes(3 * (256 - 216))


class _Gif:
    def __init__(self, path: str, fps: float, size: tuple[int, int]):
        from PIL import GifImagePlugin, Image

        self._encode, self._image = GifImagePlugin.getdata, Image.frombytes
        self._f = open(path, "wb")
        self._fps, self._n, self._last = fps, 0, None
        self._f.write(b"GIF89a" + struct.pack("<HHBBB", *size, 0xF7, 0, 0) + _PALETTE
                      + b"!\xff\x0bNETSCAPE2.0\x03\x01\x00\x00\x00")  # 256 global colours; loop for ever

    def write(self, frame: np.ndarray) -> None:
        q = (frame.astype(np.uint16) * 5 + 127) // 255  # BGR, each channel to 0-5
        index = (q[..., 2] * 36 + q[..., 1] * 6 + q[..., 0]).astype(np.uint8)
        box = (0, 0, index.shape[1], index.shape[0])
        if self._last is not None:
            changed = index != self._last
            rows, cols = np.flatnonzero(changed.any(axis=1)), np.flatnonzero(changed.any(axis=0))
            box = (int(cols[0]), int(rows[0]), int(cols[-1]) + 1, int(rows[-1]) + 1) if len(rows) else (0, 0, 1, 1)
        self._last = index
        delay = round(100 * (self._n + 1) / self._fps) - round(100 * self._n / self._fps)  # centiseconds, no drift
        self._n += 1
        part = np.ascontiguousarray(index[box[1]:box[3], box[0]:box[2]])
        im = self._image("P", (part.shape[1], part.shape[0]), part.tobytes())
        im.putpalette(_PALETTE)
        for chunk in self._encode(im, offset=box[:2], duration=10 * max(delay, 1), disposal=1):
            self._f.write(chunk)

    def close(self) -> None:
        self._f.write(b";")
        self._f.close()
