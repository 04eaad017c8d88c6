"""A GA run: the generation loop, to its end or from where a killed or interrupted run stopped.

The run directory and its manifest are ga/rundir.py, the checkpoint that makes resuming exact
ga/checkpoint.py, the generation and its records ga/generation.py, the display ga/display.py and
the fitness plot ga/plot.py.
"""

from __future__ import annotations

import json
import signal
import time
from contextlib import contextmanager
from dataclasses import asdict
from pathlib import Path

import numpy as np

from ga import reevaluate
from ga.breeding import breed
from ga.checkpoint import load_checkpoint, save_checkpoint
from ga.display import Display
from ga.evaluate import Evaluator, Task
from ga.generation import Generation, final_seedfile, statistics
from ga.plot import plot_fitness
from ga.population import FINAL_FIVE, empty_genome, genome_to_plain, max_generations, parse_scheme
from ga.rundir import EVENTS, PLOT, SEED_FILE, SEED_TWIN, config_of, locked, read_manifest, write_manifest
from seeds import seedfile
from seeds.errors import describe
from seeds.files import LineLog, write_atomic
from sim.world import load_world


@contextmanager
def _sigterm_as_interrupt():
    """SIGTERM ends a run like Ctrl-C: marked interrupted, resumable."""
    def handler(signum, frame):
        raise KeyboardInterrupt

    try:
        previous = signal.signal(signal.SIGTERM, handler)
    except ValueError:  # not the main thread
        yield
        return
    try:
        yield
    finally:
        signal.signal(signal.SIGTERM, previous)


def evolve(run_dir: Path, workers: int, *, resume: bool = False, command: str = "", display: bool = True,
           scheduler: str | None = None, on_generation=None) -> seedfile.SeedFile:
    """Run (or resume) the GA in run_dir to its end, evaluating on `workers` local processes or on the
    Dask cluster at `scheduler`; the final seed file (identical either way). UserError at once if
    another process is running it. on_generation(config, generation, its event record, its tasks) is
    called after each generation is saved (seedtool/view.py's Rerun view)."""
    read_manifest(run_dir)  # a directory that is no run is refused before it gets a lock file
    with locked(run_dir):
        return _evolve(run_dir, workers, resume, command, display, scheduler, on_generation)


def _evolve(run_dir: Path, workers: int, resume: bool, command: str, display: bool,
            scheduler: str | None, on_generation=None) -> seedfile.SeedFile:
    manifest = read_manifest(run_dir)
    config = config_of(manifest)
    scheme = parse_scheme(config.scheme)
    crit = config.criteria_table
    if resume and manifest["status"] == "done" and (run_dir / SEED_FILE).exists():
        if display:
            print(f"{run_dir}: already finished; its seed file is {run_dir / SEED_FILE}", flush=True)
        return seedfile.load(run_dir / SEED_FILE)
    state = load_checkpoint(run_dir, config)  # every refusal comes before the run directory is touched
    load_world(config.world)
    if resume:
        manifest["resumed"].append({"at": seedfile.now(), "command": command})
    manifest["status"] = "running"
    manifest.pop("error", None)
    write_manifest(run_dir, manifest)

    rng = np.random.default_rng(np.random.SeedSequence(config.seed))
    history: list[dict] = []
    gen: Generation | None = None
    if state is not None:
        gen, rng_state, history = state
        rng.bit_generator.state = rng_state
    write_atomic(run_dir / EVENTS, "".join(json.dumps(h) + "\n" for h in history))
    total = max_generations(config.generations)
    view = Display(total, enabled=display, reeval_episodes=FINAL_FIVE * config.reeval)
    if gen is not None:
        view.note(f"resuming {run_dir} after generation {gen.n}")

    try:
        with _sigterm_as_interrupt(), LineLog(run_dir / EVENTS, new=False) as events, \
                Evaluator(config.world, workers, scheduler, config.engine) as evaluator:
            while gen is None or (history[-1]["criterion"] is None and gen.n + 1 < total):
                if gen is None:
                    n, genomes = 0, [[empty_genome() for _ in range(scheme.size)] for _ in range(scheme.populations)]
                else:
                    n = gen.n + 1
                    genomes = [breed(gen.genomes[p], gen.mu(p), rng, bounds=config.mutation)
                               for p in range(scheme.populations)]
                tasks = [Task((config.seed, n, p, i), genome_to_plain(g), config.collision_rule, config.eval_repeats,
                              config.crn)
                         for p, pop in enumerate(genomes) for i, g in enumerate(pop)]
                view.start(n, len(tasks))
                began = time.perf_counter()
                results = evaluator.map(tasks, on_result=view.advance)
                wall = time.perf_counter() - began
                gen = Generation.from_results(n, scheme.populations, scheme.size, results)
                record = statistics(gen, crit, history[-1]["f_n"] if history else None)
                sim_s = sum(r.time_s for r in results)
                record.update(wall_s=round(wall, 3), sim_s=round(sim_s, 3))
                history.append(record)
                save_checkpoint(run_dir, config, gen, rng.bit_generator.state, history)
                events.write(json.dumps(record) + "\n")
                view.generation(record, wall, sim_s, len(tasks) * config.eval_repeats)
                if on_generation is not None:
                    on_generation(config, gen, record, tasks)
            reevals = None
            if config.reeval:
                genomes = [gen.genomes[p][i] for p, i in gen.ranked()[:FINAL_FIVE]]
                tasks = reevaluate.tasks(config.seed, genomes, config.reeval, config.collision_rule)
                view.reevaluating(config.reeval, len(tasks))
                began = time.perf_counter()
                results = evaluator.map(tasks, on_result=view.advance)
                view.reevaluated(time.perf_counter() - began, sum(r.time_s for r in results))
                reevals = reevaluate.summaries(results, len(genomes))
            sf = final_seedfile(config, gen, history[-1], rng, manifest, reevals)
            seedfile.save(sf, run_dir / SEED_FILE)
            seedfile.save(sf, run_dir / SEED_TWIN)
            plot_fitness(run_dir / PLOT, history, f"{config.world_name} {config.scheme} seed {config.seed}", crit)
            manifest.update(status="done", ended=seedfile.now(), result={
                "generations": gen.n + 1, "criterion": history[-1]["criterion"],
                "metrics": asdict(sf.metrics), "wall_s": round(sum(h["wall_s"] for h in history), 3),
                "reeval": None if reevals is None else [asdict(e) for e in reevals]})
            write_manifest(run_dir, manifest)
    except BaseException as err:  # Ctrl-C, SIGTERM, a full disk, a lost scheduler: the run stays resumable
        _stopped(run_dir, manifest, err, view)
        raise
    stop = f"criterion {history[-1]['criterion']}" if history[-1]["criterion"] else f"the cap of {total} generations"
    m = sf.metrics
    count = f"{gen.n + 1} generation{'s' if gen.n else ''}"
    view.note(f"done after {count} ({stop}): q {m.q:.1f}  Z_t {m.Z_t:.3f}  Z_s {m.Z_s:.3f}"
              f"  -> {run_dir / SEED_FILE}")
    if reevals:
        view.note("re-evaluated: " + ", ".join(f"robot {k} {e.completed}/{e.episodes} q {e.q:.0f}"
                                              for k, e in enumerate(reevals)))
    return sf


def _stopped(run_dir: Path, manifest: dict, err: BaseException, view: Display) -> None:
    """Mark a run that did not get to its end: interrupted (Ctrl-C, SIGTERM) or failed (anything else,
    with the error); a disk that refuses even this leaves it running, which resumes the same way."""
    interrupted = isinstance(err, KeyboardInterrupt)
    manifest.update(status="interrupted" if interrupted else "failed", ended=seedfile.now())
    if not interrupted:
        manifest["error"] = describe(err)
    try:
        write_manifest(run_dir, manifest)
        view.note(f"{'interrupted' if interrupted else 'failed: ' + manifest['error']}; "
                  f"continue with: seedtool evolve --resume {run_dir}")
    except OSError:
        pass
