"""Benchmark: what `seedtool run --rerun FILE.rrd` costs beside the same run without it. Prints one JSON object.

    python bench/view.py [--worlds world1 world2] [--seeds 9200-9209] [--engine pybullet]

Every episode (world, seed) is run twice, with and without --rerun, the two in alternating order (ABBA
over the seeds), each as its own `seedtool run` process, so that the pairs share the machine's load of
the moment and the ratios compare like with like. Reported per pair: wall and CPU seconds (the child's
user + system time, the Rerun SDK's encoding threads included) and the steps; overall the ratio of the
summed times with to without and the median of the pairs' ratios. The cost splits into a fixed part
(importing the SDK, the recording's start and end), measured on one-step runs (--max-time 0.2, the
same ABBA pairs, `--fixed` of them per world), and a part per step: (the full runs' extra time - their
number x the fixed part) / their steps, beside the plain runs' own time per step (full minus one-step).
"""

from __future__ import annotations

import argparse
import json
import os
import statistics
import subprocess
import sys
import tempfile
import time
from pathlib import Path

SEEDTOOL = Path(sys.executable).with_name("seedtool")


def _seeds(text: str) -> list[int]:
    first, _, last = text.partition("-")
    return list(range(int(first), int(last or first) + 1))


def _timed(args: list[str]) -> tuple[float, float, dict]:
    """(wall s, CPU s, summary) of one seedtool command."""
    before = os.times()
    began = time.perf_counter()
    done = subprocess.run([str(SEEDTOOL), *args], capture_output=True, text=True, check=True)
    wall = time.perf_counter() - began
    after = os.times()
    cpu = (after.children_user - before.children_user) + (after.children_system - before.children_system)
    return wall, cpu, json.loads(done.stdout)


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--worlds", nargs="+", default=["world1", "world2"])
    ap.add_argument("--seeds", default="9200-9209", help="FIRST-LAST episode seeds (bench's own range)")
    ap.add_argument("--engine", default="pybullet")
    ap.add_argument("--fixed", type=int, default=4, help="one-step pairs per world for the fixed cost")
    args = ap.parse_args()
    pairs, short = [], []
    with tempfile.TemporaryDirectory() as tmp:
        for world in args.worlds:
            seeds = _seeds(args.seeds)
            for k, seed in enumerate(seeds + seeds[:args.fixed]):
                base = ["run", "--robot", f"sim:{world}", "--seed", str(seed), "--engine", args.engine, "--json"]
                one_step = k >= len(seeds)
                if one_step:
                    base += ["--max-time", "0.2"]
                arms = {}
                for arm in (("plain", "rerun") if k % 2 == 0 else ("rerun", "plain")):
                    out = Path(tmp) / f"{world}-{seed}-{arm}-{k}"
                    extra = ["--rerun", str(out.with_suffix(".rrd"))] if arm == "rerun" else []
                    wall, cpu, summary = _timed([*base, "--out", str(out), *extra])
                    arms[arm] = {"wall_s": round(wall, 3), "cpu_s": round(cpu, 3), "steps": summary["steps"]}
                    if arm == "rerun":
                        arms[arm]["rrd_bytes"] = out.with_suffix(".rrd").stat().st_size
                assert arms["plain"]["steps"] == arms["rerun"]["steps"]
                (short if one_step else pairs).append({"world": world, "seed": seed, **arms})
    result = {"engine": args.engine, "seeds": args.seeds, "pairs": pairs, "one_step_pairs": short}
    for what in ("wall_s", "cpu_s"):
        plain = sum(p["plain"][what] for p in pairs)
        rerun = sum(p["rerun"][what] for p in pairs)
        steps = sum(p["plain"]["steps"] for p in pairs)
        fixed = statistics.median(p["rerun"][what] - p["plain"][what] for p in short)
        plain_fixed = statistics.median(p["plain"][what] for p in short)
        per_step = (rerun - plain - len(pairs) * fixed) / steps
        plain_per_step = (plain - len(pairs) * plain_fixed) / steps
        result[what] = {"plain": round(plain, 3), "rerun": round(rerun, 3), "ratio": round(rerun / plain, 4),
                        "median_pair_ratio": round(statistics.median(p["rerun"][what] / p["plain"][what]
                                                                     for p in pairs), 4),
                        "fixed_s": round(fixed, 3), "per_step_ms": round(1000 * per_step, 4),
                        "plain_per_step_ms": round(1000 * plain_per_step, 4),
                        "per_step_share": round(per_step / plain_per_step, 4)}
    print(json.dumps(result))


if __name__ == "__main__":
    main()
