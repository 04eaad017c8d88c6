"""Benchmark: the simulation engines against each other (docs/sim.md, *Engines*).

    python bench/engines.py queries [--poses N] [--worlds w1,w2,...] [--seed S] > queries.json
        every IR and camera ray and every contact push-out of the compiled engine against pybullet's
        on N random poses per world (poses where the robot's body is clear of every solid for the
        rays, poses where it penetrates one for the push-outs); worst and typical errors as JSON.
    python bench/engines.py outcomes --engines a,b[,c] --seeds FIRST-LAST[,WORLD=FIRST-LAST...] --out DIR
        the hand-designed controller and the network on the world's reference seeds, one episode per
        seed, world and engine (a resumable experiment store in DIR; a WORLD= range replaces the common one
        for that world; --workers N side by side); every episode's outcome into
        DIR/episodes.csv and the comparisons of every other engine against the first into
        DIR/tests.csv and DIR/tests.md: completion (Fisher, paired McNemar), time, collisions and
        doors (Mann-Whitney, Kolmogorov-Smirnov, paired Wilcoxon), p-values with Holm's correction
        over each comparison's table, and 99 % paired-bootstrap intervals of the differences.
    python bench/engines.py rooms --engines a,b --seeds FIRST-LAST [--world W] [--controller C]
        where an outcome difference arises: per engine, the median time of each room (entering it to
        leaving it) over the episodes that completed on every engine, and the mean steps with an
        obstacle antigen within WALL_END_M of a wall's end or elsewhere, per room.
"""

from __future__ import annotations

import argparse
import json
import math
import sys
from pathlib import Path

import numpy as np

WORLDS = ("world1", "world2", "world3", "trap")  # every shipped world (sim/worlds)
OUTCOME_WORLDS = ("world1", "world2")  # the worlds with reference seeds
CONTROLLERS = ("hand", "network")
OUTCOMES = ("completed", "time_s", "collisions", "doors")
ALPHA = 0.01  # the comparisons' level: a difference at 99 %
WALL_END_M = 0.12  # "at a wall's end": the robot's centre this close to an end of a wall segment (door frames)
BOOTSTRAP = 10_000  # resamples of the paired bootstrap


# --- queries ------------------------------------------------------------------------------------


def _random_pose(rng, bounds):
    x0, y0, x1, y1 = bounds
    return rng.uniform(x0, x1), rng.uniform(y0, y1), rng.uniform(-math.pi, math.pi)


def queries(world_name: str, poses: int, seed: int) -> dict:
    """The compiled engine's rays and push-outs against pybullet's at random poses of one world."""
    from sim import kernels as K
    from sim.bullet import PybulletScene
    from sim.compiled import CompiledScene
    from sim.world import load_world

    world = load_world(world_name)
    n = 1 + len(world.dummies)
    comp, bull = CompiledScene(world, n), PybulletScene(world, n)
    rng = np.random.default_rng(seed)
    ir_seg, cam_seg = np.empty((8, 4)), np.empty((15, 4))
    bufs = {e: (np.empty(15), np.empty(15, np.int64)) for e in ("c", "p")}
    ir_err, cam_err, ir_look_diff, cam_look_diff, ir_hits, cam_rays = [], [], 0, 0, 0, 0
    same_object = {"ir": [], "camera": []}  # errors of the rays that hit the same object (or nothing) in both
    worst_ir = worst_cam = None
    clear = 0
    while clear < poses:
        closed = rng.random() < 0.5  # half the poses with every door closed
        for s in (comp, bull):
            s.reset([world.start] + [d.start for d in world.dummies])
            if closed:
                for k in range(len(world.doors)):
                    s.close_door(k)
        placed = []
        for k in range(n):
            pose = _random_pose(rng, world.bounds)
            comp.place(k, *pose)
            bull.place(k, *pose)
            placed.append(pose)
        if any(K.deepest(comp.shapes, comp.poses, k, *placed[k][:2])[0] < 0.0 for k in range(n)):
            continue  # a body inside a solid or another robot: not a pose a robot can be in
        bull.refresh()
        clear += 1
        x, y, h = placed[0]
        for segs, z, markers, make, errs in ((ir_seg, K.IR_HEIGHT, False, K.ir_segments, ir_err),
                                             (cam_seg, K.CAMERA_Z, True, K.camera_segments, cam_err)):
            make(x, y, h, segs)
            rays = len(segs)
            (fc, lc), (fp, lp) = bufs["c"], bufs["p"]
            comp.cast(0, z, segs, markers, fc[:rays], lc[:rays])
            bull.cast(0, z, segs, markers, fp[:rays], lp[:rays])
            length = np.hypot(segs[:, 2], segs[:, 3])
            dc, dp = np.minimum(fc[:rays], 1.0) * length, np.minimum(fp[:rays], 1.0) * length
            err = np.abs(dc - dp)
            errs.extend(err.tolist())
            same_object["camera" if markers else "ir"].extend(err[lc[:rays] == lp[:rays]].tolist())
            k = int(err.argmax())
            if markers:
                cam_rays += rays
                cam_look_diff += int((lc[:rays] != lp[:rays]).sum())
                if worst_cam is None or err[k] > worst_cam["error_m"]:
                    worst_cam = {"error_m": float(err[k]), "pose": placed[0], "doors_closed": closed,
                                 "column": k, "compiled_m": float(dc[k]), "pybullet_m": float(dp[k]),
                                 "looks": [int(lc[k]), int(lp[k])]}
            else:
                ir_hits += int(((fc[:rays] <= 1.0) | (fp[:rays] <= 1.0)).sum())
                ir_look_diff += int((lc[:rays] != lp[:rays]).sum())
                if worst_ir is None or err[k] > worst_ir["error_m"]:
                    worst_ir = {"error_m": float(err[k]), "pose": placed[0], "doors_closed": closed,
                                "sensor": k, "compiled_m": float(dc[k]), "pybullet_m": float(dp[k]),
                                "looks": [int(lc[k]), int(lp[k])]}
    push = _push_outs(world, comp, bull, rng, poses)
    ir_err, cam_err = np.array(ir_err), np.array(cam_err)
    ir_hit_err = ir_err[ir_err > 0]
    return {
        "world": world_name, "poses": poses, "seed": seed,
        "ir": {"rays": int(ir_err.size), "rays_hitting": ir_hits, "worst_m": float(ir_err.max()),
               "p99_m": float(np.percentile(ir_err, 99)), "p999_m": float(np.percentile(ir_err, 99.9)),
               "over_0.1mm": int((ir_err > 1e-4).sum()), "over_1mm": int((ir_err > 1e-3).sum()),
               "median_m_of_differing": float(np.median(ir_hit_err)) if ir_hit_err.size else 0.0,
               "object_differs": ir_look_diff, "worst_m_same_object": max(same_object["ir"]), "worst": worst_ir},
        "camera": {"rays": int(cam_err.size), "worst_m": float(cam_err.max()),
                   "p99_m": float(np.percentile(cam_err, 99)), "p999_m": float(np.percentile(cam_err, 99.9)),
                   "over_1mm": int((cam_err > 1e-3).sum()), "object_differs": cam_look_diff,
                   "worst_m_same_object": max(same_object["camera"]), "worst": worst_cam},
        "push_out": push,
    }


def _push_outs(world, comp, bull, rng, poses: int) -> dict:
    """One push-out (the kinematic step's resolution, no motion) of a robot placed overlapping a solid."""
    from sim import kernels as K
    from sim.epuck import BODY_RADIUS

    errors, moved, worst, depths = [], [], None, []
    done = 0
    while done < poses:
        for s in (comp, bull):
            s.reset([world.start] + [d.start for d in world.dummies])
        x, y, h = _random_pose(rng, world.bounds)
        depth = K.deepest(comp.shapes, comp.poses, 0, x, y)[0]
        if not -BODY_RADIUS / 2 < depth < 0.0:  # penetrating, by up to half the body (a substep is 12 mm)
            continue
        far = (1e3, 1e3, 0.0)
        for k in range(1, len(comp.poses)):  # dummies out of the way
            comp.place(k, *far)
            bull.place(k, *far)
        comp.place(0, x, y, h)
        bull.place(0, x, y, h)
        cx, cy, _, _ = K.move(comp.shapes, comp.poses, 0, x, y, h, 0.0, 0.0, 0.001)
        px, py, _ = bull._resolve(0, x, y, h)
        err = math.hypot(cx - px, cy - py)
        errors.append(err)
        moved.append(math.hypot(cx - x, cy - y))
        depths.append(-depth)
        done += 1
        if worst is None or err > worst["error_m"]:
            worst = {"error_m": err, "pose": (x, y, h), "depth_m": -depth, "compiled": (cx, cy), "pybullet": (px, py)}
    errors = np.array(errors)
    return {"poses": poses, "mean_depth_m": float(np.mean(depths)), "mean_push_m": float(np.mean(moved)),
            "worst_m": float(errors.max()), "p99_m": float(np.percentile(errors, 99)),
            "median_m": float(np.median(errors)), "over_1mm": int((errors > 1e-3).sum()), "worst": worst}


# --- outcomes -----------------------------------------------------------------------------------


def outcome_units(engines: list[str], seeds: dict[str, range]):
    """The episodes of every world of seeds (a world's episode seeds), controller and engine."""
    from ais_runtime.controllers import AIS, HAND, reference_seeds
    from experiments.episodes import episode_spec
    from experiments.units import Unit

    found = []
    for world, world_seeds in seeds.items():
        text = reference_seeds(world).read_text()
        for controller in CONTROLLERS:
            kind, seeds_text = (HAND, None) if controller == "hand" else (AIS, text)
            for engine in engines:
                for s in world_seeds:
                    found.append(Unit(f"engines/{world}/{controller}/{engine}/e{s}",
                                      episode_spec(world, kind, s, seeds=seeds_text, engine=engine),
                                      cost=10.0 if engine == "dynamic" else 1.0))
    return found


def _p_or_one(fn, *args) -> float:
    try:
        p = float(fn(*args).pvalue)
    except ValueError:  # every difference zero, or every value equal: no evidence of a difference
        return 1.0
    return 1.0 if math.isnan(p) else p


def tests(a: dict[str, np.ndarray], b: dict[str, np.ndarray], rng: np.random.Generator) -> list[dict]:
    """Every test of b against a (the same seeds in the same order): one row per outcome and test."""
    from scipy import stats

    rows = []
    ka, kb = a["completed"], b["completed"]
    n = len(ka)
    discordant = int((ka & ~kb).sum()), int((~ka & kb).sum())
    fisher = stats.fisher_exact([[int(ka.sum()), n - int(ka.sum())], [int(kb.sum()), n - int(kb.sum())]]).pvalue
    mcnemar = stats.binomtest(min(discordant), sum(discordant), 0.5).pvalue if sum(discordant) else 1.0
    rows += [{"outcome": "completed", "test": "Fisher", "p": float(fisher)},
             {"outcome": "completed", "test": "McNemar (paired)", "p": float(mcnemar)}]
    for outcome in OUTCOMES[1:]:
        x, y = a[outcome].astype(float), b[outcome].astype(float)
        same = np.ptp(np.concatenate([x, y])) == 0
        rows += [{"outcome": outcome, "test": "Mann-Whitney", "p": 1.0 if same else _p_or_one(
                     stats.mannwhitneyu, x, y, True, "two-sided")},
                 {"outcome": outcome, "test": "Kolmogorov-Smirnov", "p": _p_or_one(stats.ks_2samp, x, y)},
                 {"outcome": outcome, "test": "Wilcoxon (paired)",
                  "p": 1.0 if not (x - y).any() else _p_or_one(stats.wilcoxon, x, y)}]
    index = rng.integers(0, n, size=(BOOTSTRAP, n))
    for row in rows:
        x, y = a[row["outcome"]].astype(float), b[row["outcome"]].astype(float)
        diff = (y - x)[index].mean(axis=1)
        row["difference"] = float(y.mean() - x.mean())
        row["ci99"] = [float(np.percentile(diff, 0.5)), float(np.percentile(diff, 99.5))]
    return rows


def holm(ps: list[float]) -> list[float]:
    """Holm's step-down adjusted p-values, in the given order."""
    order = sorted(range(len(ps)), key=ps.__getitem__)
    adjusted, running = [0.0] * len(ps), 0.0
    for rank, i in enumerate(order):
        running = max(running, min(1.0, (len(ps) - rank) * ps[i]))
        adjusted[i] = running
    return adjusted


def outcomes(engines: list[str], seeds: dict[str, range], out: Path, workers: int) -> dict:
    from experiments.report import csv_text, markdown_table
    from experiments.runner import Store, run_units
    from seeds.files import write_atomic

    units = outcome_units(engines, seeds)
    store = Store(out)

    def progress(unit, result, done, total):
        print(f"[{done}/{total}] {unit.key}: {'completed' if result['completed'] else 'FAILED'} "
              f"{result['time_s']:.0f}s", file=sys.stderr, flush=True)

    results = run_units(units, store, workers=workers, progress=progress)
    episodes = []
    for u in units:
        _, world, controller, engine, e = u.key.split("/")
        r = results[u.key]
        episodes.append([world, controller, engine, int(e[1:]), int(r["completed"]), r["time_s"], r["collisions"],
                         r["doors"], r.get("digest")])
    write_atomic(out / "episodes.csv", csv_text(["world", "controller", "engine", "seed", *OUTCOMES, "digest"], episodes))
    rng = np.random.default_rng(0)
    table = []
    for world, world_seeds in seeds.items():
        for controller in CONTROLLERS:
            arrays = {}
            for engine in engines:
                rows = [r for r in episodes if r[:3] == [world, controller, engine]]
                arrays[engine] = {o: np.array([r[4 + i] for r in rows], dtype=bool if o == "completed" else float)
                                  for i, o in enumerate(OUTCOMES)}
                arrays[engine]["digest"] = [r[8] for r in rows]
            base = engines[0]
            for engine in engines[1:]:
                a, b = arrays[base], arrays[engine]
                same = int(sum(all(a[o][i] == b[o][i] for o in OUTCOMES) for i in range(len(world_seeds))))
                for row in tests(a, b, rng):
                    table.append({"world": world, "controller": controller, "a": base, "b": engine,
                                  "mean_a": float(a[row["outcome"]].mean()), "mean_b": float(b[row["outcome"]].mean()),
                                  "identical_episodes": same, **row})
    for engine in engines[1:]:  # Holm over each comparison's table
        rows = [r for r in table if r["b"] == engine]
        for row, adjusted in zip(rows, holm([r["p"] for r in rows])):
            row["p_holm"] = adjusted
    headers = ["world", "controller", "a", "b", "outcome", "test", "mean_a", "mean_b", "difference", "ci99_lo",
               "ci99_hi", "p", "p_holm", "identical_episodes"]
    flat = [[r["world"], r["controller"], r["a"], r["b"], r["outcome"], r["test"], r["mean_a"], r["mean_b"],
             r["difference"], r["ci99"][0], r["ci99"][1], r["p"], r["p_holm"], r["identical_episodes"]] for r in table]
    write_atomic(out / "tests.csv", csv_text(headers, flat))
    md = [[r[0], r[1], f"{r[2]} / {r[3]}", r[4], r[5], f"{r[6]:.3g} / {r[7]:.3g}", f"{r[8]:+.3g} [{r[9]:+.3g}, {r[10]:+.3g}]",
           ("**" if r[11] < ALPHA else "") + f"{r[11]:.3g}" + ("**" if r[11] < ALPHA else ""), f"{r[12]:.3g}", r[13]]
          for r in flat]
    write_atomic(out / "tests.md", markdown_table(["world", "controller", "engines", "outcome", "test", "means",
                                                   "difference [99 % CI]", "p", "p (Holm)", "identical episodes"], md))
    differs = [r for r in table if r["p"] < ALPHA]
    return {"engines": engines, "seeds": {w: [r.start, r.stop - 1] for w, r in seeds.items()}, "episodes": len(episodes),
            "tests": len(table), "differ_at_99": len(differs),
            "differing": [{k: r[k] for k in ("world", "controller", "b", "outcome", "test", "p")} for r in differs]}


def rooms(engines: list[str], seeds: range, world: str, controller: str) -> dict:
    from ais_runtime.controllers import AIS, HAND, reference_seeds
    from experiments.episodes import controller_of, episode_spec
    from seeds.loop import run
    from sim.robot import SimRobot

    text = reference_seeds(world).read_text() if controller == "network" else None
    per: dict[tuple[str, int], dict] = {}
    for engine in engines:
        robot = SimRobot(world, engine=engine)
        ends = [p for w in robot.world.walls for p in (w.seg.a, w.seg.b)]
        n_rooms = len(robot.world.rooms)
        for s in seeds:
            spec = episode_spec(world, HAND if controller == "hand" else AIS, s, seeds=text, engine=engine)
            ctl = controller_of(spec, np.random.default_rng(s))
            robot.reset(s)
            rec = {"entered": [0.0], "at_end": [0] * n_rooms, "elsewhere": [0] * n_rooms}

            def step(t, sensed, speeds, rec=rec, robot=robot):
                room = robot.supervisor.room
                if room >= len(rec["entered"]):
                    rec["entered"].append(t)
                if sensed.antigen.is_obstacle:
                    x, y, _ = robot.pose
                    near = min(math.hypot(x - a, y - b) for a, b in ends) < WALL_END_M
                    rec["at_end" if near else "elsewhere"][room] += 1

            status = run(robot, ctl, on_step=step)
            rec["completed"], rec["time_s"] = status.completed, status.time_s
            per[engine, s] = rec
        robot.close()
    both = [s for s in seeds if all(per[e, s]["completed"] for e in engines)]
    out = {"world": world, "controller": controller, "seeds": [seeds.start, seeds.stop - 1],
           "completed_on_every_engine": len(both), "wall_end_m": WALL_END_M, "engines": {}}
    for e in engines:
        recs = [per[e, s] for s in both]
        spans = [[(r["entered"][k + 1] if k + 1 < len(r["entered"]) else r["time_s"]) - r["entered"][k] for r in recs]
                 for k in range(len(recs[0]["entered"]))] if recs else []
        out["engines"][e] = {
            "median_room_s": [round(float(np.median(x)), 3) for x in spans],
            "mean_obstacle_steps_at_wall_ends": [round(float(np.mean([r["at_end"][k] for r in recs])), 2)
                                                  for k in range(len(spans))],
            "mean_obstacle_steps_elsewhere": [round(float(np.mean([r["elsewhere"][k] for r in recs])), 2)
                                              for k in range(len(spans))]}
    return out


def _seed_range(text: str) -> range:
    first, _, last = text.partition("-")
    return range(int(first), int(last or first) + 1)


def _world_seeds(text: str, worlds: list[str]) -> dict[str, range]:
    """FIRST-LAST for every world, then any WORLD=FIRST-LAST for one of them."""
    common, *own = text.split(",")
    found = {w: _seed_range(common) for w in worlds}
    for item in own:
        world, _, span = item.partition("=")
        if world not in found:
            raise SystemExit(f"engines.py: --seeds names {world!r}, not one of --worlds ({', '.join(worlds)})")
        found[world] = _seed_range(span)
    return found


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    sub = ap.add_subparsers(dest="what", required=True)
    q = sub.add_parser("queries")
    q.add_argument("--poses", type=int, default=100_000)
    q.add_argument("--worlds", default=",".join(WORLDS))
    q.add_argument("--seed", type=int, default=0)
    o = sub.add_parser("outcomes")
    o.add_argument("--engines", required=True)
    o.add_argument("--seeds", required=True, help="FIRST-LAST episode seeds, then any WORLD=FIRST-LAST")
    o.add_argument("--out", type=Path, required=True)
    o.add_argument("--workers", type=int, default=1)
    o.add_argument("--worlds", default=",".join(OUTCOME_WORLDS), help="a subset of the worlds (a partial store)")
    r = sub.add_parser("rooms")
    r.add_argument("--engines", required=True)
    r.add_argument("--seeds", required=True, help="FIRST-LAST episode seeds")
    r.add_argument("--world", default="world1")
    r.add_argument("--controller", default="network", choices=CONTROLLERS)
    args = ap.parse_args()
    if args.what == "queries":
        print(json.dumps([queries(w, args.poses, args.seed) for w in args.worlds.split(",")], indent=1))
    elif args.what == "rooms":
        print(json.dumps(rooms(args.engines.split(","), _seed_range(args.seeds), args.world, args.controller), indent=1))
    else:
        seeds = _world_seeds(args.seeds, args.worlds.split(","))
        print(json.dumps(outcomes(args.engines.split(","), seeds, args.out, args.workers), indent=1))


if __name__ == "__main__":
    main()
