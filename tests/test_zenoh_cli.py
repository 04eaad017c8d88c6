"""`seedtool mock zenoh` / `seedtool serve` and `seedtool run --robot zenoh:NAME` as separate processes
on loopback: what listens, liveliness loss, Ctrl-C, and World 1 run end to end through zenoh."""

from __future__ import annotations

import ipaddress
import json
import os
import signal
import subprocess
import time
from pathlib import Path

import numpy as np
import pytest
import zenoh

from bridge.zenoh import DEFAULT_CONFIG, LINK_GRACE_S, REPLY_TIMEOUT_S, WHEEL_TIMEOUT_S, ZenohRobot
from seeds.errors import LinkLost, UserError
from seeds.loop import run
from seeds.robot import IR_PERIOD_S
from seedtool import zenoh_cmd
from spawned import SEEDTOOL, STARTUP_S, Spawned, seedtool
from test_video import assert_film_matches_log
from test_zenoh import PORT_TRIES, WAIT_S, ScriptedRobot, free_endpoint, lease, port_taken, server_on_free_port

MAP_ROWS = 2 * 160 + 2 * 12  # World 1's map in a frame, above the overlay (whose title names the robot)
LEASE_S = json.loads(zenoh.Config.from_file(str(DEFAULT_CONFIG)).get_json("transport/link/tx/lease")) / 1000


@pytest.fixture(autouse=True)
def _no_user_config(monkeypatch):
    monkeypatch.delenv("ZENOH_CONFIG", raising=False)


def serving(*args: str) -> tuple[Spawned, str, dict]:
    """`seedtool ARGS --listen ENDPOINT` on a free loopback port, once it is on zenoh: (process,
    endpoint, its first line); another port if the one found free was taken before it bound it."""
    for _ in range(PORT_TRIES):
        endpoint = free_endpoint()
        proc = seedtool(*args, "--listen", endpoint)
        line = proc.line()
        if line is not None:
            return proc, endpoint, json.loads(line)
        proc.wait(STARTUP_S)
        if not port_taken(proc.err):
            raise AssertionError(f"seedtool {' '.join(args)} ended without its first line: {proc.err!r}")
    raise AssertionError(f"no free port in {PORT_TRIES} tries")


@pytest.fixture
def mock():
    """`seedtool mock zenoh --world world1` on a free loopback port: (process, endpoint, first line)."""
    proc, endpoint, first = serving("mock", "zenoh", "--world", "world1", "--name", "hil")
    with proc:
        yield proc, endpoint, first


def _address(hex_addr: str) -> tuple[ipaddress.IPv4Address | ipaddress.IPv6Address, int]:
    host, port = hex_addr.split(":")
    raw = bytes.fromhex(host)
    # /proc/net stores the address as 32-bit words in host byte order (little-endian here)
    raw = b"".join(raw[i:i + 4][::-1] for i in range(0, len(raw), 4))
    return ipaddress.ip_address(raw), int(port, 16)


def sockets_of(pid: int) -> list[tuple[str, str, ipaddress._BaseAddress, int]]:
    """(protocol, state, local address, port) of every TCP LISTEN and every UDP socket the process holds."""
    inodes = set()
    for fd in os.listdir(f"/proc/{pid}/fd"):
        try:
            target = os.readlink(f"/proc/{pid}/fd/{fd}")
        except OSError:
            continue
        if target.startswith("socket:["):
            inodes.add(target[8:-1])
    found = []
    for proto in ("tcp", "tcp6", "udp", "udp6"):
        with open(f"/proc/{pid}/net/{proto}") as f:
            for line in f.readlines()[1:]:
                fields = line.split()
                local, state, inode = fields[1], fields[3], fields[9]
                if inode in inodes and (proto.startswith("udp") or state == "0A"):  # 0A: LISTEN
                    found.append((proto, state, *_address(local)))
    return found


def test_mock_zenoh_announces_itself_listens_on_loopback_only_and_serves_the_sim(mock):
    proc, endpoint, first = mock
    assert first["name"] == "hil" and first["key"] == "seedtool/@v1/robots/hil"
    assert first["listen"] == [endpoint] and first["connect"] == [] and first["robot"] == "sim:world1"
    port = int(endpoint.rsplit(":", 1)[1])
    socks = sockets_of(proc.pid)
    assert ("tcp", "0A", ipaddress.ip_address("127.0.0.1"), port) in socks
    assert all(addr.is_loopback for _, _, addr, _ in socks), socks  # nothing beyond 127.0.0.1 ...
    assert not [s for s in socks if s[0].startswith("udp")], socks  # ... and no scouting socket at all
    with ZenohRobot("hil", connect=[endpoint]) as remote:
        assert remote.info["world"] == "world1" and remote.info["kind"] == "sim"
        assert remote.status().time_s == 0 and not remote.status().done
        first_obs = remote.read()
        assert first_obs.t == 0 and len(first_obs.prox) == 8
        x0_start = remote.pose[0]
        remote.drive(100.0, 100.0)
        remote.step()
        assert remote.read().t == pytest.approx(IR_PERIOD_S) and remote.status().time_s == pytest.approx(IR_PERIOD_S)
        x0 = remote.pose[0]
        for _ in range(5):
            remote.drive(100.0, 100.0)
            remote.step()
        assert remote.pose[0] != x0  # it moved
        assert remote.look().shape == (3, 15, 3)
    with ZenohRobot("hil", connect=[endpoint]) as again:  # a new host: a fresh episode from the start
        assert again.status().time_s == 0 and again.pose[0] == x0_start and again.read() == first_obs


def test_killing_the_served_robot_raises_link_lost_within_the_grace_period(mock):
    proc, endpoint, _ = mock
    grace = 1.0
    with ZenohRobot("hil", connect=[endpoint], grace=grace) as remote:
        remote.step()
        proc.kill()
        t0 = time.monotonic()
        with pytest.raises(LinkLost, match="'hil' left zenoh"):
            for _ in range(10_000):
                remote.drive(50.0, 50.0)
                remote.step()
        assert time.monotonic() - t0 < grace + 1.0


def test_a_frozen_robot_side_is_dropped_by_the_short_lease(mock):
    """SIGSTOP keeps the TCP connection open, like a robot that lost power or Wi-Fi: only the lease notices."""
    proc, endpoint, _ = mock
    grace = 1.0
    with ZenohRobot("hil", connect=[endpoint], grace=grace) as remote:
        remote.step()
        proc.send_signal(signal.SIGSTOP)
        try:
            t0 = time.monotonic()
            assert remote.lost.wait(LEASE_S + 1.0)  # its token is gone within about a lease
            assert time.monotonic() - t0 >= LEASE_S / 2  # ... because the lease ran out, not the socket
            with pytest.raises(LinkLost, match="'hil' left zenoh"):
                remote.step()
        finally:
            proc.send_signal(signal.SIGCONT)


def test_seedtool_run_exits_3_with_a_clear_message_when_the_robot_is_gone(tmp_path):
    mock, endpoint, _ = serving("mock", "zenoh", "--name", "hil", "--clock", "x10")
    config = tmp_path / "host.json5"
    config.write_text(json.dumps({"mode": "client", "connect": {"endpoints": [endpoint]},
                                  "scouting": {"multicast": {"enabled": False}}}))
    with mock, seedtool("run", "--robot", "zenoh:hil", "--json", "--out", str(tmp_path / "o"),
                        env={**os.environ, "ZENOH_CONFIG": str(config)}) as host:
        host.until("seedtool run:", "err")  # the run announces itself once the robot is open
        mock.kill()
        t0 = time.monotonic()
        assert host.wait(LINK_GRACE_S + 5) == 3
        assert time.monotonic() - t0 < LINK_GRACE_S + 3
    assert "seedtool: link lost: robot 'hil' left zenoh" in host.err and "Traceback" not in host.err
    summary = json.loads(host.out)  # the summary of the steps it made, the error named
    assert summary["interrupted"] is False and "left zenoh" in summary["error"]
    assert len((tmp_path / "o" / "steps.jsonl").read_text().splitlines()) == summary["steps"]


@pytest.mark.slow
def test_the_hand_controller_reaches_world1s_finish_through_mock_zenoh(mock):
    from ais_runtime.hand import HandController
    from sim.robot import SimRobot

    _, endpoint, _ = mock
    with ZenohRobot("hil", connect=[endpoint]) as remote:
        status = run(remote, HandController(np.random.default_rng(0)))
    assert status is not None and status.completed and status.doors == 2
    direct = SimRobot("world1", seed=0)
    try:
        assert run(direct, HandController(np.random.default_rng(0))) == status  # zenoh changes nothing
    finally:
        direct.close()


@pytest.mark.slow
def test_seedtool_run_of_the_idiotypic_network_over_zenoh_equals_the_sim_run(mock, tmp_path):
    _, endpoint, _ = mock
    config = tmp_path / "host.json5"
    config.write_text(json.dumps({"mode": "client", "connect": {"endpoints": [endpoint]},
                                  "scouting": {"multicast": {"enabled": False}}}))
    logs, films = {}, {}
    for robot, env in (("zenoh:hil", {**os.environ, "ZENOH_CONFIG": str(config)}), ("sim:world1", None)):
        out = tmp_path / robot.replace(":", "-")
        done = subprocess.run([SEEDTOOL, "run", "--robot", robot, "--max-time", "60", "--json", "--out", str(out),
                               "--video", f"{out}.mp4", "--speed", "10"], capture_output=True, text=True, env=env,
                              timeout=60)
        assert done.returncode == 0, done.stderr
        summary = json.loads(done.stdout)
        assert summary["controller"] == "ais" and summary["steps"] > 0 and summary["video"] == f"{out}.mp4"
        logs[robot] = (out / "steps.jsonl").read_text()
        replayed = subprocess.run([SEEDTOOL, "replay", str(out), "--video", f"{out}.gif", "--speed", "10"],
                                  capture_output=True, text=True, timeout=60)
        assert replayed.returncode == 0, replayed.stderr
        films[robot] = [assert_film_matches_log(Path(f"{out}.{kind}"), out, 10) for kind in ("mp4", "gif")]
    assert logs["zenoh:hil"] == logs["sim:world1"]  # every antigen, antibody, wheel speed and pose
    assert '"pose": [' in logs["zenoh:hil"]
    for (zenoh_film, sim_film) in zip(films["zenoh:hil"], films["sim:world1"]):  # the same map, frame by frame
        assert len(zenoh_film) == len(sim_film) and all(
            np.abs(a[:MAP_ROWS].astype(int) - b[:MAP_ROWS]).mean() < 1 for a, b in zip(zenoh_film, sim_film))


def test_ctrl_c_on_the_host_leaves_the_motors_stopped(tmp_path):
    robot = ScriptedRobot()
    server, endpoint = server_on_free_port(robot, "bot")
    config = tmp_path / "host.json5"
    config.write_text(json.dumps({"mode": "client", "connect": {"endpoints": [endpoint]},
                                  "scouting": {"multicast": {"enabled": False}}}))
    env = {**os.environ, "ZENOH_CONFIG": str(config)}
    with server:
        with seedtool("run", "--robot", "zenoh:bot", "--controller", "hand", "--out", str(tmp_path / "o"),
                      env=env) as host:
            assert robot.wait_for(lambda r: r.steps >= 20 and r.wheels != (0.0, 0.0), timeout=20), host.err
            t_int = time.monotonic()
            host.send_signal(signal.SIGINT)
            assert host.wait(WAIT_S) == 130
            assert host.out.startswith("interrupted after")  # the summary survives the interrupt
        t_stop, *last = robot.drives[-1]
        assert last == [0.0, 0.0] and robot.wheels == (0.0, 0.0)
        t_moving = max(t for t, left, right in robot.drives if (left, right) != (0.0, 0.0))
        assert t_moving >= t_int - 1.0  # it was driving when interrupted
        assert t_stop - t_moving < WHEEL_TIMEOUT_S  # stopped by the host's close() or its token, not the watchdog


def test_serve_puts_a_serial_e_puck_on_zenoh():
    """`seedtool serve --robot serial:PTY` over the serial bridge's own mock: sercom -> zenoh -> host."""
    with seedtool("mock", "serial", "--world", "world1", "--clock", "lockstep") as serial_mock:
        pty_path = (serial_mock.line() or "").strip()
        assert pty_path, serial_mock.err
        server, endpoint, first = serving("serve", "--robot", f"serial:{pty_path}", "--name", "wired")
        assert first.get("robot") == f"serial:{pty_path}", server.err
        with server, ZenohRobot("wired", connect=[endpoint]) as remote:
            assert remote.info["kind"] == "serial" and remote.status() is None
            assert not hasattr(remote, "pose")
            readings = []
            for _ in range(5):
                remote.drive(200.0, 200.0)
                remote.step()
                readings.append(remote.read())
            assert [o.t for o in readings] == sorted({o.t for o in readings})  # one new reading per step
            assert all(len(o.prox) == 8 for o in readings)
            assert remote.look().shape[2] == 3


def test_serve_refuses_bad_options():
    with pytest.raises(UserError, match="--clock"):
        zenoh_cmd._pace("x0")
    assert zenoh_cmd._pace("realtime") == IR_PERIOD_S and zenoh_cmd._pace("x4") == IR_PERIOD_S / 4
    with pytest.raises(UserError, match="already on zenoh"):
        zenoh_cmd._serve("zenoh:other", "n", None, None, None, "lockstep", 0, False)
    with pytest.raises(UserError, match="robot name"):
        zenoh_cmd._serve("sim:world1", "a/b", None, None, None, "lockstep", 0, False)
    with pytest.raises(UserError, match="only a sim robot is paced"):
        zenoh_cmd._serve("serial:/dev/null", "n", None, None, None, "realtime", 0, False)


def test_sigterm_ends_the_mock_after_a_hostile_step_request(mock):
    """The issue's case: after one cmd/step with 1e300 speeds the mock froze and SIGTERM did not end it."""
    import msgpack

    from bridge.zenoh import Keys
    from bridge.zenoh import make_config as config

    proc, endpoint, _ = mock
    with zenoh.open(config(None, role="host", connect=[endpoint])) as s:
        request = msgpack.packb({**lease(s, Keys("hil"), "h"), "seq": 1, "wheels": [1e300, -1e300]})
        t0 = time.monotonic()
        replies = list(s.get(Keys("hil")["step"], payload=request, timeout=REPLY_TIMEOUT_S * 3))
        assert len(replies) == 1 and replies[0].ok is not None and time.monotonic() - t0 < REPLY_TIMEOUT_S * 3
    proc.send_signal(signal.SIGTERM)
    assert proc.wait(WAIT_S * 3) == 0
    assert "Traceback" not in proc.err


def _host_config(tmp_path, endpoint: str) -> dict:
    config = tmp_path / "host.json5"
    config.write_text(json.dumps({"mode": "client", "connect": {"endpoints": [endpoint]},
                                  "scouting": {"multicast": {"enabled": False}}}))
    return {**os.environ, "ZENOH_CONFIG": str(config)}


def _refused_in_one_line(proc, *words: str) -> None:
    lines = [line for line in proc.err.splitlines() if line.startswith("seedtool: ")]
    assert len(lines) == 1 and lines[0].startswith("seedtool: refused: ") and "Traceback" not in proc.err, proc.err
    for word in words:
        assert word in lines[0], (word, lines[0])


def test_seedtool_run_against_a_robot_another_host_drives_is_refused_at_once(tmp_path):
    """The issue's case: two `seedtool run --robot zenoh:NAME` at once both ran to exit 0 on one robot,
    each resetting and stepping the other's episode. The second is refused in one line, exit 3, and
    leaves nothing behind; the first's run is untouched."""
    from test_zenoh import _Driving

    robot = ScriptedRobot()
    resets = []
    server, endpoint = server_on_free_port(robot, "bot", on_new_host=lambda: resets.append(robot.steps))
    with server, ZenohRobot("bot", connect=[endpoint]) as first:
        driving = _Driving(first)
        with seedtool("run", "--robot", "zenoh:bot", "--controller", "hand", "--out", str(tmp_path / "o"),
                      env=_host_config(tmp_path, endpoint)) as second:
            assert second.wait(STARTUP_S) == 3
        _refused_in_one_line(second, f"robot bot is driven by host {server.holder} (one host at a time)")
        at = robot.steps
        assert robot.wait_for(lambda r: r.steps >= at + 20), driving.error
        driving.stop()
    assert resets == [0] and not (tmp_path / "o").exists()


def test_seedtool_run_ends_in_one_line_when_another_process_answers_for_the_robot(tmp_path):
    """The issue's case: a local queryable on .../cmd/step answering "done" made `seedtool run` report a
    completed run in 1.0 s, exit 0. Now exit 3, one line naming the impostor's session, the robot stopped."""
    import msgpack

    from bridge.zenoh import Keys
    from test_zenoh import host_session

    robot = ScriptedRobot()
    server, endpoint = server_on_free_port(robot, "bot")
    done = {"seq": 1, "stamp": 0, "obs": {"seq": 1, "stamp": 0, "t": 1.0, "prox": [0] * 8}, "pose": None,
            "status": {"time_s": 1.0, "doors": 2, "collisions": 0, "completed": True, "done": True, "t_i": 1.0}}
    with server, host_session(endpoint) as impostor:
        zid = str(impostor.info.zid())
        impostor.declare_queryable(Keys("bot")["step"], lambda q: q.reply(q.key_expr, msgpack.packb(done)))
        with seedtool("run", "--robot", "zenoh:bot", "--controller", "hand", "--json", "--out", str(tmp_path / "o"),
                      env=_host_config(tmp_path, endpoint)) as host:
            assert host.wait(STARTUP_S) == 3
    _refused_in_one_line(host, f"came from zenoh session {zid}, not from robot 'bot'")
    summary = json.loads(host.out)
    assert summary["completed"] is False and "another process answers in its name" in summary["error"]
    assert robot.wheels == (0.0, 0.0)
