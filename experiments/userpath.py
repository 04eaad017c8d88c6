"""`seedtool experiment userpath`: the user's own path, measured (issue 19; docs/runtime.md).

A user runs `seedtool evolve --world W --seed K` on its defaults and then `seedtool run --robot sim:W`
on the file it made. For K = 0..4 in each world this experiment does exactly that (one GA unit per
file: the defaults, five populations of five, the re-evaluation of the final five) and then runs, on
the same EPISODES fresh episodes of W (`seedtool run --seed FIRST_SEED + k`): the network on its own
file, RL only, each of the file's five source robots alone, and the hand-designed controller.
"""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np

from ais_runtime.controllers import AIS, HAND, ROBOT
from experiments import stats
from experiments.compare import episodes, q_all
from experiments.episodes import episode_spec
from experiments.ga import Options, ga_unit
from experiments.report import markdown_table
from experiments.units import Unit
from ga.reevaluate import REEVAL_EPISODES
from seeds.files import write_atomic
from sim.engines import DEFAULT_ENGINE

TRIAL = "userpath"
WORLDS = ("world1", "world2")
FILE_SEEDS = (0, 1, 2, 3, 4)  # `seedtool evolve --seed K`
SCHEME = "5x5"  # evolve's default
EPISODES = 40
FIRST_SEED = 9000  # episode seeds 9000..9039 (docs/experiments.md, *Episode seeds*)
POOL = 5
REPORT = "userpath-report.md"
ARMS = ("network", "rl-only", *(f"robot-{k}" for k in range(POOL)))


def ga_units(out: Path, worlds=WORLDS, file_seeds=FILE_SEEDS, engine: str = DEFAULT_ENGINE) -> list[Unit]:
    return [ga_unit(f"{TRIAL}-ga/{w}/s{k}", w, SCHEME, k, Path(out).resolve() / "ga-runs" / w / f"s{k}",
                    options=Options(engine=engine), reeval=REEVAL_EPISODES) for w in worlds for k in file_seeds]


def episode_units(ga_results: dict[str, dict], episodes_n: int = EPISODES, first: int = FIRST_SEED,
                  engine: str = DEFAULT_ENGINE) -> list[Unit]:
    """Every arm on every finished file at home, and the hand-designed controller once per world, in the
    engine."""
    out, worlds = [], []
    for key, r in sorted(ga_results.items()):
        world, file = key.split("/")[1:]
        env = r["config"]["world"]
        text = json.dumps(r["seedfile"])
        if world not in worlds:
            worlds.append(world)
            out += [Unit(f"{TRIAL}/{world}/hand/e{e:03d}", episode_spec(env, HAND, first + e, engine=engine))
                    for e in range(episodes_n)]
        for e in range(episodes_n):
            s = first + e
            arms = {"network": episode_spec(env, AIS, s, seeds=text, engine=engine),
                    "rl-only": episode_spec(env, AIS, s, seeds=text, ablation="idiotypic-off", engine=engine),
                    **{f"robot-{k}": episode_spec(env, ROBOT, s, seeds=text, source=k, engine=engine)
                       for k in range(POOL)}}
            out += [Unit(f"{TRIAL}/{world}/{file}/{arm}/e{e:03d}", spec) for arm, spec in arms.items()]
    return out


def _done(runs: list[dict]) -> int:
    return sum(r["completed"] for r in runs)


def write_report(out: Path, ga_results: dict[str, dict], results: dict[str, dict], header: str) -> Path:
    lines = ["# The user's path: `seedtool evolve --world W --seed K`, then `seedtool run` on the file", "", header, "",
             f"Each cell: completed of {EPISODES} fresh episodes (seeds {FIRST_SEED}-{FIRST_SEED + EPISODES - 1}, "
             "the same for every controller and file) / mean q_all. Robot k: the file's source robot k alone "
             "(the GA's order; `--controller robot --source k`). In the seed file: the robots' own re-evaluation "
             "(evolve's, other episodes) completed of its episodes.", ""]
    for world in WORLDS:
        files = sorted({k.split("/")[2] for k in ga_results if k.split("/")[1] == world}, key=lambda f: int(f[1:]))
        if not files:
            continue
        hand = episodes(results, f"{TRIAL}/{world}/hand/")
        rows, diffs, net_all, rob_all = [], [], 0, 0.0
        for file in files:
            base = f"{TRIAL}/{world}/{file}/"
            runs = {arm: episodes(results, base + arm + "/") for arm in ARMS}
            if not runs["network"]:
                continue
            robots = [runs[f"robot-{k}"] for k in range(POOL)]
            mean_robot = float(np.mean([_done(r) for r in robots]))
            sf = ga_results[f"{TRIAL}-ga/{world}/{file}"]["seedfile"]
            own = ", ".join(f"{r['reeval']['completed']}/{r['reeval']['episodes']}" for r in sf["robots"])
            rows.append([f"{world} K={file[1:]}",
                         *(f"{_done(runs[a])} / {stats.mean([q_all(r) for r in runs[a]]):.0f}" for a in ARMS),
                         f"{mean_robot:.1f}", own])
            alone = [{x["episode"]: float(x["completed"]) for x in rk} for rk in robots]
            diffs += [float(r["completed"]) - float(np.mean([a[r["episode"]] for a in alone])) for r in runs["network"]]
            net_all += _done(runs["network"])
            rob_all += mean_robot
        n_files = len(rows)
        lines += [f"## {world}", "", markdown_table(["file", "network", "RL only", *(f"robot {k}" for k in range(POOL)),
                                                     "mean of robots", "in the seed file"], rows),
                  f"Hand-designed controller, the same episodes: {_done(hand)}/{len(hand)}, q_all "
                  f"{stats.mean([q_all(r) for r in hand]) or 0:.0f}.", ""]
        if diffs:
            d = np.array(diffs)
            half = stats.z_score(1.0 - stats.ALPHA) * d.std(ddof=1) / np.sqrt(len(d))
            lines += [f"Pooled over the {n_files} files: the network completes {net_all} of {n_files * EPISODES}, the "
                      f"mean of the five robots alone {rob_all:.1f}; per episode, network minus the mean robot: "
                      f"{100 * d.mean():+.1f} points [{100 * (d.mean() - half):+.1f}, {100 * (d.mean() + half):+.1f}] "
                      f"({100 * (1.0 - stats.ALPHA):.0f} %, normal interval on the {len(d)} paired episodes). **At least as often: "
                      f"{'yes' if net_all >= rob_all else 'no'}.**", ""]
    out = Path(out)
    write_atomic(out / REPORT, "\n".join(lines))
    return out / REPORT
