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


def test_a_failing_video_leaves_the_summary_and_the_log(tmp_path, monkeypatch):
    def broken(*args, **kw):
        raise OSError(28, "No space left on device")

    monkeypatch.setattr("sim.video.VideoFile.write", broken)
    monkeypatch.chdir(tmp_path)
    outcome = cli("run", "--controller", "hand", "--json", "--out", "o", "--max-time", "5", "--video", "o.mp4")
    assert outcome.code == 0, outcome
    summary = json.loads(outcome.out)
    assert summary["video"] is None and summary["steps"] == len(steps(tmp_path / "o"))
    assert "seedtool run: no video (--video o.mp4: cannot write (No space left on device))" in outcome.err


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
