"""Films of runs (sim/video.py, `seedtool run --video`, `seedtool replay`): the real CLI, sim and encoders;
every video is decoded and its robot found in the frames where the log puts it."""

from __future__ import annotations

import json
import math
import shutil
from pathlib import Path

import cv2
import numpy as np
import pytest

from inproc import cli
from seeds.robot import IR_PERIOD_S
from sim.world import WORLDS_DIR, load_world

MARGIN, PANEL = 12, 150  # sim/video.py MARGIN_PX, PANEL_PX, re-derived here
ROBOT_BGR = (30, 30, 220)


def decoded(path: Path) -> list[np.ndarray]:
    """Every frame of an MP4 (OpenCV) or a GIF (Pillow, composited), BGR."""
    if path.suffix == ".gif":
        from PIL import Image, ImageSequence

        with Image.open(path) as im:
            return [cv2.cvtColor(np.asarray(f.convert("RGB")), cv2.COLOR_RGB2BGR) for f in ImageSequence.Iterator(im)]
    cap = cv2.VideoCapture(str(path))
    frames = []
    while True:
        ok, frame = cap.read()
        if not ok:
            return frames
        frames.append(frame)


def steps(run: Path) -> list[dict]:
    return [json.loads(line) for line in (run / "steps.jsonl").read_text().splitlines()]


def pixel(world, frame_width: int, x: float, y: float) -> tuple[float, float]:
    """Where the map puts a world point: 160 px a metre (the default worlds fit), centred, y up."""
    x0, y0, x1, y1 = world.bounds
    scale = 160
    return (frame_width - (x1 - x0) * scale) / 2 + (x - x0) * scale, MARGIN + (y1 - y) * scale


def robot_at(frame: np.ndarray, near: tuple[float, float], reach: int = 25) -> tuple[float, float] | None:
    """The centroid of the robot's red within `reach` pixels of `near`, or None if there is none."""
    c0, r0 = max(0, int(near[0]) - reach), max(0, int(near[1]) - reach)
    box = frame[r0:int(near[1]) + reach, c0:int(near[0]) + reach].astype(int)
    red = (box[..., 2] > 150) & (box[..., 1] < 100) & (box[..., 0] < 100)
    if red.sum() < 20:
        return None
    rows, cols = np.nonzero(red)
    return c0 + cols.mean(), r0 + rows.mean()


def assert_film_matches_log(video: Path, run: Path, speed: float, tolerance: float = 1.5) -> list[np.ndarray]:
    """The frame count the playback speed implies, and the robot where the log says in every 5th frame."""
    frames = decoded(video)
    log = steps(run)
    every = max(1, math.ceil(speed / IR_PERIOD_S / 6 - 1e-9))  # sim/video.py MAX_FPS = 6
    assert len(frames) == math.ceil(len(log) / every)
    world = load_world(json.loads((run / "run.json").read_text())["world"]["name"])
    for j in range(0, len(frames), 5):
        x, y, _ = log[j * every]["pose"]
        want = pixel(world, frames[j].shape[1], x, y)
        got = robot_at(frames[j], want)
        assert got is not None and math.dist(got, want) < tolerance, (j, got, want)
    return frames


def test_run_films_its_own_run_where_the_log_puts_the_robot(tmp_path, monkeypatch):
    monkeypatch.chdir(tmp_path)
    outcome = cli("run", "--robot", "sim:world2", "--seed", "1", "--max-time", "40", "--json", "--out", "o",
                  "--video", "o.mp4", "--speed", "4")
    assert outcome.code == 0, outcome
    summary = json.loads(outcome.out)
    assert summary["video"] == "o.mp4" and not summary["completed"]
    log = steps(tmp_path / "o")
    assert len(log) == summary["steps"] and all(len(r["dummies"]) == 1 and len(r["prox"]) == 8 for r in log)
    frames = assert_film_matches_log(tmp_path / "o.mp4", tmp_path / "o", 4)
    width = frames[0].shape[1]
    world = load_world("world2")
    (dx, dy, _), = log[0]["dummies"]
    c, r = (round(v) for v in pixel(world, width, dx, dy))
    dummy = np.median(frames[0][r - 3:r + 4, c - 3:c + 4].reshape(-1, 3), axis=0)
    assert np.abs(dummy - 95).max() < 30  # the dummy, grey (its heading a dark line), at its logged start
    assert frames[0].shape[0] == -(-(round(2 * 160) + 2 * MARGIN + PANEL) // 8) * 8


def test_replay_makes_a_gif_with_the_same_frames_and_a_failing_codec_falls_back_to_one(tmp_path, monkeypatch):
    monkeypatch.chdir(tmp_path)
    assert cli("run", "--controller", "hand", "--max-time", "30", "--out", "o").code == 0
    outcome = cli("replay", "o", "--video", "o.gif", "--speed", "8", "--json")
    assert outcome.code == 0, outcome
    info = json.loads(outcome.out)
    gif = assert_film_matches_log(tmp_path / "o.gif", tmp_path / "o", 8)
    assert info["frames"] == len(gif) and info["steps"] == len(steps(tmp_path / "o"))
    assert info["fps"] == pytest.approx(8 / IR_PERIOD_S / info["every"], abs=1e-4)

    monkeypatch.setattr("sim.video.FOURCC", "ZZZZ")  # a codec this OpenCV does not have
    outcome = cli("replay", "o", "--video", "x.mp4", "--speed", "8")
    assert outcome.code == 0, outcome
    assert "no MP4 codec here; wrote an animated GIF, x.gif" in outcome.err
    assert not (tmp_path / "x.mp4").exists() and len(decoded(tmp_path / "x.gif")) == len(gif)
    assert sorted(p.name for p in tmp_path.iterdir()) == ["o", "o.gif", "x.gif"]  # no temporary file left


def test_run_and_replay_feed_the_film_the_same_records(tmp_path, monkeypatch):
    """One step stream, many sinks: the film `run --video` makes live and the one `replay` makes from the
    log are the same file, byte for byte (GIF: no timestamps in it)."""
    monkeypatch.chdir(tmp_path)
    assert cli("run", "--controller", "hand", "--max-time", "20", "--out", "o", "--video", "live.gif").code == 0
    assert cli("replay", "o", "--video", "again.gif").code == 0
    live, again = (tmp_path / "live.gif").read_bytes(), (tmp_path / "again.gif").read_bytes()
    assert len(decoded(tmp_path / "live.gif")) == len(steps(tmp_path / "o")) > 50 and live == again


def test_replay_draws_the_runs_own_world_after_the_file_changed(tmp_path, monkeypatch):
    monkeypatch.chdir(tmp_path)
    shutil.copy(WORLDS_DIR / "world1.toml", tmp_path / "mine.toml")
    assert cli("run", "--controller", "hand", "--robot", "sim:mine.toml", "--max-time", "6", "--out", "o").code == 0
    (tmp_path / "mine.toml").write_text("not a world")
    outcome = cli("replay", "o", "--video", "o.mp4")
    assert outcome.code == 0, outcome
    assert len(decoded(tmp_path / "o.mp4")) == len(steps(tmp_path / "o"))  # real time: every step a frame


def test_a_closed_door_is_drawn_once_the_robot_is_clear_of_it():
    from sim.video import Film

    world = load_world("world1")
    film = Film(world)
    door = world.doors[0]
    centre = door.seg.midpoint
    at = tuple(round(v) for v in film.px(*centre))
    record = {"t": 0.0, "antigen": 0, "left": 0.0, "right": 0.0, "doors": 0}
    inside = film.frame({**record, "pose": [centre[0] - 0.3, centre[1], 0.0]})
    passing = film.frame({**record, "doors": 1, "pose": [centre[0] + 0.04, centre[1], 0.0]})  # in the doorway
    beyond = film.frame({**record, "doors": 1, "pose": [centre[0] + 0.3, centre[1], 0.0]})
    back = film.frame({**record, "doors": 1, "pose": [centre[0] - 0.3, centre[1], 0.0]})
    door_bgr = np.array(door.colour[::-1])
    assert np.abs(inside[at[1], at[0]].astype(int) - door_bgr).max() > 60  # open
    assert not np.array_equal(passing[at[1], at[0]], door_bgr)  # still open while the robot is in the doorway
    assert np.array_equal(beyond[at[1], at[0]], door_bgr) and np.array_equal(back[at[1], at[0]], door_bgr)


def test_a_film_the_disk_refuses_leaves_the_summary_and_the_log_and_exits_1(tmp_path, monkeypatch):
    def broken(*args, **kw):
        raise OSError(28, "No space left on device")

    monkeypatch.setattr("sim.video._Mp4.write", broken)  # what the disk says through the encoder
    monkeypatch.chdir(tmp_path)
    outcome = cli("run", "--controller", "hand", "--json", "--out", "o", "--max-time", "5", "--video", "o.mp4")
    assert outcome.code == 1, outcome
    summary = json.loads(outcome.out)
    assert summary["video"] is None and summary["steps"] == len(steps(tmp_path / "o"))
    assert [line for line in outcome.err.splitlines() if line.startswith("seedtool: ")] == \
        ["seedtool: error: cannot write o.mp4 (No space left on device)"]


def test_an_mp4_that_does_not_decode_whole_is_refused(tmp_path):
    """OpenCV 4's writer says nothing of a refused write (OpenCV 5 returns False, tests/test_full_disk.py):
    the MP4 is decoded back before it takes its name."""
    from sim.video import _check_mp4, write_video

    frames = [np.full((64, 96, 3), 40 * k, np.uint8) for k in range(6)]
    path, n = write_video(tmp_path / "f.mp4", iter(frames), 5.0)
    assert n == 6 and len(decoded(path)) == 6
    _check_mp4(str(path), 6)  # whole
    data = path.read_bytes()
    for bad, frames_said in ((data[: len(data) // 2], 6), (data, 7)):
        (tmp_path / "bad.mp4").write_bytes(bad)
        with pytest.raises(OSError, match="incomplete"):
            _check_mp4(str(tmp_path / "bad.mp4"), frames_said)


def _run_dir(tmp_path: Path, lines: list[str]) -> Path:
    run = tmp_path / "r"
    run.mkdir()
    header = {"format": "seedtool.run", "version": 1, "robot": "serial:/dev/x", "controller": "hand", "seed": 0,
              "period_s": IR_PERIOD_S, "world": {"name": "world1", "toml": None}}
    (run / "run.json").write_text(json.dumps(header))
    (run / "steps.jsonl").write_text("".join(lines))
    return run


STEP = '{"t": %s, "antigen": 0, "left": 100.0, "right": 100.0%s}\n'


def test_steps_without_a_pose_are_named_and_left_out(tmp_path, monkeypatch):
    monkeypatch.chdir(tmp_path)
    posed = [STEP % (0.192 * k, ', "pose": [0.3, 1.0, 0.0]') for k in range(3)]
    run = _run_dir(tmp_path, [STEP % (0.0, "")] * 2 + posed + ['{"t": 0.7, "anti'])  # cut short by a kill
    outcome = cli("replay", "r", "--video", "v.gif")
    assert outcome.code == 0, outcome
    assert "seedtool: 2 of 5 steps have no pose and are not filmed" in outcome.err
    assert len(decoded(tmp_path / "v.gif")) == 3
    (run / "steps.jsonl").write_text(STEP % (0.0, "") * 4)
    outcome = cli("replay", "r", "--video", "w.gif")
    assert outcome.refused_in_one_line() and "no step has a pose (a real robot's run logs none)" in outcome.err
    assert not (tmp_path / "w.gif").exists()


@pytest.mark.parametrize("lines, args, words", [
    (["garbage\n", STEP % (0, "")], (), ["steps.jsonl line 1", "not valid JSON"]),
    ([STEP % (0, ', "pose": [1, 2]')], (), ["line 1", "pose", "[x, y, heading]"]),
    ([STEP % (0, ', "pose": [1, 2, 3], "antigen": 9')], (), ["antigen"]),
    ([STEP % (0, ', "pose": [1, 2, 3], "chosen": [1, 2]')], (), ["behaviour: missing"]),
    ([STEP % (0, ', "pose": [1, 2, 3]')], ("--speed", "0"), ["--speed"]),
    ([STEP % (0, ', "pose": [1, 2, 3]')], ("--speed", "nan"), ["--speed"]),
    ([STEP % (0, ', "pose": [1, 2, 3]')], ("--video", "v.avi"), ["v.avi", ".mp4 or .gif"]),
    ([STEP % (0, ', "pose": [1, 2, 3]')], ("--video", "nowhere/v.mp4"), ["no folder nowhere"]),
])
def test_bad_run_directories_and_options_are_refused_in_one_line(tmp_path, monkeypatch, lines, args, words):
    monkeypatch.chdir(tmp_path)
    _run_dir(tmp_path, lines)
    outcome = cli("replay", "r", *(args or ("--video", "v.mp4")))
    assert outcome.refused_in_one_line(), outcome
    assert all(w in outcome.err for w in words), outcome.err
    assert sorted(p.name for p in tmp_path.iterdir()) == ["r"]


def test_replay_of_what_is_not_a_run_is_refused(tmp_path, monkeypatch):
    monkeypatch.chdir(tmp_path)
    (tmp_path / "empty").mkdir()
    for args, word in ((("nope",), "not a folder"), (("empty",), "no run.json")):
        outcome = cli("replay", *args)
        assert outcome.refused_in_one_line() and word in outcome.err, outcome
    run = _run_dir(tmp_path, [STEP % (0, ', "pose": [1, 2, 3]')])
    (run / "run.json").write_text(json.dumps({"format": "seedtool.run", "period_s": 0.192, "world": None}))
    outcome = cli("replay", "r")
    assert outcome.refused_in_one_line() and "the run has no world" in outcome.err, outcome


LONG = "v" * 300  # a name no file system takes (ENAMETOOLONG)


@pytest.mark.parametrize("video, words", [("/sys/kernel/x.mp4", "cannot write in /sys/kernel"),
                                          (f"{LONG}.mp4", "the name is 304 bytes long"),
                                          (f"{LONG}/x.mp4", "File name too long")])
def test_run_refuses_a_film_it_cannot_write_before_the_robot_moves(tmp_path, monkeypatch, video, words):
    """Before, `--video /sys/kernel/x.mp4` drove the robot through a whole run (over WiFi, 5 s), then
    said "no video", exit 0; a 300-character name raised ENAMETOOLONG, in `run` before the robot moved."""
    from bridge.mock_wifi import MockWifi
    from test_serial import ToyRobot

    monkeypatch.chdir(tmp_path)
    toy = ToyRobot()
    with MockWifi(toy) as mock:
        outcome = cli("run", "--robot", f"wifi:{mock.url}", "--controller", "hand", "--max-time", "5", "--out", "o",
                      "--video", video)
        assert outcome.refused_in_one_line() and words in outcome.err, outcome
        assert mock.wait_event("connected", 0.5) is None and toy.steps == 0  # never connected, never stepped
    assert sorted(p.name for p in tmp_path.iterdir()) == []  # the run's folder is not left behind


@pytest.mark.parametrize("args, words", [(("--video", f"{LONG}.gif"), "the name is 304 bytes long"),
                                         (("--video", "/sys/kernel/x.mp4"), "cannot write in /sys/kernel"),
                                         (("--speed", "1e-6"), "--speed 1e-06: must be from 0.01"),
                                         (("--speed", "1e300"), "must be from 0.01 to 1000")])
def test_replay_refuses_a_name_a_place_or_a_speed_it_cannot_film_in_one_line(tmp_path, monkeypatch, args, words):
    """A 300-character name (ENAMETOOLONG) and --speed 1e-6 (OverflowError in the GIF's frame delays) were
    tracebacks."""
    monkeypatch.chdir(tmp_path)
    _run_dir(tmp_path, [STEP % (0, ', "pose": [1, 2, 3]')])
    outcome = cli("replay", "r", *(args if args[0] == "--video" else ("--video", "v.gif", *args)))
    assert outcome.refused_in_one_line() and words in outcome.err, outcome
    assert sorted(p.name for p in tmp_path.iterdir()) == ["r"]


def test_a_pose_far_outside_any_world_is_refused_naming_its_line(tmp_path, monkeypatch):
    """x = 1e8 raised cv2.error from the drawing."""
    monkeypatch.chdir(tmp_path)
    _run_dir(tmp_path, [STEP % (0, ', "pose": [0.3, 1, 0]'), STEP % (0.192, ', "pose": [1e8, 1, 0]')])
    outcome = cli("replay", "r", "--video", "v.mp4")
    assert outcome.refused_in_one_line() and "line 2: pose" in outcome.err and "within 10000 m" in outcome.err


def test_every_output_file_that_exists_is_refused_without_force_and_replaced_whole_with_it(tmp_path, monkeypatch):
    """One rule (README, *Output files*): before, `export -o EXISTING` wrote over it silently while
    `calibrate` refused, and a film replaced its namesake."""
    monkeypatch.chdir(tmp_path)
    assert cli("run", "--controller", "hand", "--max-time", "3", "--out", "o", "--video", "o.mp4").code == 0
    films = {"o.mp4": (tmp_path / "o.mp4").read_bytes()}
    for args, name in ((("replay", "o", "--video", "o.mp4"), "o.mp4"), (("replay", "o"), "o/run.mp4"),
                       (("world", "world1", "--png", "o.mp4"), "o.mp4"),
                       (("run", "--controller", "hand", "--max-time", "3", "--out", "p", "--video", "o.mp4"), "o.mp4")):
        if name not in films:
            assert cli(*args).code == 0
            films[name] = (tmp_path / name).read_bytes()
        before = sorted(p.name for p in tmp_path.rglob("*"))
        outcome = cli(*args)
        assert outcome.refused_in_one_line() and "exists; give --force" in outcome.err, (args, outcome)
        assert sorted(p.name for p in tmp_path.rglob("*")) == before and (tmp_path / name).read_bytes() == films[name]
    outcome = cli("run", "--controller", "hand", "--max-time", "3", "--out", "o")
    assert outcome.refused_in_one_line() and "holds a previous run (run.json); give --force" in outcome.err
    outcome = cli("run", "--controller", "hand", "--seed", "5", "--max-time", "6", "--out", "o", "--video", "o.mp4",
                  "--force", "--json")
    assert outcome.code == 0, outcome
    assert json.loads((tmp_path / "o" / "run.json").read_text())["seed"] == 5 and len(steps(tmp_path / "o")) == 32
    assert len(decoded(tmp_path / "o.mp4")) == 32  # the new run's film, whole
    assert cli("replay", "o", "--video", "o.mp4", "--speed", "2", "--force").code == 0
    assert len(decoded(tmp_path / "o.mp4")) == 16
    assert not [p for p in tmp_path.rglob(".*")]  # no temporary file left


def test_a_rerun_recording_that_exists_is_refused_without_force(tmp_path, monkeypatch):
    """`--rerun FILE.rrd` is an output file like the others (README, *Output files*)."""
    monkeypatch.chdir(tmp_path)
    assert cli("run", "--controller", "hand", "--max-time", "3", "--out", "r").code == 0
    (tmp_path / "o.rrd").write_bytes(b"an earlier recording")
    for args in (("run", "--controller", "hand", "--max-time", "3", "--out", "o", "--rerun", "o.rrd"),
                 ("replay", "r", "--rerun", "o.rrd")):
        outcome = cli(*args)
        assert outcome.refused_in_one_line() and "--rerun o.rrd: exists; give --force" in outcome.err, outcome
    assert (tmp_path / "o.rrd").read_bytes() == b"an earlier recording" and not (tmp_path / "o").exists()
    assert cli("replay", "r", "--rerun", "o.rrd", "--force").code == 0
    assert (tmp_path / "o.rrd").read_bytes() != b"an earlier recording"
