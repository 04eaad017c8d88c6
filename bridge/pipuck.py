"""PiPuckEpuck: an e-puck2 under a Pi-puck, driven from the Pi over I2C, as a `seeds.robot.Robot`.

The robot is an I2C slave at 0x1F on the Pi's bus 12 (4 on older Pi-puck images). One combined
transaction writes the actuators and reads the sensors, each ending in a checksum byte, the XOR of
the bytes before it (research/epuck.md 4c; as in GCtronic's Pi-puck e2e test and the main processor's
I2C slave, e-puck2_main-processor's gumstix.c, which ignores a command whose checksum is wrong):

    write 20 bytes   left, right (int16 LE steps/s), sound, LEDs, 12 bytes RGB, settings, checksum
    read 47 bytes    ps0..ps7 (int16 LE), 8 ambient, 4 microphones, selector + button, left and right
                     step counters (int16 LE at 41 and 43, wrapping), TV remote, checksum

read() is one write + read transaction (it carries the wheel speeds too); drive() one write. A reply
whose checksum is wrong is read again (`RETRIES` times), then `LinkLost`; a bus error (the robot does
not acknowledge, a timeout) reopens the bus and probes the robot until `reconnect_s` have passed.

The camera is the Pi's: frames through OpenCV's capture (a device index or path), cut to the paper's
view by `seeds.vision.paper_view`; with camera=None every frame is dark, so the marker is never seen.
"""

from __future__ import annotations

import functools
import math
import struct

import cv2
import numpy as np
from smbus2 import SMBus, i2c_msg

from bridge import sercom
from bridge.link import RECONNECT_S, RETRIES, EpuckLink
from bridge.sercom import BadReply
from seeds.errors import LinkLost, UserError
from seeds.robot import N_IR, Observation
from seeds.vision import CAMERA_HEIGHT, CAMERA_WIDTH, EPUCK_CAMERA_FOV_RAD, paper_view

BUS = 12  # research/epuck.md 4c: the robot's I2C bus on current Pi-puck images (4 on older kernels)
ADDRESS = 0x1F  # the e-puck2's 7-bit slave address
ACTUATOR_BYTES = 19 + 1  # data + checksum
SENSOR_BYTES = 46 + 1
# Offset of the left step counter in the read, the right one 2 bytes on: 16 prox + 16 ambient + 8 mic +
# 1 selector/button bytes before it (e-puck2_main-processor, src/gumstix.c, messageProcessor: the
# left_motor_get_pos() and right_motor_get_pos() bytes; GCtronic Pi-puck, e-puck2/e-puck2_test.py,
# sensors_data[41..44]).
STEPS_AT = 41
CAMERA = 0  # OpenCV's first capture device, /dev/video0
CAPTURE_SIZE = (640, 480)  # asked of the capture: the robot camera's full window


def checksum(data: bytes) -> int:
    """The longitudinal redundancy check both ends append: the XOR of all the bytes."""
    return functools.reduce(lambda a, b: a ^ b, data, 0)


def actuators(left: int, right: int) -> bytes:
    """The 20-byte write: wheel speeds in steps/s, no sound, LEDs off, no settings, then the checksum."""
    data = struct.pack("<hh", left, right) + bytes(ACTUATOR_BYTES - 5)
    return data + bytes([checksum(data)])


def parse_actuators(data: bytes) -> tuple[int, int] | None:
    """(left, right) of a 20-byte write, or None if its checksum is wrong (the firmware ignores it)."""
    if len(data) != ACTUATOR_BYTES or checksum(data[:-1]) != data[-1]:
        return None
    return struct.unpack_from("<hh", data)


def sensors(prox, steps: tuple[int, int] = (0, 0)) -> bytes:
    """A 47-byte reply carrying `prox` and the 16-bit step counters (everything else zero), checksum included."""
    data = bytearray(SENSOR_BYTES - 1)
    data[: 2 * N_IR] = struct.pack(f"<{N_IR}h", *(int(v) for v in prox))
    data[STEPS_AT : STEPS_AT + 4] = sercom.pack_pair(*steps)
    return bytes(data) + bytes([checksum(data)])


def unpack_sensors(data: bytes) -> tuple[tuple[int, ...], tuple[int, int]]:
    """The 8 IR readings and the two raw step counters of a 47-byte reply; BadReply if its checksum or
    values are wrong."""
    if checksum(data[:-1]) != data[-1]:
        raise BadReply(f"bad checksum {data[-1]:#04x}, expected {checksum(data[:-1]):#04x}")
    return sercom.unpack_prox(data[: 2 * N_IR]), sercom.unpack_pair(data[STEPS_AT : STEPS_AT + 4])


def parse_spec(rest: str) -> dict:
    """What follows `pipuck` in `pipuck[:BUS][,camera=DEV|none][,fov=DEG]` -> PiPuckEpuck keyword arguments."""
    first, *options = rest.split(",")
    kw: dict = {}
    if first:
        bus = first.removeprefix(":")
        if first[0] != ":" or not bus:
            raise UserError(f"pipuck{rest}: expected pipuck[:BUS][,camera=DEVICE][,fov=DEGREES]")
        kw["bus"] = int(bus) if bus.isdigit() else bus
    for option in options:
        key, _, value = option.partition("=")
        if key == "camera" and value:
            kw["camera"] = None if value == "none" else int(value) if value.isdigit() else value
        elif key == "fov" and _number(value) and 0 < float(value) < 180:
            kw["fov"] = math.radians(float(value))
        else:
            raise UserError(f"pipuck option {option!r}: expected camera=DEVICE (an index, a path or none) "
                            "or fov=DEGREES (0-180)")
    return kw


def _number(text: str) -> bool:
    try:
        float(text)
    except ValueError:
        return False
    return True


class PiPuckEpuck(EpuckLink):
    """An e-puck2 on the Pi-puck's I2C bus.

    bus: a bus number, a /dev/i2c-N path, or an object with smbus2.SMBus's i2c_rdwr (the HIL mock's;
    one whose `lockstep` is true makes period=None mean 0). camera: a capture device index or path,
    an object with cv2.VideoCapture's read(), or None (no camera). fov: the camera's horizontal field.
    """

    kind = "pipuck"

    def __init__(
        self,
        bus: int | str | object = BUS,
        *,
        address: int = ADDRESS,
        camera: int | str | object | None = CAMERA,
        fov: float = EPUCK_CAMERA_FOV_RAD,
        period: float | None = None,
        retries: int = RETRIES,
        reconnect_s: float = RECONNECT_S,
    ) -> None:
        opens = isinstance(bus, (int, str))
        super().__init__(f"i2c-{bus}" if isinstance(bus, int) else str(bus) if opens else "mock bus",
                         period=period, timeout=None, retries=retries, reconnect_s=reconnect_s)
        self._bus_spec = bus if opens else None
        self._bus = None if opens else bus
        self.address = address
        self.fov = fov
        self.speeds = (0, 0)  # steps/s, written with every transaction
        self._camera = self._open_camera(camera)
        try:
            try:
                self._connect()
            except (FileNotFoundError, PermissionError):
                raise
            except OSError as err:  # a NACK or a timeout may pass: try again for reconnect_s
                self._reconnect(err)
        except (FileNotFoundError, PermissionError) as err:
            self._release()
            raise UserError(f"pipuck: cannot open I2C bus {bus} ({err.strerror or err}); is I2C enabled and "
                            "is this a Pi-puck (docs/pipuck.md)?") from None
        except LinkLost as err:
            self._release()
            raise LinkLost(f"pipuck: no e-puck2 answers at {address:#04x} on {self.url} ({err}); is the robot "
                           "on and its firmware current?") from None
        self._start_clock()

    # --- Robot ---
    def read(self) -> Observation:
        return self._observe(self._sensors)

    def look(self) -> np.ndarray:
        if self._camera is None:
            return np.zeros((CAMERA_HEIGHT, CAMERA_WIDTH, 3), np.uint8)  # nothing blue: marker unseen
        for _ in range(self.retries + 1):
            ok, frame = self._camera.read()
            if ok and frame is not None:
                return np.ascontiguousarray(paper_view(frame, self.fov)[..., ::-1])  # BGR -> RGB after the cut
            self.faults += 1
        raise LinkLost(f"pipuck camera: no frame after {self.retries + 1} tries")

    def drive(self, left: float, right: float) -> None:
        self.speeds = (sercom.units_to_steps(left), sercom.units_to_steps(right))
        self._call("actuators", self._write)

    def close(self) -> None:
        super().close()
        self._release()

    # --- the link ---
    def _connect(self) -> None:
        """Open the bus if it is ours and probe the robot; the probe's reading serves the first read()."""
        if self._bus is None:
            self._bus = SMBus(self._bus_spec)
        self._first = self._attempt("sensors", self._sensors)

    def _close_link(self) -> None:
        if self._bus_spec is not None and self._bus is not None:  # a bus we opened is reopened on reconnect
            try:
                self._bus.close()
            except OSError:
                pass
            self._bus = None

    def _resync(self) -> None:
        pass  # every transaction stands alone

    def _lockstep(self) -> bool:
        return bool(getattr(self._bus, "lockstep", False))

    def _stop_motors(self) -> None:
        self.speeds = (0, 0)
        if self._bus is None:
            self._connect()
        self._write()

    def _release(self) -> None:
        self._close_link()
        if self._camera is not None and hasattr(self._camera, "release"):
            self._camera.release()
        self._camera = None

    # --- transactions ---
    def _write(self) -> None:
        self._bus.i2c_rdwr(i2c_msg.write(self.address, actuators(*self.speeds)))

    def _sensors(self) -> tuple[tuple[int, ...], tuple[int, int]]:
        read = i2c_msg.read(self.address, SENSOR_BYTES)
        self._bus.i2c_rdwr(i2c_msg.write(self.address, actuators(*self.speeds)), read)
        return unpack_sensors(bytes(read))

    @staticmethod
    def _open_camera(camera):
        if camera is None or not isinstance(camera, (int, str)):
            return camera
        level = cv2.utils.logging.getLogLevel()
        cv2.utils.logging.setLogLevel(cv2.utils.logging.LOG_LEVEL_SILENT)  # its own lines: ours below says it
        try:
            capture = cv2.VideoCapture(camera)
        finally:
            cv2.utils.logging.setLogLevel(level)
        if not capture.isOpened():
            capture.release()
            raise UserError(f"pipuck camera {camera!r}: cannot open it (no camera there? camera=none runs "
                            "without one, every frame 'marker unseen')")
        capture.set(cv2.CAP_PROP_FRAME_WIDTH, CAPTURE_SIZE[0])
        capture.set(cv2.CAP_PROP_FRAME_HEIGHT, CAPTURE_SIZE[1])
        capture.set(cv2.CAP_PROP_BUFFERSIZE, 1)  # the freshest frame, not one queued seconds ago
        return capture
