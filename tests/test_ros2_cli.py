"""`seedtool serve --ros2` and `seedtool run --robot ros2:NS` as separate processes around a zenoh router
on loopback (rmw_zenoh's topology): World 1 runs end to end with the hand controller and the network,
their export to MCAP read back with rosbags, a killed host stopping the served wheels, a silent robot."""

from __future__ import annotations

import json
import os
import subprocess
import threading
import time

import pytest

from bridge.zenoh import LINK_GRACE_S, WHEEL_TIMEOUT_S
from spawned import SEEDTOOL, STARTUP_S, seedtool
from test_ros2 import router  # noqa: F401  (the fixture)

SERVE = ("serve", "--robot", "sim:world1", "--ros2", "epuck", "--clock", "x20", "--camera-width", "64",
         "--engine", "compiled")
RUN_S = 240  # these World 1 runs take 15-20 s of wall time at x20; a loaded machine needs the margin


@pytest.fixture(autouse=True)
def _no_user_config(monkeypatch):
    for name in ("ZENOH_SESSION_CONFIG_URI", "ROS_DOMAIN_ID", "ROS_DISTRO"):
        monkeypatch.delenv(name, raising=False)


def served(router: str):
    proc = seedtool(*SERVE, "--connect", router)
    line = proc.line()
    assert line is not None, proc.err
    return proc, json.loads(line)


def host_env(tmp_path, router: str) -> dict:
    config = tmp_path / "host.json5"
    config.write_text(json.dumps({"mode": "peer", "connect": {"endpoints": [router]},
                                  "listen": {"endpoints": ["tcp/127.0.0.1:0"]},
                                  "scouting": {"multicast": {"enabled": False}},
                                  "timestamping": {"enabled": {"peer": True}},
                                  "transport": {"link": {"tx": {"lease": 1000, "keep_alive": 4}}}}))
    return {**os.environ, "ZENOH_SESSION_CONFIG_URI": str(config)}


def run(env: dict, out, *args: str, timeout: float = RUN_S) -> dict:
    done = subprocess.run([SEEDTOOL, "run", "--robot", "ros2:epuck", "--json", "--out", str(out), *args],
                          capture_output=True, text=True, env=env, timeout=timeout)
    assert done.returncode == 0, done.stderr
    return json.loads(done.stdout)


def test_world1_runs_with_the_hand_controller_and_the_network_over_ros2_export_to_mcap(router, tmp_path):
    from rosbags.rosbag2 import Reader

    from bridge.ros2 import types

    env = host_env(tmp_path, router)
    proc, first = served(router)
    with proc:
        assert first["ros2"] == "/epuck" and first["distro"] == "jazzy" and first["domain"] == 0
        hand = run(env, tmp_path / "hand", "--controller", "hand", "--seed", "16")  # 98 s of World 1
        network = run(env, tmp_path / "network")  # 109 s
        again = run(env, tmp_path / "again")
    for summary in (hand, network):
        assert summary["completed"] and summary["doors"] == 2 and summary["robot"] == "ros2:epuck", summary
        assert summary["plot"] is not None  # a served sim sends its poses: the trajectory is drawn
    assert network["switches"] is not None and network["controller"] == "ais"
    # the served sim waits for each answer, so a run is reproducible whatever the machine's load
    assert (tmp_path / "again" / "steps.jsonl").read_text() == (tmp_path / "network" / "steps.jsonl").read_text()
    assert {k: again[k] for k in ("time_s", "collisions", "steps")} == {k: network[k] for k in ("time_s", "collisions",
                                                                                                  "steps")}

    bag = tmp_path / "network.mcap"
    done = subprocess.run([SEEDTOOL, "export-bag", str(tmp_path / "network"), str(bag), "--json"],
                          capture_output=True, text=True, timeout=120)
    assert done.returncode == 0, done.stderr
    steps = network["steps"]
    expected = {**{f"/epuck/ps{k}": steps for k in range(8)}, "/epuck/cmd_vel": steps, "/epuck/scan": steps,
                "/epuck/odom": steps, "/tf": steps, "/tf_static": 1, "/epuck/seedtool/pose": steps,
                "/epuck/seedtool/status": steps, "/epuck/seedtool/choice": steps}
    assert json.loads(done.stdout)["topics"] == expected
    store = types("jazzy").store
    with Reader(bag) as reader:  # the file alone: its rosbag2 metadata is inside
        assert {c.topic: c.msgcount for c in reader.connections} == expected
        choices = [store.deserialize_cdr(raw, c.msgtype) for c, _, raw in reader.messages()
                   if c.topic == "/epuck/seedtool/choice"]
    log = [json.loads(line) for line in (tmp_path / "network" / "steps.jsonl").read_text().splitlines()]
    assert [{kv.key: json.loads(kv.value) for kv in m.values}["chosen"] for m in choices] == [r["chosen"] for r in log]
    again = subprocess.run([SEEDTOOL, "export-bag", str(tmp_path / "network"), str(bag)], capture_output=True,
                           text=True, timeout=60)
    assert again.returncode == 2 and again.stderr.count("\n") == 1 and "exists" in again.stderr


def test_killing_the_host_stops_the_served_wheels_within_500ms(router, tmp_path):
    from bridge.ros2 import types
    from test_ros2 import session

    moving = threading.Event()
    store = types("jazzy").store

    def on_odom(sample) -> None:  # the robot driven forward for a few seconds of its time
        msg = store.deserialize_cdr(sample.payload.to_bytes(), "nav_msgs/msg/Odometry")
        if msg.header.stamp.sec >= 3 and msg.twist.twist.linear.x > 0:
            moving.set()

    proc, _ = served(router)
    with proc, session("peer", router) as watcher, seedtool(
            "run", "--robot", "ros2:epuck", "--controller", "hand", "--out", str(tmp_path / "o"),
            env=host_env(tmp_path, router)) as host:
        watcher.declare_subscriber("0/epuck/odom/**", on_odom)
        assert moving.wait(STARTUP_S), host.err
        host.kill()
        t_kill = time.monotonic()
        proc.until("seedtool serve: robot /epuck: motors stopped: host seedtool", "err", timeout=WHEEL_TIMEOUT_S + 5)
        assert time.monotonic() - t_kill < WHEEL_TIMEOUT_S


def test_a_robot_gone_silent_ends_the_run_in_one_line_exit_3(router, tmp_path):
    proc, _ = served(router)
    with proc, seedtool("run", "--robot", "ros2:epuck", "--controller", "hand", "--json", "--out",
                        str(tmp_path / "o"), env=host_env(tmp_path, router)) as host:
        host.until("seedtool run:", "err")
        proc.kill()
        t0 = time.monotonic()
        assert host.wait(LINK_GRACE_S + 10) == 3
        assert time.monotonic() - t0 < LINK_GRACE_S + 5
    lines = [line for line in host.err.splitlines() if line.startswith("seedtool: ")]
    assert len(lines) == 1 and lines[0].startswith("seedtool: link lost: robot /epuck"), host.err
    assert "Traceback" not in host.err
    summary = json.loads(host.out)
    assert summary["error"] and len((tmp_path / "o" / "steps.jsonl").read_text().splitlines()) == summary["steps"]


@pytest.mark.parametrize("args,words", [
    (("serve", "--ros2", "epuck", "--clock", "lockstep"), "ROS 2 has no step request"),
    (("serve", "--ros2", "9lives"), "ROS namespace '9lives'"),
    (("serve", "--ros2", "epuck", "--ros-distro", "iron"), "--ros-distro iron"),
    (("serve", "--robot", "ros2:epuck", "--ros2", "again"), "already on ROS 2"),
    (("run", "--robot", "ros2:epuck,domain=500"), "domain id"),
])
def test_bad_ros2_options_are_one_line_exit_2(args, words):
    done = subprocess.run([SEEDTOOL, *args], capture_output=True, text=True, timeout=STARTUP_S)
    assert done.returncode == 2 and done.stderr.count("\n") == 1 and words in done.stderr, done.stderr


def test_run_with_bag_writes_what_export_bag_writes_from_its_log(tmp_path):
    """`run --bag` is the bag sink fed live; `export-bag` is the same sink fed from the run's log."""
    from rosbags.rosbag2 import Reader

    live, later = tmp_path / "live.mcap", tmp_path / "later.mcap"
    done = subprocess.run([SEEDTOOL, "run", "--robot", "sim:world1", "--engine", "compiled", "--max-time", "20",
                           "--json", "--out", str(tmp_path / "o"), "--bag", str(live)],
                          capture_output=True, text=True, timeout=STARTUP_S * 4)
    assert done.returncode == 0 and json.loads(done.stdout)["bag"] == str(live), done.stderr
    done = subprocess.run([SEEDTOOL, "export-bag", str(tmp_path / "o"), str(later)], capture_output=True, text=True,
                          timeout=STARTUP_S * 4)
    assert done.returncode == 0, done.stderr
    messages = {}
    for path in (live, later):
        with Reader(path) as reader:
            messages[path] = [(c.topic, t, bytes(raw)) for c, t, raw in reader.messages()]
    assert messages[live] == messages[later] and len(messages[live]) > 100
    assert sorted(p.name for p in tmp_path.iterdir()) == ["later.mcap", "live.mcap", "o"]  # no folder left behind


def test_serve_ros2_puts_a_serial_e_puck_on_ros2(router):
    """`seedtool serve --robot serial:PTY --ros2 NS` over the serial bridge's own mock at real time: sercom
    -> ROS 2 -> host; a real robot keeps its own clock, has no supervisor and sends no pose."""
    from bridge.ros2 import Ros2Robot
    from seeds.robot import IR_PERIOD_S

    with seedtool("mock", "serial", "--world", "world1", "--clock", "realtime") as serial_mock:
        pty_path = (serial_mock.line() or "").strip()
        assert pty_path, serial_mock.err
        server = seedtool("serve", "--robot", f"serial:{pty_path}", "--ros2", "wired", "--connect", router)
        with server:
            first = json.loads(server.line() or "{}")
            assert first.get("ros2") == "/wired", server.err
            with Ros2Robot("wired", connect=[router], listen=["tcp/127.0.0.1:0"]) as host:
                assert not host.sim and host.status() is None and not hasattr(host, "pose")
                readings = []
                for _ in range(6):
                    host.drive(200.0, 200.0)
                    host.step()
                    readings.append(host.read())
            ts = [o.t for o in readings]
            assert all(0.5 * IR_PERIOD_S < b - a < 3 * IR_PERIOD_S for a, b in zip(ts, ts[1:])), ts  # its own clock
            assert readings[-1].odometry[0] > readings[1].odometry[0] > 0, readings  # driven forward
