"""The Rerun view (seedtool/view.py): real runs, real recordings read back with Rerun's own dataframe API
(rerun.chunk + DataFusion), a real web viewer on loopback. Every value is checked against the run's step
log, the file `seedtool replay` reads."""

from __future__ import annotations

import json
import math
import os
import signal
import sys
import urllib.request
from pathlib import Path

import numpy as np
import pytest
import rerun.chunk as rc  # the test extra has the view extra, with DataFusion for the dataframe API

from inproc import cli
from seeds.antigens import ANTIGEN_NAMES
from seeds.reinforcement import MAX_SCORE
from seeds.seedfile import ANTIBODIES_PER_ANTIGEN
from seeds.vision import CAMERA_HEIGHT, CAMERA_WIDTH
from sim.epuck import BODY_RADIUS
from sim.video import blob_columns, ir_colours, ir_rays
from sim.world import load_world


REFERENCE = Path(__file__).resolve().parents[1] / "seeds" / "reference" / "world1-5x5.seed.json"
QUICK_CYCLES = "cycle_onset_s = 10.0\ncycle_s = 30.0\n"  # the trap's confinement fails an antibody within a minute
TRAP_S, WORLD2_S = 150, 60  # simulated seconds of the two test runs (episode seeds 0 and 9100)


def _run(tmp: Path, name: str, *args: str) -> tuple[Path, Path]:
    out, rrd = tmp / name, tmp / f"{name}.rrd"
    got = cli("run", "--out", str(out), "--rerun", str(rrd), "--engine", "compiled", "--json", *args)
    assert got.code == 0, got.err
    return out, rrd


@pytest.fixture(scope="module")
def runs(tmp_path_factory):
    """The trap with cycle evidence quick to fire (doors, collisions, stalls, failures, the camera) and World 2
    (a dummy robot), each recorded by `seedtool run --rerun`."""
    tmp = tmp_path_factory.mktemp("view")
    config = tmp / "quick.toml"
    config.write_text(QUICK_CYCLES)
    trap = _run(tmp, "trap", "--robot", "sim:trap", "--seeds", str(REFERENCE), "--config", str(config),
                "--max-time", str(TRAP_S))
    world2 = _run(tmp, "world2", "--robot", "sim:world2", "--seed", "9100", "--max-time", str(WORLD2_S))
    return {"trap": trap, "world2": world2}


def steps(run: Path) -> list[dict]:
    return [json.loads(line) for line in (run / "steps.jsonl").read_text().splitlines()]


class Recording:
    """A .rrd read back through Rerun's dataframe API, one entity at a time on the `step` timeline."""

    def __init__(self, path: Path) -> None:
        self.store = rc.RrdReader(path).stream().collect()
        self.table = self.store.reader(index="step").to_arrow_table()
        self.columns = self.table.column_names

    def entities(self) -> set[str]:
        return {c.split(":")[0] for c in self.columns if c.startswith("/")}

    def rows(self, entity: str, component: str) -> dict[int, object]:
        """{step: value} of every row of the entity that has the component (`Archetype:field`)."""
        column = f"{entity}:{component}"
        assert column in self.columns, f"{column} not in the recording"
        got = self.table.select(["step", column]).to_pylist()
        return {r["step"]: r[column] for r in got if r[column] is not None}

    def texts(self, entity: str) -> dict[int, list[str]]:
        """{step: every TextLog line logged at it}: several events may share a step."""
        column = f"{entity}:TextLog:text"
        out: dict[int, list[str]] = {}
        for r in self.table.select(["step", column]).to_pylist():
            if r[column] is not None:
                out.setdefault(r["step"], []).extend(r[column])
        return out

    def static(self, entity: str, component: str):
        table = self.store.reader(index=None, contents=entity).to_arrow_table()
        return table.column(f"{entity}:{component}").to_pylist()[0]


@pytest.fixture(scope="module")
def trap(runs):
    out, rrd = runs["trap"]
    return steps(out), Recording(rrd)


def f32(values) -> np.ndarray:
    return np.asarray(values, dtype=np.float32)


def test_the_run_has_something_of_everything_to_show(trap):
    log, _ = trap
    last = log[-1]
    assert last["doors"] >= 1 and last["collisions"] >= 1 and last["stalls"] >= 1
    assert any(r.get("event") for r in log) and any(r.get("camera") for r in log) and max(r["cycle"] for r in log) > 0.5


def test_every_entity_is_there_with_one_row_per_control_step(trap):
    log, rec = trap
    n = len(log)
    per_step = {"/network/antigen", "/network/antibody", "/network/cycle", "/network/state", "/robot/wheels",
                "/network/concentration", "/network/stimulation",
                "/sensors/ir", "/sensors/camera/blob", "/supervisor/doors", "/supervisor/collisions",
                "/supervisor/stalls", "/world/robot", "/world/robot/heading", "/world/robot/ir", "/world/robot/camera",
                "/world/trail", "/world/odometry/robot", "/world/odometry/trail"}
    sparse = {"/network/reward", "/sensors/camera", "/events", "/world/doors"}
    static = {"/world", "/world/map/walls", "/world/map/markers", "/world/map/finish", "/world/map/start",
              "/world/map/rooms", "/world/map/obstacles", "/world/odometry"}
    assert rec.entities() == per_step | sparse | static
    for entity in per_step:
        component = next(c.split(":", 1)[1] for c in rec.columns if c.startswith(entity + ":")
                         and not c.split(":")[1] in ("SeriesLines", "SeriesPoints", "Image"))
        assert sorted(rec.rows(entity, component)) == list(range(n)), entity


def test_the_robot_its_trail_rays_and_camera_are_where_the_log_puts_them(trap):
    log, rec = trap
    poses = np.array([r["pose"] for r in log])
    robot = rec.rows("/world/robot", "Points2D:positions")
    trail = rec.rows("/world/trail", "Points2D:positions")
    heading = rec.rows("/world/robot/heading", "Arrows2D:vectors")
    rays = rec.rows("/world/robot/ir", "LineStrips2D:strips")
    colours = rec.rows("/world/robot/ir", "LineStrips2D:colors")
    expected_rays = ir_rays(poses)
    for k, r in enumerate(log):
        assert np.array_equal(f32(robot[k]), f32([r["pose"][:2]])) and np.array_equal(f32(trail[k]), f32([r["pose"][:2]]))
        h = r["pose"][2]
        assert np.allclose(heading[k], [[BODY_RADIUS * math.cos(h), BODY_RADIUS * math.sin(h)]], atol=1e-6)
        assert np.allclose(rays[k], expected_rays[k], atol=1e-6)
        rgb = ir_colours(r["prox"])
        assert [c >> 8 for c in colours[k]] == [int(a) << 16 | int(g) << 8 | int(b) for a, g, b in rgb]
    odometry = rec.rows("/world/odometry/robot", "Points2D:positions")
    assert all(np.array_equal(f32(odometry[k]), f32([r["odometry_pose"][:2]])) for k, r in enumerate(log))
    x, y, h = log[0]["pose"]
    assert np.allclose(rec.static("/world/odometry", "Transform3D:translation"), [[x, y, 0.0]], atol=1e-6)


def test_sensors_wheels_and_supervisor_equal_the_log(trap):
    log, rec = trap
    ir = rec.rows("/sensors/ir", "Scalars:scalars")
    wheels = rec.rows("/robot/wheels", "Scalars:scalars")
    assert all(ir[k] == r["prox"] and wheels[k] == [r["left"], r["right"]] for k, r in enumerate(log))
    for key in ("doors", "collisions", "stalls"):
        got = rec.rows(f"/supervisor/{key}", "Scalars:scalars")
        assert all(got[k] == [r[key]] for k, r in enumerate(log)), key
    frames = rec.rows("/sensors/camera", "Image:buffer")
    assert {k: bytes(v[0]) for k, v in frames.items()} == {k: bytes.fromhex(r["camera"]) for k, r in enumerate(log)
                                                           if r["camera"]}
    assert rec.static("/sensors/camera", "Image:format")[0]["width"] == CAMERA_WIDTH
    blobs = rec.rows("/sensors/camera/blob", "Boxes2D:centers")
    for k, r in enumerate(log):
        if r["marker"] is None:
            assert blobs[k] == []
        else:
            a, b = blob_columns(r["marker"])
            assert np.allclose(blobs[k], [[(a + b) / 2, CAMERA_HEIGHT / 2]], atol=1e-6)


def test_the_network_equals_the_log(trap):
    log, rec = trap
    antigen = rec.rows("/network/antigen", "Scalars:scalars")
    antibody = rec.rows("/network/antibody", "Scalars:scalars")
    cycle = rec.rows("/network/cycle", "Scalars:scalars")
    reward = rec.rows("/network/reward", "Scalars:scalars")
    state = rec.rows("/network/state", "TextDocument:text")
    for k, r in enumerate(log):
        assert antigen[k] == [r["antigen"]] and cycle[k] == [r["cycle"]]
        assert antibody[k] == [r["chosen"][0] * ANTIBODIES_PER_ANTIGEN + r["chosen"][1]]
        (text,) = state[k]
        assert ANTIGEN_NAMES[r["antigen"]] in text and f"source robot {r['chosen'][1]}" in text
    assert reward == {k: [r["reward"]] for k, r in enumerate(log) if r["reward"] is not None}
    assert all(abs(v[0]) <= MAX_SCORE for v in reward.values())
    names = rec.static("/network/concentration", "SeriesLines:names")
    assert names == ["{}.{}".format(*divmod(i, ANTIBODIES_PER_ANTIGEN)) for i in range(len(names))] and len(names) == 40
    for what in ("concentration", "stimulation"):  # antibody i's series: its value while a candidate, else a gap
        got = rec.rows(f"/network/{what}", "Scalars:scalars")
        for k, r in enumerate(log):
            values = dict(zip(r["candidates"], r[what]))
            assert [values.get(i) for i in range(40)] == [None if math.isnan(v) else v for v in got[k]], (what, k)


def test_events_doors_and_their_times(trap):
    log, rec = trap
    events = rec.texts("/events")
    failures = {k: r["event"] for k, r in enumerate(log) if r.get("event")}
    assert {k for k, text in events.items() if any("network: failed" in t for t in text)} == set(failures)
    for key, word in (("collisions", "collision"), ("stalls", "stall"), ("doors", "door")):
        counted = [k for k in range(len(log)) if log[k][key] > (log[k - 1][key] if k else 0)]
        assert [k for k, text in events.items() if any(part.startswith(word + " ") for t in text for part in t.split("; "))] == counted, key
    world = load_world("trap")
    doors = rec.rows("/world/doors", "LineStrips2D:radii")
    open_radius = min(doors[0])
    assert doors[0] == [open_radius] * len(world.doors)  # all open at the first step
    shut: set[int] = set()
    for k in sorted(doors)[1:]:  # then a row each time one shuts: the robot through it and clear of the doorway
        now = {d for d, radius in enumerate(doors[k]) if radius > open_radius}
        (new,) = now - shut
        shut = now
        assert log[k]["doors"] >= len(shut) and world.beyond_door(new, *log[k]["pose"][:2])
    assert len(shut) == log[-1]["doors"] >= 1


def test_replay_makes_the_recording_the_run_made(runs, tmp_path):
    for out, rrd in runs.values():
        again = tmp_path / f"{out.name}-replayed.rrd"
        got = cli("replay", str(out), "--rerun", str(again), "--json")
        assert got.code == 0, got.err
        assert json.loads(got.out)["steps"] == len(steps(out))
        a, b = Recording(rrd), Recording(again)
        assert a.columns == b.columns and _plain(a.table.to_pylist()) == _plain(b.table.to_pylist())
        assert a.store.reader(index=None).to_arrow_table().equals(b.store.reader(index=None).to_arrow_table())
        ids = {rc.RrdReader(p).recordings()[0].recording_id for p in (rrd, again)}
        assert len(ids) == 1  # the same recording id: the header's


def _plain(value):
    """A table's rows with NaN (a gap in a series) as None, so that equal tables compare equal."""
    if isinstance(value, float) and math.isnan(value):
        return None
    if isinstance(value, list):
        return [_plain(v) for v in value]
    if isinstance(value, dict):
        return {k: _plain(v) for k, v in value.items()}
    return value


def test_world2s_dummy_is_on_the_map(runs):
    out, rrd = runs["world2"]
    log, rec = steps(out), Recording(rrd)
    dummies = rec.rows("/world/dummies", "Points2D:positions")
    assert all(np.array_equal(f32(dummies[k]), f32([d[:2] for d in r["dummies"]])) for k, r in enumerate(log))


def test_bad_targets_are_one_line_before_any_work(tmp_path, monkeypatch):
    monkeypatch.chdir(tmp_path)
    for bad, says in (("view.txt", "expected spawn, serve or a FILE.rrd"), ("nowhere/x.rrd", "no folder nowhere"),
                      (".", "expected spawn")):
        got = cli("run", "--rerun", bad, "--out", "r")
        assert got.failed_in_one_line() and says in got.err, got.err
        assert not (tmp_path / "r").exists()
    got = cli("replay", str(tmp_path), "--rerun", "x.txt")
    assert got.failed_in_one_line()


def test_without_the_sdk_rerun_names_what_to_install_and_nothing_else_changes(tmp_path, monkeypatch):
    monkeypatch.chdir(tmp_path)
    monkeypatch.setitem(sys.modules, "rerun", None)  # an import of it fails, as where the extra is not installed
    for command in (["run", "--out", "r"], ["replay", str(tmp_path)], ["evolve", "--out", "g"]):
        got = cli(*command, "--rerun", "x.rrd")
        assert got.refused_in_one_line() and "pip install 'seedtool[view]'" in got.err, got.err
    assert not any(tmp_path.iterdir())
    got = cli("run", "--out", "r", "--max-time", "2", "--engine", "compiled", "--json")
    assert got.code == 0 and json.loads(got.out)["steps"] == 11


def test_a_served_web_viewer_reports_no_usage_and_leaves_the_users_config_alone(tmp_path, monkeypatch):
    from seedtool import view

    monkeypatch.setenv("XDG_CACHE_HOME", str(tmp_path / "cache"))
    monkeypatch.setenv("XDG_CONFIG_HOME", str(tmp_path / "user-config"))
    monkeypatch.setenv("XDG_DATA_HOME", str(tmp_path / "user-data"))
    monkeypatch.setenv("FORCE_RERUN_ANALYTICS", "1")  # would turn reporting on; seedtool's viewers drop it
    viewer = view.Viewer("serve")
    try:
        page = urllib.request.urlopen(viewer.web.split("?")[0], timeout=10).read().decode()
    finally:
        viewer.stop()
    assert viewer.process.poll() is not None
    assert '<meta name="rerun-analytics" content="off"' in page
    config = json.loads((tmp_path / "cache" / "seedtool" / "rerun-config" / "rerun" / "analytics.json").read_text())
    assert config["analytics_enabled"] is False
    assert not (tmp_path / "user-config").exists() and not (tmp_path / "user-data").exists()


def test_a_served_robot_records_what_the_host_sensed_and_sent(tmp_path):
    """`seedtool serve --rerun FILE.rrd` of a sim on loopback, driven by `seedtool run --robot zenoh:NAME`:
    one row per host step, with the host's own readings, antigens, wheels and poses."""
    from test_zenoh_cli import serving
    from spawned import seedtool

    rrd = tmp_path / "served.rrd"
    served, endpoint, _ = serving("serve", "--robot", "sim:world1", "--name", "viewed", "--seed", "5",
                                  "--rerun", str(rrd))
    config = tmp_path / "host.json5"
    config.write_text(json.dumps({"mode": "client", "connect": {"endpoints": [endpoint]},
                                  "scouting": {"multicast": {"enabled": False}}}))
    with served:
        with seedtool("run", "--robot", "zenoh:viewed", "--max-time", "20", "--json", "--out", str(tmp_path / "host"),
                      env={**os.environ, "ZENOH_CONFIG": str(config)}) as host:
            assert host.wait(120) == 0, host.err
        served.send_signal(signal.SIGTERM)
        assert served.wait(30) == 0, served.err
    log, rec = steps(tmp_path / "host"), Recording(rrd)
    antigen = rec.rows("/network/antigen", "Scalars:scalars")
    ir = rec.rows("/sensors/ir", "Scalars:scalars")
    wheels = rec.rows("/robot/wheels", "Scalars:scalars")
    robot = rec.rows("/world/robot", "Points2D:positions")
    assert sorted(antigen) == list(range(len(log)))
    for k, r in enumerate(log):
        assert antigen[k] == [r["antigen"]] and ir[k] == r["prox"] and wheels[k] == [r["left"], r["right"]]
        assert np.array_equal(f32(robot[k]), f32([r["pose"][:2]]))
    frames = rec.rows("/sensors/camera", "Image:buffer")
    assert {k: bytes(v[0]) for k, v in frames.items()} == {k: bytes.fromhex(r["camera"]) for k, r in enumerate(log)
                                                           if r["camera"]}
    assert "/network/state" in rec.entities() and "/network/concentration" not in rec.entities()  # the host's


def test_evolve_shows_each_generation_and_the_best_robots_own_episode(tmp_path):
    from ga import checkpoint, rundir
    from seedtool.view import types_per_antigen
    from tiny_worlds import reachable

    world = tmp_path / "open.toml"
    world.write_text(reachable())
    rrd = tmp_path / "ga.rrd"
    got = cli("evolve", "--world", str(world), "--scheme", "single-5", "--generations", "2", "--seed", "3",
              "--reeval", "0", "--engine", "compiled", "--workers", "1", "--out", str(tmp_path / "ga"), "-q",
              "--rerun", str(rrd))
    assert got.code == 0, got.err
    history = [json.loads(line) for line in (tmp_path / "ga" / "events.jsonl").read_text().splitlines()]
    store = rc.RrdReader(rrd).stream().collect()
    rows = store.reader(index="generation").to_arrow_table().to_pylist()
    assert [r["generation"] for r in rows] == [h["generation"] for h in history]
    for r, h in zip(rows, history):
        assert r["/ga/means:Scalars:scalars"] == [h["t_n"], h["c_n"], h["f_n"]]
    config = rundir.config_of(rundir.read_manifest(tmp_path / "ga"))
    gen, _, _ = checkpoint.load_checkpoint(tmp_path / "ga", config)
    last = rows[-1]
    assert last["/ga/robots/t:BarChart:values"][0]["buffer"] == pytest.approx(gen.t[0])
    assert last["/ga/robots/mu:BarChart:values"][0]["buffer"] == pytest.approx(list(gen.mu(0)))
    assert last["/ga/types:Tensor:data"][0]["buffer"] == types_per_antigen(gen.genomes[0]).ravel().tolist()
    p, i = gen.ranked()[0]
    (text,) = last["/ga/state:TextDocument:text"]
    assert f"t_i {gen.t[p][i]:.1f}" in text and f"re-run here: {gen.t[p][i]:.1f} s" in text  # the GA's own episode
    (path,) = last["/world/best:LineStrips2D:strips"]
    assert np.allclose(path[0], load_world(str(world)).start[:2], atol=1e-6)


def test_a_run_without_a_world_shows_the_robots_own_odometry(runs, tmp_path):
    """A real robot's run (no world in its header, no pose in its steps): no map, the dead-reckoned trail
    from the origin instead, and the blueprint shows it."""
    out, _ = runs["world2"]
    real = tmp_path / "real"
    real.mkdir()
    header = json.loads((out / "run.json").read_text()) | {"world": None, "robot": "serial:/dev/pts/9"}
    (real / "run.json").write_text(json.dumps(header))
    drop = ("pose", "dummies", "doors", "collisions", "stalls", "stalled_s")
    log = [{k: v for k, v in r.items() if k not in drop} for r in steps(out)]
    (real / "steps.jsonl").write_text("".join(json.dumps(r) + "\n" for r in log))
    rrd = tmp_path / "real.rrd"
    got = cli("replay", str(real), "--rerun", str(rrd))
    assert got.code == 0, got.err
    rec = Recording(rrd)
    assert not any(e.startswith(("/world/map", "/world/robot", "/world/trail", "/supervisor")) for e in rec.entities())
    trail = rec.rows("/world/odometry/trail", "Points2D:positions")
    assert all(np.array_equal(f32(trail[k]), f32([r["odometry_pose"][:2]])) for k, r in enumerate(log))
    assert np.allclose(rec.static("/world/odometry", "Transform3D:translation"), [[0.0, 0.0, 0.0]])
    assert "- /world/odometry/**" not in _queries(rrd) and "+ /world/**" in _queries(rrd)  # odometry: its view
    assert "- /world/odometry/**" in _queries(runs["world2"][1])  # with a supervisor pose the map leaves it out


def _queries(rrd: Path) -> list[str]:
    """Every view's contents in the recording's shipped blueprint."""
    reader = rc.RrdReader(rrd)
    table = reader.stream(store=reader.blueprints()[0]).collect().reader(index="blueprint").to_arrow_table()
    return [q for c in table.column_names if c.endswith("ViewContents:query")
            for row in table.column(c).to_pylist() if row for q in row]


def test_spawn_without_a_display_drops_the_view_with_one_line_and_the_run_goes_on(tmp_path, monkeypatch):
    monkeypatch.delenv("DISPLAY", raising=False)
    monkeypatch.delenv("WAYLAND_DISPLAY", raising=False)
    monkeypatch.setattr(sys, "platform", "linux")
    got = cli("run", "--out", str(tmp_path / "r"), "--max-time", "2", "--engine", "compiled", "--json",
              "--rerun", "spawn")
    assert got.code == 0 and json.loads(got.out)["steps"] == 11 and json.loads(got.out)["rerun"] is None
    notes = [line for line in got.err.splitlines() if "Rerun" in line]
    assert notes == ["seedtool run: no Rerun view (--rerun spawn: no display here (neither DISPLAY nor WAYLAND_DISPLAY "
                     "is set); use --rerun serve or --rerun FILE.rrd)"], got.err
