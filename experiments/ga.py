"""`seedtool experiment ga`: section 5.1's scenarios, N GA runs each, and the hand-designed controller.

Each GA run is one unit: `ga.run.new_run` + `ga.run.evolve` with ONE evaluation worker, in its own run
directory under `<out>/ga-runs/<world>/<scenario>/rNN` (kept: seed file, fitness.png, events); the
experiment runs as many units side by side as it has workers. A GA run killed with the experiment
resumes from its own checkpoint (`evolve(resume=True)`) and ends exactly as the uninterrupted one.
tau is the GA's own wall time (the sum of its generations' wall times, as `ga.run` records it) on
one core; the number of evaluation workers is recorded with it because tau depends on it.
"""

from __future__ import annotations

import json
import tempfile
from pathlib import Path

from experiments.episodes import HAND, episode_spec
from experiments.units import Unit, derived_seed

GA_WORKERS_PER_RUN = 1  # our choice: runs are parallel, not evaluations (no idle cores at generation ends)
HAND_COST = 0.02  # relative cost of one hand-controller episode against one robot-generation of a GA run


def units(world: str, scenarios: list[str], repeats: int, hand_runs: int, seed: int, out: Path,
          generations: int | None = None) -> list[Unit]:
    from ga.population import criteria_column, parse_scheme
    from sim.world import world_spec

    spec, name, declared = world_spec(world)
    criteria = criteria_column(name, None, declared)
    out = Path(out).resolve()
    found = []
    for scenario in scenarios:
        scheme = parse_scheme(scenario)
        for k in range(repeats):
            key = f"ga/{name}/{scheme.name}/r{k:02d}"
            found.append(Unit(key, {
                "kind": "ga", "world": spec, "world_name": name, "scheme": scheme.name,
                "seed": derived_seed(seed, "ga", name, scheme.name, k), "generations": generations,
                "criteria": criteria, "scratch": str(out / "ga-runs" / name / scheme.name / f"r{k:02d}"),
            }, cost=scheme.populations * scheme.size))
    for k in range(hand_runs):
        found.append(Unit(f"hand/{name}/h{k:03d}", episode_spec(spec, HAND, derived_seed(seed, "hand", name, k)),
                          cost=HAND_COST))
    return found


def _run_dir(scratch: str | None) -> Path:
    if scratch:
        try:
            path = Path(scratch)
            path.mkdir(parents=True, exist_ok=True)
            return path
        except OSError:  # a remote worker without the experiment's file system
            pass
    return Path(tempfile.mkdtemp(prefix="seedtool-ga-"))


def run_unit(spec: dict) -> dict:
    """One GA run to its end (resuming its own checkpoint if it was killed); its measures."""
    from dataclasses import asdict

    from ga import run as garun
    from seeds import seedfile

    run_dir = _run_dir(spec.get("scratch"))
    config = garun.RunConfig(world=spec["world"], world_name=spec["world_name"], scheme=spec["scheme"],
                             seed=spec["seed"], generations=spec["generations"], criteria=spec["criteria"])
    command = f"seedtool experiment ga (unit {spec['world_name']} {spec['scheme']} seed {spec['seed']})"
    resume = (run_dir / garun.MANIFEST).exists()
    if resume and garun.config_of(garun.read_manifest(run_dir)) != config:
        raise RuntimeError(f"{run_dir}: holds a GA run of another configuration")
    if not resume:
        garun.new_run(run_dir, config, command)
    sf = garun.evolve(run_dir, GA_WORKERS_PER_RUN, resume=resume, command=command, display=False)
    manifest = garun.read_manifest(run_dir)
    history = [json.loads(line) for line in (run_dir / garun.EVENTS).read_text().splitlines() if line.strip()]
    m = sf.metrics
    return {
        "tau": manifest["result"]["wall_s"], "workers": GA_WORKERS_PER_RUN,
        "q": m.q, "Z_t": 100.0 * m.Z_t, "Z_s": 100.0 * m.Z_s, "t_n": m.t_n, "c_n": m.c_n,
        "generations": manifest["result"]["generations"], "criterion": manifest["result"]["criterion"],
        "sim_s": round(sum(h["sim_s"] for h in history), 3), "resumed": len(manifest["resumed"]),
        "history": [{k: h[k] for k in ("generation", "t_n", "c_n", "f_n", "wall_s")} for h in history],
        "run_dir": str(run_dir), "seedfile": seedfile.to_plain(sf), "config": asdict(config),
    }


def scenario_values(results: dict[str, dict], world: str, scenario: str, measure: str) -> list[float]:
    prefix = f"ga/{world}/{scenario}/"
    return [r[measure] for k, r in sorted(results.items()) if k.startswith(prefix)]


def hand_runs(results: dict[str, dict], world: str) -> list[dict]:
    prefix = f"hand/{world}/"
    return [r for k, r in sorted(results.items()) if k.startswith(prefix)]

