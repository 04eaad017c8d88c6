"""ROS 2 over rmw_zenoh in process: real zenoh sessions on loopback around a zenoh router (the topology
rmw_zenoh expects), a served robot (`Ros2Server`) and a host (`Ros2Robot`), checked against rmw_zenoh's
design document (docs/design.md, quoted below) and rosbags' CDR for Jazzy and Humble."""

from __future__ import annotations

import json
import logging
import socket
import threading
import time

import numpy as np
import pytest
import zenoh
import zenoh.ext as zext

from bridge import ros2
from bridge.ros2 import (DISTROS, TOPICS, Node, Ros2Robot, Ros2Server, entity_token, ir_to_range, node_token,
                         parse_attachment, parse_token, qos_chunk, range_to_ir, topic_key, twist_to_steps, types,
                         wheels_to_twist)
from bridge.sercom import units_to_steps
from seeds.errors import LinkLost, LinkRefused, UserError
from seeds.odometry import STEPS_PER_UNIT
from seeds.robot import IR_PERIOD_S, Observation, Robot
from seeds.vision import EPUCK_CAMERA_FOV_RAD, paper_view
from test_zenoh import WAIT_S, ScriptedRobot

# rmw_zenoh docs/design.md, "Topic and Service name mapping to Zenoh key expressions" and "Graph Cache":
DESIGN_KEY = "0/chatter/std_msgs::msg::dds_::String_/RIHS01_df668c740482bbd48fb39d76a70dfd4bd59db1288021743503259e948f6b1a18"
DESIGN_KEY_NS = ("0/robot1/chatter/std_msgs::msg::dds_::String_/"
                 "RIHS01_df668c740482bbd48fb39d76a70dfd4bd59db1288021743503259e948f6b1a18")
DESIGN_NODE = "@ros2_lv/2/aac3178e146ba6f1fc6e6a4085e77f21/0/0/NN/%/%/listener"
DESIGN_SUB = ("@ros2_lv/2/aac3178e146ba6f1fc6e6a4085e77f21/0/10/MS/%/%/listener/%chatter/std_msgs::msg::dds_::String_/"
              "RIHS01_df668c740482bbd48fb39d76a70dfd4bd59db1288021743503259e948f6b1a18/::,10:,:,:,,")
DESIGN_PUB = ("@ros2_lv/2/8b20917502ee955ac4476e0266340d5c/0/10/MP/%/%/talker/%chatter/std_msgs::msg::dds_::String_/"
              "RIHS01_df668c740482bbd48fb39d76a70dfd4bd59db1288021743503259e948f6b1a18/::,7:,:,:,,")
# "an attachment containing a sequence number, a source timestamp and publisher GID ... 8 bytes for the sequence
# number (int64_t), encoded as a little-endian; 8 bytes for the timestamp (number of ns since UNIX EPOCH as
# int64_t), encoded as a little-endian; 1 byte for the length of the publisher GID (currently always 16);
# 16 bytes for the publisher GID"
ATTACHMENT_BYTES = 8 + 8 + 1 + 16
PACE_S = 0.01  # a served scripted robot's period here


def free_port() -> int:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


def session(mode: str, endpoint: str | None = None, listen: str | None = None) -> zenoh.Session:
    c = zenoh.Config()
    c.insert_json5("mode", json.dumps(mode))
    c.insert_json5("scouting/multicast/enabled", "false")
    c.insert_json5("timestamping/enabled", "true")
    if endpoint:
        c.insert_json5("connect/endpoints", json.dumps([endpoint]))
    c.insert_json5("listen/endpoints", json.dumps([listen or "tcp/127.0.0.1:0"]))
    return zenoh.open(c)


@pytest.fixture
def router():
    """A zenoh router on a free loopback port, as rmw_zenohd is on 7447: its endpoint."""
    for _ in range(5):
        endpoint = f"tcp/127.0.0.1:{free_port()}"
        try:
            r = session("router", listen=endpoint)
        except zenoh.ZError:
            continue
        with r:
            yield endpoint
        return
    raise AssertionError("no free port for the router")


def peers(endpoint: str) -> dict:
    return {"connect": [endpoint], "listen": ["tcp/127.0.0.1:0"]}


class OdoRobot(ScriptedRobot):
    """A scripted robot with wheel steps (ten per unit of speed and step), a camera and a reset."""

    def __init__(self, **kw) -> None:
        super().__init__(**kw)
        self.odometry = [0, 0]
        self.resets = 0

    def read(self) -> Observation:
        obs = super().read()
        return Observation(obs.t, (self.steps * 37 % 4096, 0, 120, 4095, 2133, 601, 383, 9), tuple(self.odometry))

    def step(self) -> None:
        with self.cond:
            self.odometry = [self.odometry[0] + round(self.wheels[0] / 10), self.odometry[1] + round(self.wheels[1] / 10)]
        super().step()

    def reset(self) -> None:
        self.steps, self.odometry, self.resets = 0, [0, 0], self.resets + 1


@pytest.fixture
def served(router):
    robot = OdoRobot()
    with Ros2Server(robot, "epuck", pace_s=PACE_S, camera_width=64, reset=robot.reset, **peers(router)) as server:
        yield robot, server, router


def test_scripted_robots_and_the_host_are_robots():
    assert isinstance(OdoRobot(), Robot) and issubclass(Ros2Robot, Robot)


def test_the_ir_table_maps_every_raw_value_back_through_the_messages_float32():
    raw = np.arange(4096)
    assert (range_to_ir(ir_to_range(raw).astype(np.float32)) == raw).all()
    assert ir_to_range([4095, 120])[0] == 0.0 and ir_to_range([120])[0] == pytest.approx(0.05)
    assert list(range_to_ir([-0.995, 1.0, float("nan")])) == [4095, 0, 0]  # the driver's 4095 quirk, far, garbage


@pytest.mark.parametrize("left,right", [(600, 600), (-250, 250), (0, 800), (3.3, -0.4), (919.9, -919.9), (2000, 0)])
def test_cmd_vel_makes_epuck_ros2s_driver_run_the_motors_at_the_wheels_steps(left, right):
    twist = wheels_to_twist(left, right)
    assert twist_to_steps(twist["linear"]["x"], twist["angular"]["z"]) == (units_to_steps(left), units_to_steps(right))
    assert twist_to_steps(10.0, 0.0) == (1108, 1108) and twist_to_steps(float("nan"), 0.0) == (0, 0)  # clipped


def test_keys_tokens_and_qos_follow_rmw_zenohs_design_examples():
    t = types("jazzy")
    string = t.hash("std_msgs/msg/String")
    assert topic_key(0, "/chatter", t.dds("std_msgs/msg/String"), string) == DESIGN_KEY
    assert topic_key(0, "/robot1/chatter", t.dds("std_msgs/msg/String"), string) == DESIGN_KEY_NS
    assert node_token(2, "aac3178e146ba6f1fc6e6a4085e77f21", 0, "", "listener") == DESIGN_NODE
    jazzy = DISTROS["jazzy"]
    assert entity_token(2, "aac3178e146ba6f1fc6e6a4085e77f21", 0, 10, "MS", "", "listener", "/chatter",
                        t.dds("std_msgs/msg/String"), string, qos_chunk(jazzy, depth=10)) == DESIGN_SUB
    assert entity_token(2, "8b20917502ee955ac4476e0266340d5c", 0, 10, "MP", "", "talker", "/chatter",
                        t.dds("std_msgs/msg/String"), string, qos_chunk(jazzy, depth=7)) == DESIGN_PUB
    assert parse_token(DESIGN_PUB)["topic"] == "/chatter" and parse_token("@ros2_lv/0/x") is None
    # humble: no type hashes, and rmw_zenoh 0.1's default durability was transient-local
    assert types("humble").hash("std_msgs/msg/String") == "TypeHashNotSupported"
    assert qos_chunk(DISTROS["humble"], depth=1, durability=ros2.TRANSIENT_LOCAL) == "::,1:,:,:,,"
    assert qos_chunk(jazzy, depth=1, durability=ros2.TRANSIENT_LOCAL) == ":1:,1:,:,:,,"


def test_a_served_robot_declares_rmw_zenohs_keys_tokens_and_attachments_field_by_field(served):
    robot, server, router = served
    t = types("jazzy")
    with session("peer", router) as s:
        samples = []
        sub = s.declare_subscriber("0/epuck/ps0/**", lambda x: samples.append(
            (str(x.key_expr), x.attachment.to_bytes(), x.payload.to_bytes())))
        with Ros2Robot("epuck", **peers(router)) as host:  # a host makes the robot publish
            for _ in range(3):
                host.drive(100, 100)
                host.step()
            tokens = {str(r.ok.key_expr) for r in s.liveliness().get("@ros2_lv/**", timeout=WAIT_S) if r.ok}
        sub.undeclare()
    zid = server.node.zid
    assert node_token(0, zid, 0, "epuck", "epuck_driver") in tokens
    mine = [parse_token(k) | {"key": k} for k in tokens if f"/{zid}/" in k and "/NN/" not in k]
    by_topic = {f["topic"]: f for f in mine}
    for topic, msgtype in TOPICS.items():
        if topic in ("cmd_vel",):
            continue
        f = by_topic[ros2.qualified("epuck", topic)]
        assert (f["domain"], f["zid"], f["nid"], f["kind"], f["enclave"], f["namespace"], f["node"]) == \
            ("0", zid, "0", "MP", "%", "%epuck", "epuck_driver")
        assert f["type"] == t.dds(msgtype) and f["hash"] == t.store.hash_rihs01(msgtype)
        assert f["key"].split("/")[9] == ros2.qualified("epuck", topic).replace("/", "%")
    assert by_topic["/epuck/ps0"]["qos"] == "::,1:,:,:,," and by_topic["/tf"]["qos"] == "::,100:,:,:,,"
    assert by_topic["/tf_static"]["qos"] == ":1:,1:,:,:,,"  # transient local, depth 1
    assert by_topic["/epuck/cmd_vel"]["kind"] == "MS"
    assert len({f["id"] for f in mine}) == len(mine)  # one entity id each
    assert len(samples) >= 3
    seqs = []
    for key, att, payload in samples:
        assert key == f"0/epuck/ps0/sensor_msgs::msg::dds_::Range_/{t.store.hash_rihs01('sensor_msgs/msg/Range')}"
        assert len(att) == ATTACHMENT_BYTES
        seq, stamp, source = parse_attachment(att)
        assert att == zext.z_serialize((zext.Int64(seq), zext.Int64(stamp), source)).to_bytes()  # zenoh's own
        assert abs(stamp - time.time_ns()) < 60e9 and source == ros2.gid(by_topic["/epuck/ps0"]["key"])
        assert payload[:4] == b"\x00\x01\x00\x00"  # CDR, little-endian encapsulation
        assert t.store.deserialize_cdr(payload, "sensor_msgs/msg/Range").header.frame_id == "ps0"
        seqs.append(seq)
    assert seqs == list(range(seqs[0], seqs[0] + len(seqs))) and seqs[0] >= 1


@pytest.mark.parametrize("distro", sorted(DISTROS))
def test_every_payload_round_trips_through_rosbags_cdr_of_its_distribution(router, distro):
    robot = OdoRobot()
    store = types(distro).store
    with Ros2Server(robot, "epuck", pace_s=PACE_S, camera_width=64, reset=robot.reset, distro=DISTROS[distro],
                    **peers(router)), session("peer", router) as s:
        got: dict[str, list[bytes]] = {}
        enough = threading.Event()

        def keep(x) -> None:
            got.setdefault(str(x.key_expr), []).append(x.payload.to_bytes())
            if sum(map(len, got.values())) > 30:
                enough.set()

        sub = s.declare_subscriber("0/**", keep)
        with Ros2Robot("epuck", distro=DISTROS[distro], **peers(router)) as host:
            for _ in range(3):
                host.drive(200, -100)
                host.step()
            host.look()
        assert enough.wait(WAIT_S)
        sub.undeclare()
    seen = set()
    for key, payloads in list(got.items()):
        msgtype = next(m for tp, m in TOPICS.items() if key.split("/")[-2] == types(distro).dds(m))
        assert key.split("/")[-1] == types(distro).hash(msgtype)
        for payload in payloads:
            msg = store.deserialize_cdr(payload, msgtype)
            assert bytes(store.serialize_cdr(msg, msgtype)) == payload  # the same bytes back
        seen.add(msgtype)
    assert {"sensor_msgs/msg/Range", "sensor_msgs/msg/LaserScan", "nav_msgs/msg/Odometry", "tf2_msgs/msg/TFMessage",
            "sensor_msgs/msg/Image", "geometry_msgs/msg/Twist", "diagnostic_msgs/msg/DiagnosticStatus",
            "geometry_msgs/msg/PoseArray", "rosgraph_msgs/msg/Clock"} <= seen
    has_variance = "variance" in dict(store.fielddefs["sensor_msgs/msg/Range"][1])
    assert has_variance == (distro == "jazzy")  # the definitions differ: Jazzy's Range has a variance


def test_the_host_reads_drives_steps_and_looks_at_a_served_robot(served):
    robot, server, router = served
    with Ros2Robot("epuck", **peers(router)) as host:
        assert robot.resets == 1 and host.sim  # a new host: a fresh episode
        first = host.read()
        assert first.t == 0 and first.prox == robot.read().prox[:8] and first.odometry == (0, 0)
        host.drive(300, -120)
        host.step()
        assert robot.wheels == (pytest.approx(units_to_steps(300) / STEPS_PER_UNIT),
                                pytest.approx(units_to_steps(-120) / STEPS_PER_UNIT))
        for _ in range(4):
            host.drive(300, -120)
            host.step()
        obs = host.read()
        with robot.cond:
            assert obs.t == pytest.approx(robot.steps * IR_PERIOD_S) or obs.t < robot.steps * IR_PERIOD_S
        assert obs.odometry[0] > 0 > obs.odometry[1]  # the wheels' steps, integrated back from odom's speed
        assert host.status().time_s == pytest.approx(obs.t)
        frame = host.look()
        assert frame.shape == (3, 15, 3) and frame[1].max() > 0  # the scripted robot's blue pixel, cut back out


def test_the_wheel_steps_come_back_exactly_from_odom(served):
    robot, server, router = served
    with Ros2Robot("epuck", **peers(router)) as host:
        for k in range(10):
            host.drive(50 * k, -30 * k)
            host.step()
        for _ in range(3):  # stopped, so that the robot's count holds still
            host.drive(0, 0)
            host.step()
        obs = host.read()
        with robot.cond:
            assert obs.odometry == tuple(robot.odometry) and robot.odometry[0] > 0


def test_the_served_robot_stops_500ms_after_the_last_cmd_vel(served):
    robot, server, router = served
    with Ros2Robot("epuck", **peers(router)) as host:
        host.drive(400, 400)
        host.step()
        assert robot.wheels != (0.0, 0.0)
        t_last = robot.drives[-1][0]
        assert robot.wait_for(lambda r: r.wheels == (0.0, 0.0), timeout=ros2.WHEEL_TIMEOUT_S + WAIT_S)
        assert robot.drives[-1][0] - t_last >= ros2.WHEEL_TIMEOUT_S


def _rogue(router: str):
    """A plain session that speaks rmw_zenoh like another node would."""
    s = session("peer", router)
    return s, Node(s, DISTROS["jazzy"], 0, "epuck", "rogue")


def test_a_second_publisher_on_cmd_vel_is_refused_and_obeyed_by_nobody(served):
    robot, server, router = served
    s, rogue = _rogue(router)  # its session first: opening one can take longer than a lease on a busy machine
    with s, Ros2Robot("epuck", **peers(router)) as host:
        host.drive(200, 200)
        host.step()
        pub = rogue.publisher("cmd_vel")
        rogue.put(pub, {"linear": {"x": -0.1}})  # the robot side ignores it: the host holds the robot
        with pytest.raises(LinkRefused, match="another node publishes on /epuck/cmd_vel"):
            for _ in range(100):
                host.drive(200, 200)
                host.step()
        assert robot.wheels[0] > 0
    assert robot.wait_for(lambda r: r.wheels == (0.0, 0.0))  # the host closed: its zero, its token gone
    s, rogue = _rogue(router)
    with s, pytest.raises(LinkRefused, match="another node publishes"):  # refused at once while it is there
        rogue.publisher("cmd_vel")
        Ros2Robot("epuck", **peers(router))


@pytest.mark.parametrize("case", ["not CDR", "wrong type hash", "second publisher"])
def test_bad_input_on_a_sensor_topic_ends_the_run_in_one_line(served, case):
    robot, server, router = served
    t = types("jazzy")
    s, rogue = _rogue(router)
    with s, Ros2Robot("epuck", **peers(router)) as host:
        source = ros2.gid("rogue")
        key = topic_key(0, "/epuck/ps3", t.dds("sensor_msgs/msg/Range"), t.hash("sensor_msgs/msg/Range"))
        good = t.encode("sensor_msgs/msg/Range", {"range": 0.01})
        if case == "not CDR":
            s.put(key, b"\x07garbage", attachment=ros2.attachment(1, time.time_ns(), source))
            expected, match = LinkLost, "/epuck/ps3: not sensor_msgs/msg/Range CDR"
        elif case == "wrong type hash":
            humble = types("humble")
            key = topic_key(0, "/epuck/ps3", t.dds("sensor_msgs/msg/Range"), humble.hash("sensor_msgs/msg/Range"))
            s.put(key, humble.encode("sensor_msgs/msg/Range", {"range": 0.01}),
                  attachment=ros2.attachment(1, time.time_ns(), source))
            expected, match = LinkRefused, "type hash TypeHashNotSupported, but jazzy's is RIHS01_"
        else:
            s.put(key, good, attachment=ros2.attachment(1, time.time_ns(), source))
            expected, match = LinkRefused, "a second publisher on /epuck/ps3"
        with pytest.raises(expected, match=match) as err:
            for _ in range(100):
                host.drive(200, 200)
                host.step()
        assert "\n" not in str(err.value)
    assert robot.wait_for(lambda r: r.wheels == (0.0, 0.0))


def test_a_robot_gone_silent_is_link_lost_within_the_grace_period(router):
    robot = OdoRobot()
    server = Ros2Server(robot, "epuck", pace_s=PACE_S, camera_width=64, reset=robot.reset, **peers(router))
    try:
        with Ros2Robot("epuck", grace=1.0, **peers(router)) as host:
            host.drive(100, 100)
            host.step()
            server.close()
            t0 = time.monotonic()
            with pytest.raises(LinkLost, match="no new reading for 1 s"):
                for _ in range(1000):
                    host.drive(100, 100)
                    host.step()
            assert time.monotonic() - t0 < 3.0
    finally:
        server.close()
    assert robot.wheels == (0.0, 0.0)


def test_the_served_robot_stops_on_a_cmd_vel_that_is_not_twist_cdr(served, caplog):
    robot, server, router = served
    caplog.set_level(logging.WARNING)
    with Ros2Robot("epuck", **peers(router)) as host:
        host.drive(300, 300)
        host.step()
        assert robot.wheels != (0.0, 0.0)
        host._session.put(host._cmd.key, b"\x00\x01\x00\x00\x01", attachment=ros2.attachment(99, 0, host._cmd.gid))
        assert robot.wait_for(lambda r: r.wheels == (0.0, 0.0), timeout=0.4)  # at once, not by the watchdog
    assert any("not what it should be" in r.getMessage() for r in caplog.records)


def test_no_robot_and_bad_specs_are_one_line_errors(router):
    with pytest.raises(LinkLost, match="no robot publishes /nobody/ps0..ps7"):
        Ros2Robot("nobody", connect_timeout=0.5, **peers(router))
    for bad in ("9lives", "a b", "x-y"):
        with pytest.raises(UserError, match="ROS namespace"):
            ros2.parse_spec(bad)
    with pytest.raises(UserError, match="--ros-distro iron"):
        ros2.parse_spec("epuck,distro=iron")
    with pytest.raises(UserError, match="domain id"):
        ros2.parse_spec("epuck,domain=999")
    assert ros2.parse_spec("/team/epuck,distro=humble,domain=3") == {
        "namespace": "team/epuck", "distro": DISTROS["humble"], "domain": 3}
    with pytest.raises(UserError, match="camera-width"):
        Ros2Server(OdoRobot(), "epuck", camera_width=100, **peers(router))


def test_the_served_camera_frame_cuts_back_to_the_robots_own_view():
    from bridge.mock_link import camera_frame

    view = ScriptedRobot().look()
    for width in ros2.CAMERA_WIDTHS:
        frame = camera_frame(view, width, width * 3 // 4, EPUCK_CAMERA_FOV_RAD)
        assert (paper_view(frame, EPUCK_CAMERA_FOV_RAD) == view).all()


def test_calibrating_over_ros2_recovers_the_robots_ir_gain_and_offset(router):
    """`seedtool calibrate --robot ros2:NS`'s measurement: the raw IR comes back from epuck_ros2's Range
    values and the wheel steps from its odom, so the fit finds the robot's own response as over serial."""
    from bridge import calibration as cal
    from sim.robot import SimRobot
    from test_calibration import GAIN, OFFSET, _perturbed

    sim = SimRobot("wall", seed=0, perturbation=_perturbed(), engine="compiled")
    try:
        with Ros2Server(sim, "stand", pace_s=0.02, camera_width=64, reset=lambda: sim.reset(0), **peers(router)), \
                Ros2Robot("stand", **peers(router)) as host:
            c = cal.fit(cal.record(host), "ros2:stand")
    finally:
        sim.close()
    assert all(abs(g - GAIN) < 0.03 for g in c.gains), c.gains
    assert all(abs(o - OFFSET) < 6 for o in c.offsets), c.offsets
    assert all(n >= 50 for n in c.samples)
