"""The Pi-puck's I2C link through the HIL mock's fake bus (real smbus2 messages, real bytes): the
transaction and its checksum, the driver, faults, a bad checksum, a robot that goes away, the camera."""

from __future__ import annotations

import errno
import time

import numpy as np
import pytest
from smbus2 import i2c_msg

from bridge import pipuck, sercom
from bridge.mock_link import Faults
from bridge.mock_pipuck import FakeCamera, MockPiPuck
from bridge.pipuck import PiPuckEpuck
from seeds.errors import LinkLost, UserError
from seeds.robot import IR_PERIOD_S, Robot
from seeds.vision import find_marker
from seedtool.robots import open_robot
from test_serial import ToyRobot


def _driver(mock: MockPiPuck, **kw) -> PiPuckEpuck:
    return PiPuckEpuck(mock.bus, camera=mock.camera, **kw)


# --- the transaction ---
def test_transaction_layouts_and_checksum():
    write = pipuck.actuators(512, -512)
    assert len(write) == 20 and write[:4] == bytes([0x00, 0x02, 0x00, 0xFE]) and not any(write[4:19])
    assert write[19] == 0x02 ^ 0xFE  # XOR of the bytes before it
    assert pipuck.parse_actuators(write) == (512, -512)
    assert pipuck.parse_actuators(write[:19] + bytes([write[19] ^ 1])) is None
    reply = pipuck.sensors(range(100, 900, 100), (-2, 513))
    assert len(reply) == 47 and pipuck.unpack_sensors(reply) == (tuple(range(100, 900, 100)), (-2, 513))
    assert reply[41:45] == bytes([0xFE, 0xFF, 0x01, 0x02])  # left, right steps at 41 and 43, int16 LE
    with pytest.raises(sercom.BadReply, match="bad checksum"):
        pipuck.unpack_sensors(reply[:3] + bytes([reply[3] ^ 0x40]) + reply[4:])


def test_the_mock_bus_answers_smbus2_messages():
    toy = ToyRobot()
    mock = MockPiPuck(toy)
    read = i2c_msg.read(pipuck.ADDRESS, pipuck.SENSOR_BYTES)
    mock.bus.i2c_rdwr(i2c_msg.write(pipuck.ADDRESS, pipuck.actuators(100, -200)), read)
    assert pipuck.unpack_sensors(bytes(read)) == (toy.prox(), (0, 0)) and toy.steps == 0
    assert toy.wheels == pytest.approx((sercom.steps_to_units(100), sercom.steps_to_units(-200)))
    bad = bytearray(pipuck.actuators(300, 300))
    bad[19] ^= 0xFF
    mock.bus.i2c_rdwr(i2c_msg.write(pipuck.ADDRESS, bytes(bad)))  # the firmware ignores a bad checksum
    assert mock.device.rejected == 1 and toy.wheels == pytest.approx((sercom.steps_to_units(100), sercom.steps_to_units(-200)))
    mock.bus.i2c_rdwr(i2c_msg.write(pipuck.ADDRESS, pipuck.actuators(0, 0)), read)
    assert toy.steps == 1 and toy.wheels == (0.0, 0.0)  # lock step: a read after the first steps
    with pytest.raises(OSError) as nack:
        mock.bus.i2c_rdwr(i2c_msg.write(0x20, pipuck.actuators(0, 0)))  # nobody at that address
    assert nack.value.errno == errno.EREMOTEIO


# --- the driver ---
def test_driver_reads_drives_looks():
    toy = ToyRobot()
    mock = MockPiPuck(toy)
    robot = _driver(mock)
    assert isinstance(robot, Robot) and robot.period == 0 and robot.status() is None
    for k in range(3):
        obs = robot.read()
        assert obs.prox == toy.prox() and obs.t == pytest.approx(k * IR_PERIOD_S)
        robot.drive(-300.0 + k, 799.6)
        assert toy.wheels == pytest.approx((sercom.steps_to_units(sercom.units_to_steps(-300 + k)), sercom.steps_to_units(869)))
        robot.step()
    assert np.array_equal(robot.look(), toy.frame) and mock.camera.frames == 1
    robot.close()
    robot.close()
    assert toy.wheels == (0.0, 0.0) and mock.device.speeds == (0, 0) and mock.device.rejected == 0
    with pytest.raises(UserError, match="after close"):
        robot.read()
    assert robot.faults == 0


def test_a_marker_seen_by_the_pi_camera_is_the_sims_and_no_camera_sees_none():
    toy = ToyRobot()
    toy.frame = np.full((3, 15, 3), 90, np.uint8)
    toy.frame[:, 2:4] = (10, 40, 220)
    mock = MockPiPuck(toy)
    robot = _driver(mock)
    assert find_marker(robot.look()) == find_marker(toy.frame) is not None
    robot.close()
    blind = PiPuckEpuck(MockPiPuck(toy).bus, camera=None)
    assert blind.look().shape == (3, 15, 3) and find_marker(blind.look()) is None
    blind.close()


class _FlakyCamera(FakeCamera):
    def read(self):
        ok, frame = super().read()
        return (False, None) if self.frames % 2 else (ok, frame)


def test_a_camera_that_stops_delivering_is_retried_then_a_lost_link():
    toy = ToyRobot()
    mock = MockPiPuck(toy)
    robot = PiPuckEpuck(mock.bus, camera=_FlakyCamera(toy))
    assert np.array_equal(robot.look(), toy.frame) and robot.faults == 1
    robot._camera.read = lambda: (False, None)
    with pytest.raises(LinkLost, match="camera: no frame after 4 tries"):
        robot.look()
    robot.close()


FAULTS = {
    "drop": Faults(drop=0.2),  # NACKs
    "garble": Faults(garble=0.2),  # bad checksums
    "truncate": Faults(truncate=0.2),
}


@pytest.mark.parametrize("fault", sorted(FAULTS))
def test_driver_survives_injected_faults(fault):
    toy = ToyRobot()
    mock = MockPiPuck(toy, faults=FAULTS[fault], seed=3)
    robot = _driver(mock, retries=6)
    wrong = 0
    for k in range(30):
        wrong += robot.read().prox != toy.prox()  # always the freshest reading
        robot.drive(200 + k, -200)
        assert toy.wheels[0] == pytest.approx(sercom.steps_to_units(sercom.units_to_steps(200 + k)))
        robot.step()
    robot.close()
    assert mock.injected[fault] > 0 and (robot.faults if fault != "drop" else robot.reconnects) > 0
    assert wrong == 0  # the checksum catches every garble the mock made here
    assert toy.wheels == (0.0, 0.0)


def test_a_checksum_always_bad_is_retried_then_a_clear_error():
    mock = MockPiPuck(ToyRobot())
    robot = _driver(mock)
    robot.read()  # the connect probe's reading
    robot.step()
    mock.bus.draws.faults = Faults(garble=1.0)
    with pytest.raises(LinkLost, match=r"no valid reply to sensors after 4 tries \(bad checksum"):
        robot.read()
    assert robot.faults == 4
    robot.close()


def test_a_robot_that_goes_away_is_a_lost_link_with_the_motors_stopped():
    toy = ToyRobot()
    mock = MockPiPuck(toy, faults=Faults(disconnect_after=12))
    robot = _driver(mock, reconnect_s=0.3)
    start = time.monotonic()
    with pytest.raises(LinkLost, match=r"pipuck link to mock bus lost \(\[Errno \d+\] Remote I/O error\) "
                                       r"and not re-established within 0.3 s"):
        for _ in range(100):
            robot.read()
            robot.drive(300, 300)
    assert time.monotonic() - start < 3.0
    assert mock.wait_event("link_dropped")["after_requests"] == 12 and toy.wheels == (0.0, 0.0)
    robot.close()


def test_a_camera_index_with_no_camera_is_one_line_with_no_opencv_warning_before_it():
    """OpenCV's own V4L warnings ("can't open camera by index") used to come before seedtool's line."""
    import subprocess

    from spawned import SEEDTOOL

    done = subprocess.run([SEEDTOOL, "run", "--robot", "pipuck,camera=63", "--max-time", "1"], capture_output=True,
                          text=True, timeout=120)
    assert done.returncode == 2 and done.stderr.count("\n") == 1, done.stderr
    assert done.stderr.startswith("seedtool: error: pipuck camera 63: cannot open it"), done.stderr


def test_no_robot_at_the_address_no_bus_and_no_camera_are_clear_errors(tmp_path):
    with pytest.raises(LinkLost, match="no e-puck2 answers at 0x1e"):
        PiPuckEpuck(MockPiPuck(ToyRobot()).bus, address=0x1E, camera=None, reconnect_s=0)
    with pytest.raises(UserError, match=r"cannot open I2C bus .*nonexistent.* is I2C enabled"):
        PiPuckEpuck(str(tmp_path / "nonexistent-i2c"), camera=None)
    with pytest.raises(UserError, match=r"camera .* cannot open it .* camera=none runs without one"):
        PiPuckEpuck(MockPiPuck(ToyRobot()).bus, camera=str(tmp_path / "no-video"))
    with pytest.raises(UserError, match="cannot open I2C bus 99"):
        open_robot("pipuck:99,camera=none")
    for bad in ("pipuck:", "pipuck,fov=0", "pipuck,lens=wide", "pipuckX"):
        with pytest.raises(UserError):
            open_robot(bad)
