"""A full disk, for real: each command runs in a process whose file-size limit (RLIMIT_FSIZE, SIGXFSZ
ignored as Python does) makes the kernel refuse a write with EFBIG part-way, as the issue's
`ulimit -f 8` probe did. A run stops the robot first, then says so in one line with its summary, and
leaves a log of whole lines; evolve and the experiments end in one line, their files whole and the
work resumable, and resumed once there is room they end exactly as an uninterrupted run."""

from __future__ import annotations

import json
import resource
import subprocess
import sys
from pathlib import Path

import pytest

from bridge import sercom, wifi
from bridge.mock_serial import MockSerial
from bridge.mock_wifi import MockWifi
from ga import rundir
from inproc import cli
from test_serial import ToyRobot
from tiny_worlds import reachable

SEEDTOOL = [sys.executable, "-c", "from seedtool.cli import main; main()"]
TIMEOUT_S = 120  # the longest any one command here may take on a loaded 2-core machine


def limited(args: list[str], max_bytes: int, **kw) -> subprocess.CompletedProcess:
    """`seedtool ARGS` in a process that cannot make any file larger than max_bytes."""
    def limit() -> None:
        resource.setrlimit(resource.RLIMIT_FSIZE, (max_bytes, max_bytes))

    return subprocess.run([*SEEDTOOL, *args], capture_output=True, text=True, timeout=TIMEOUT_S,
                          preexec_fn=limit, **kw)


def one_error_line(proc: subprocess.CompletedProcess, *words: str) -> str:
    """The one line on stderr, `seedtool: error: cannot write ...`, with exit status 1 and no traceback."""
    assert proc.returncode == 1, (proc.returncode, proc.stderr)
    assert "Traceback" not in proc.stderr, proc.stderr
    lines = [line for line in proc.stderr.splitlines() if line.startswith("seedtool: ")]
    assert len(lines) == 1 and lines[0].startswith("seedtool: error: cannot write "), proc.stderr
    for word in words:
        assert word in lines[0], (word, lines[0])
    return lines[0]


class _Wire:
    """Every byte a mock's device receives from its host, recorded on the way in."""

    def __init__(self, mock) -> None:
        self.received = bytearray()
        feed = mock.device.feed
        mock.device.feed = lambda data: (self.received.extend(data), feed(data))[1]


def _last_command_stops_the_motors(kind: str, received: bytes) -> bool:
    if kind == "wifi":  # the last 21-byte packet's wheel speeds
        _, left, right = wifi.parse_command(received[received.rindex(bytes([wifi.COMMAND])):])
        return (left, right) == (0, 0)
    return received.endswith(sercom.ascii_request("S"))  # the serial driver's stop


@pytest.mark.parametrize("kind", ["wifi", "serial"])
def test_a_full_disk_stops_the_robot_first_and_ends_the_run_in_one_line(kind, tmp_path):
    """The issue's case: the log outgrows what the disk takes 20-odd steps into a run against a robot
    without a watchdog of its own. Before, `log.close()` raised in the `finally` ahead of the robot's
    close: a traceback, no summary, a half line, and the robot's last command (652, 652) stood."""
    toy = ToyRobot()
    mock = MockWifi(toy) if kind == "wifi" else MockSerial(toy, tcp_port=0)
    wire = _Wire(mock)
    with mock:
        spec = f"wifi:{mock.url}" if kind == "wifi" else f"serial:{mock.url}"
        proc = limited(["run", "--robot", spec, "--controller", "hand", "--max-time", "30", "--json",
                        "--out", str(tmp_path / "o")], 2048)
        assert mock.wait_event("disconnected", TIMEOUT_S) is not None
    log = tmp_path / "o" / "steps.jsonl"
    one_error_line(proc, str(log), "File too large")
    assert _last_command_stops_the_motors(kind, bytes(wire.received))
    summary = json.loads(proc.stdout)  # the summary still comes, naming the error
    assert summary["error"] == f"cannot write {log} (File too large)" and summary["interrupted"] is False
    text = log.read_text()
    assert text.endswith("\n") and 0 < len(text) <= 2048
    lines = [json.loads(line) for line in text.splitlines()]  # every line whole
    assert len(lines) == summary["steps"] and {"t", "antigen", "left", "right"} <= set(lines[-1])


def _evolve_args(world: Path, out: Path) -> list[str]:
    return ["evolve", "--world", str(world), "--scheme", "single-5", "--generations", "1", "--seed", "3",
            "--workers", "1", "--quiet", "--engine", "compiled", "--reeval", "2", "--out", str(out)]  # tests no engine


def _content(run: Path) -> dict:
    doc = json.loads((run / rundir.SEED_FILE).read_text())
    return {"metrics": doc["metrics"], "antigens": doc["antigens"]}


@pytest.mark.slow
@pytest.mark.parametrize("max_bytes, fails", [(2048, "checkpoint.json"), (16384, "fitness.png")])
def test_a_full_disk_ends_evolve_in_one_line_marked_failed_and_resumable(tmp_path, monkeypatch, max_bytes, fails):
    """The checkpoint (2.8 KiB) is refused in the loop, or the plot (34 KiB) in the final save; the
    manifest says failed, and a resume with room ends with the uninterrupted run's seed file."""
    world = tmp_path / "open.toml"
    world.write_text(reachable("open"))
    proc = limited(_evolve_args(world, tmp_path / "full"), max_bytes)
    one_error_line(proc, str(tmp_path / "full" / fails), "File too large")
    manifest = json.loads((tmp_path / "full" / rundir.MANIFEST).read_text())
    assert manifest["status"] == "failed" and "File too large" in manifest["error"]
    monkeypatch.chdir(tmp_path)
    assert cli("evolve", "--resume", str(tmp_path / "full"), "--workers", "1", "--quiet").code == 0
    assert cli(*_evolve_args(world, tmp_path / "room")).code == 0
    assert json.loads((tmp_path / "full" / rundir.MANIFEST).read_text())["status"] == "done"
    assert _content(tmp_path / "full") == _content(tmp_path / "room")


def test_a_full_disk_ends_an_experiment_in_one_line_with_every_stored_result_whole(tmp_path, monkeypatch):
    """Hand-controller episodes in a tiny world: the first stored result (about 1 KiB) is refused."""
    world = tmp_path / "open.toml"
    world.write_text(reachable("open"))
    args = ["experiment", "ga", "--world", str(world), "--repeats", "0", "--hand-runs", "2", "--reeval", "0",
            "--workers", "1", "--quiet", "--seed", "4"]
    proc = limited([*args, "--out", str(tmp_path / "full")], 512)
    one_error_line(proc, str(tmp_path / "full" / "results"), "File too large")
    assert [p for p in (tmp_path / "full").rglob("*") if p.is_file()] == []  # nothing half-written
    monkeypatch.chdir(tmp_path)
    assert cli(*args, "--out", str(tmp_path / "full")).code == 0
    assert cli(*args, "--out", str(tmp_path / "room")).code == 0
    stored = {run: {p.relative_to(tmp_path / run): json.loads(p.read_text())["result"]
                    for p in sorted((tmp_path / run / "results").rglob("*.json"))} for run in ("full", "room")}
    assert len(stored["full"]) == 2 and stored["full"] == stored["room"]


def _hidden(folder: Path) -> list[str]:
    return sorted(p.name for p in folder.rglob(".*"))


def test_a_film_the_disk_cuts_short_is_absent_and_leaves_its_namesake_untouched(tmp_path, monkeypatch):
    """The issue's `(ulimit -f 50; seedtool replay RUN --video x.mp4)`: exit 0, "0.05 MB", and a corrupt
    MP4 (no moov atom, 0 frames) in place of a good film of the same name. Now: exit 1 in one line, the
    good film byte for byte as it was, no film of a new name, no temporary file."""
    from test_video import decoded

    monkeypatch.chdir(tmp_path)
    assert cli("run", "--controller", "hand", "--max-time", "20", "--out", "r").code == 0
    assert cli("replay", "r", "--video", "x.mp4").code == 0  # every step a frame: about 0.7 MB
    good = (tmp_path / "x.mp4").read_bytes()
    steps = len((tmp_path / "r" / "steps.jsonl").read_text().splitlines())
    assert len(decoded(tmp_path / "x.mp4")) == steps
    limit = 50 * 1024
    one_error_line(limited(["replay", "r", "--video", "x.mp4", "--force"], limit, cwd=tmp_path), "x.mp4")
    assert (tmp_path / "x.mp4").read_bytes() == good
    one_error_line(limited(["replay", "r", "--video", "new.mp4"], limit, cwd=tmp_path), "new.mp4")
    assert not (tmp_path / "new.mp4").exists() and _hidden(tmp_path) == []


def test_run_video_on_a_full_disk_exits_1_after_its_summary_with_no_film(tmp_path):
    """`run --video` said "video x.mp4" of the same corrupt film. The log (about 30 KiB) fits, the film
    (about 0.7 MB at real time) does not: the summary, then one line, exit 1."""
    proc = limited(["run", "--controller", "hand", "--max-time", "20", "--json", "--out", "o", "--video", "o.mp4"],
                   100 * 1024, cwd=tmp_path)
    one_error_line(proc, "o.mp4")
    summary = json.loads(proc.stdout)
    assert summary["video"] is None and summary["error"] is None and summary["steps"] == 105
    assert len((tmp_path / "o" / "steps.jsonl").read_text().splitlines()) == 105
    assert not (tmp_path / "o.mp4").exists() and _hidden(tmp_path) == []
