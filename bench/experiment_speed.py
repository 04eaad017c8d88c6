"""Benchmark: how long `seedtool experiment ga --world world1 --repeats 10` (the default six scenarios,
240 hand runs and the re-evaluation of every run) would take on this machine. Prints one JSON object.

    python bench/experiment_speed.py --from runs/experiment-ga     # extrapolate from finished GA runs
    python bench/experiment_speed.py [--generations 2]              # run one capped run per scenario first

Model: whole GA runs go side by side on `workers` cores, one evaluation worker each (as the experiment
runs them). A run costs generations x robots x s, with s the wall seconds per robot evaluation measured
on the runs at hand; the generations of a full run are the mean of the finished runs' (per scenario
where there are some, else over all), or, with no finished run, the GA's upper bound of 32
(Table 3, criterion 2). Hand-designed episodes are timed in-process. The machine's load average is
printed with the figure: other processes on the cores slow every unit alike.

With --from, the simulated seconds of everything the out dir holds (GA evaluations, hand episodes,
re-evaluation episodes) are summed too, and divided by the speed timed here (and by --speed, a speed
factor per core measured when the machine was idle, if given): the wall time the same experiment
needs on `workers` cores running at that speed, whatever load the stored runs shared their cores with.
"""

from __future__ import annotations

import argparse
import json
import os
import tempfile
import time
from pathlib import Path

TARGET_S = 3600.0  # issue 7: "should finish in under an hour on this 2-core machine"


def upper_generations() -> int:
    from ga.population import max_generations

    return max_generations(None)  # Table 3's criterion 2 bounds a run (docs/ga.md)


def robots(scheme: str) -> int:
    from ga.population import parse_scheme

    s = parse_scheme(scheme)
    return s.populations * s.size


def ga_runs(out: Path, world: str) -> list[dict]:
    from experiments.runner import Store

    return [dict(r, scheme=k.split("/")[2]) for k, r in Store(out).scan(f"ga/{world}").items()]


def hand_seconds(world: str, n: int) -> tuple[float, float]:
    """(wall seconds per hand episode, simulated seconds per wall second) on one core, timed here."""
    import numpy as np

    from ais_runtime.hand import HandController
    from seeds.loop import run
    from sim.robot import SimRobot

    robot = SimRobot(world, seed=0)
    began = time.perf_counter()
    sim_s = 0.0
    for k in range(n):
        robot.reset(k)
        sim_s += run(robot, HandController(np.random.default_rng(k))).time_s
    robot.close()
    wall = time.perf_counter() - began
    return wall / n, sim_s / wall


def stored_sim_s(out: Path, world: str) -> dict:
    """Simulated seconds of the GA runs, hand episodes and re-evaluation episodes stored in out."""
    from experiments.runner import Store

    store = Store(out)
    return {"ga": round(sum(r["sim_s"] for r in store.scan(f"ga/{world}").values())),
            "hand": round(sum(r["time_s"] for r in store.scan(f"hand/{world}").values())),
            "reeval": round(sum(e["time_s"] for r in store.scan(f"reeval/{world}").values() for e in r["episodes"]))}


def main() -> None:
    from experiments import paper

    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--from", dest="source", type=Path, help="a GA experiment's out dir with finished runs")
    parser.add_argument("--world", default="world1")
    parser.add_argument("--repeats", type=int, default=paper.REPEATS)
    parser.add_argument("--hand-runs", type=int, default=paper.HAND_RUNS)
    parser.add_argument("--workers", type=int, default=os.cpu_count())
    parser.add_argument("--generations", type=int, default=2, help="cap of the measuring runs (without --from)")
    parser.add_argument("--hand-sample", type=int, default=10, help="hand episodes timed")
    parser.add_argument("--speed", type=float, help="a per-core speed factor to convert simulated seconds at")
    opts = parser.parse_args()
    load = os.getloadavg()
    measured_at = "from"
    if opts.source is None:
        from experiments.ga import units
        from experiments.runner import Store, run_units

        tmp = Path(tempfile.mkdtemp(prefix="seedtool-bench-"))
        store = Store(tmp)
        run_units(units(opts.world, list(paper.SCENARIOS), 1, 0, 0, tmp, opts.generations), store,
                  workers=opts.workers)
        source, measured_at = tmp, f"one run per scenario capped at {opts.generations} generations"
    else:
        source = opts.source
    runs = ga_runs(source, opts.world)
    if not runs:
        raise SystemExit(f"{source}: no GA runs of {opts.world}")
    per_eval = sum(r["tau"] for r in runs) / sum(r["generations"] * robots(r["scheme"]) for r in runs)
    finished = [r for r in runs if r["criterion"] is not None]
    gens = {}
    for s in paper.SCENARIOS:
        mine = [r["generations"] for r in finished if r["scheme"] == s]
        pool = mine or [r["generations"] for r in finished]
        gens[s] = sum(pool) / len(pool) if pool else upper_generations()
    ga_s = sum(opts.repeats * gens[s] * robots(s) * per_eval for s in paper.SCENARIOS)
    hand, speed = hand_seconds(opts.world, opts.hand_sample)
    # The same figure from simulated seconds at the speed timed just now: independent of the load the
    # GA runs happened to share their cores with.
    sim_per_eval = sum(r["sim_s"] for r in runs) / sum(r["generations"] * robots(r["scheme"]) for r in runs)
    by_sim = (sum(opts.repeats * gens[s] * robots(s) * sim_per_eval / speed for s in paper.SCENARIOS)
              + opts.hand_runs * hand) / opts.workers
    total = (ga_s + opts.hand_runs * hand) / opts.workers
    upper = (sum(opts.repeats * upper_generations() * robots(s) * per_eval for s in paper.SCENARIOS)
             + opts.hand_runs * hand) / opts.workers
    stored = stored_sim_s(source, opts.world) if opts.source is not None else None
    at = {"speed_now": speed} | ({"speed_given": opts.speed} if opts.speed else {})
    by_stored = {k: round(sum(stored.values()) / (v * opts.workers)) for k, v in at.items()} if stored else None
    print(json.dumps({
        "stored_sim_s": stored, "wall_s_of_stored_sim_s": by_stored,
        "world": opts.world, "repeats": opts.repeats, "hand_runs": opts.hand_runs, "workers": opts.workers,
        "measured": measured_at if opts.source is None else f"{len(runs)} runs in {source}",
        "finished_runs": len(finished), "s_per_robot_evaluation": round(per_eval, 3),
        "generations_per_run": {s: round(g, 1) for s, g in gens.items()},
        "s_per_hand_episode": round(hand, 3), "sim_speed_per_core_now": round(speed),
        "sim_s_per_robot_evaluation": round(sim_per_eval, 1), "estimate_from_sim_s_at_speed_now_s": round(by_sim),
        "estimate_s": round(total), "estimate_h": round(total / 3600, 2),
        "upper_bound_s": round(upper), "target_s": TARGET_S, "meets_target": total < TARGET_S,
        "load_average_at_start": [round(x, 2) for x in load], "cpus": os.cpu_count(),
    }))


if __name__ == "__main__":
    main()
