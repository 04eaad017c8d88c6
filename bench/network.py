"""Benchmark: one step of the idiotypic network (Table 4 score + learn + decide + wheel speeds), sim excluded.

The antigen sequences are real: the Sensed values of a World 1 run of the hand-designed controller in the
simulator (it finds the markers, so every kind of antigen occurs) are recorded first, untimed, then
replayed through a fresh network, each call timed on its own.
Prints one JSON object.  Usage: python bench/network.py [--steps N] [--world world1] [--seed 0]
"""

from __future__ import annotations

import argparse
import json
import platform
import time

import numpy as np

from ais_runtime.controllers import VARIANTS, make_network
from seeds.loop import run
from seeds.seedfile import EXAMPLE, load
from sim.supervisor import TIME_LIMIT_S


def record(world: str, seed: int, max_time: float) -> list:
    from ais_runtime.hand import HandController
    from sim.robot import SimRobot

    robot = SimRobot(world, seed=seed)
    seen = []
    try:
        run(robot, HandController(np.random.default_rng(seed)), max_time=max_time, on_step=lambda t, sensed, speeds: seen.append((t, sensed)))
    finally:
        robot.close()
    return seen


def timed(fn, items, steps: int) -> np.ndarray:
    out = np.empty(steps)
    clock = time.perf_counter_ns
    n = len(items)
    for i in range(steps):
        t, sensed = items[i % n]
        start = clock()
        fn(sensed, t + (i // n) * 10_000.0)  # later laps keep time moving forward
        out[i] = clock() - start
    return out / 1000.0


def summary(us: np.ndarray) -> dict:
    return {"median_us": round(float(np.median(us)), 2), "mean_us": round(float(us.mean()), 2),
            "p90_us": round(float(np.percentile(us, 90)), 2), "p99_us": round(float(np.percentile(us, 99)), 2),
            "max_us": round(float(us.max()), 2)}


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--steps", type=int, default=50_000)
    ap.add_argument("--world", default="world1")
    ap.add_argument("--seed", type=int, default=0)
    ap.add_argument("--record-s", type=float, default=TIME_LIMIT_S, help="simulated seconds to record")
    args = ap.parse_args()
    seen = record(args.world, args.seed, args.record_s)
    antigens = np.bincount([int(s.antigen) for _, s in seen], minlength=8)
    results = {}
    for mode in (v for v in VARIANTS if VARIANTS[v].seeded):
        net = make_network(mode, load(EXAMPLE).antibodies, np.random.default_rng(args.seed))
        timed(net.act, seen, 2000)  # warm-up
        results[mode] = summary(timed(net.act, seen, args.steps))
    net = make_network("none", load(EXAMPLE).antibodies, np.random.default_rng(args.seed))
    net.step(0, 0.0, None)
    decide_learn = timed(lambda s, t: net.step(int(s.antigen), t, 0), seen, args.steps)
    print(json.dumps({
        "benchmark": "ais_runtime.network step",
        "what": "act(): Table 4 score + learn (P, L, replacement) + decide (two rounds + Farmer) + wheels",
        "target_median_us": 100,
        "steps": args.steps,
        "recorded_steps": len(seen),
        "antigen_counts": antigens.tolist(),
        "act": results,
        "step_only_full": {"what": "learn + decide with reward 0, no score() or wheels()", **summary(decide_learn)},
        "python": platform.python_version(),
        "numpy": np.__version__,
        "machine": platform.machine(),
    }))


if __name__ == "__main__":
    main()
