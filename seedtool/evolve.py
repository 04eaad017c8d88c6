"""`seedtool evolve` (the long-term phase: the paper's GA) and `seedtool export` (a finished run's seed file)."""

from __future__ import annotations

import os
import shlex
import sys
from pathlib import Path

import typer

from seeds import MAX_SEED
from seeds.errors import UserError
from seeds.files import FORCE_HELP, check_output
from seedtool.robots import ENGINE

DEFAULT_WORLD = "world1"
DEFAULT_SCHEME = "5x5"
DEFAULT_SEED = 0
FORMATS = ("json", "msgpack")


def evolve(
    world: str = typer.Option(None, "--world", help=f"World name (world1, world2) or a .toml world file (default: {DEFAULT_WORLD})."),
    scheme: str = typer.Option(None, "--scheme", help=f"single-X (X >= 5) or KxX (K >= 5 populations of X) (default: {DEFAULT_SCHEME})."),
    seed: int = typer.Option(None, "--seed", min=0, max=MAX_SEED, help=f"Seed of every random draw of the run (default: {DEFAULT_SEED})."),
    workers: int = typer.Option(None, "--workers", min=1, help="Local worker processes (default: the number of CPUs); 1 runs in-process."),
    out: Path = typer.Option(None, "--out", help="Run directory (default: runs/<world>-<scheme>-s<seed>)."),
    generations: int = typer.Option(None, "--generations", min=1, help="Cap on the generations evaluated; a capped run still exports its five fittest."),
    criteria: str = typer.Option(None, "--criteria", help="Table 3 column to stop on: world1 or world2 (default: the world's own)."),
    collision_rule: str = typer.Option(None, "--collision-rule", help="What counts as a collision: steps, onset or contact (default: steps; docs/sim.md)."),
    eval_repeats: int = typer.Option(None, "--eval-repeats", min=1, help="Episodes per evaluation, t_i and c_i their means (default: 1, the paper's)."),
    crn: bool = typer.Option(None, "--crn/--no-crn", help="Common random numbers: every robot of a generation gets the same episode seeds (default: no)."),
    mutation: str = typer.Option(None, "--mutation", help="Out-of-range mutations: reflect or clip (seedtool 0.1.0) (default: reflect)."),
    reeval: int = typer.Option(None, "--reeval", min=0, help="Fresh episodes per final robot after the run, "
                               "recorded in the seed file; 0: none (default: 40, docs/ga.md)."),
    resume: Path = typer.Option(None, "--resume", help="Continue the run in this directory (killed or interrupted at any point)."),
    engine: str = ENGINE,
    scheduler: str = typer.Option(None, "--scheduler", help="Evaluate on the Dask cluster at this address, e.g. tcp://host:8786 (needs the cluster extra: pip install seedtool\\[cluster]); same result as local."),
    quiet: bool = typer.Option(False, "--quiet", "-q", help="No per-generation display."),
    rerun: str = typer.Option(None, "--rerun", help="Also show the run in Rerun, a generation at a time: spawn, "
                              "serve or FILE.rrd (docs/view.md; the view extra)."),
) -> None:
    """Run the long-term phase: the paper's GA in the simulator (sections 4.2, 4.3, 5); writes a run
    directory ending in a seed file."""
    from ga import run as garun
    from ga import rundir
    from ga.config import RunConfig
    from ga.breeding import BOUNDS, DEFAULT_BOUNDS
    from ga.evaluate import MAX_EVAL_REPEATS, MAX_WORKERS
    from ga.population import criteria_column, parse_scheme
    from ga.reevaluate import MAX_REEVAL, REEVAL_EPISODES
    from seedtool.robots import engine_of
    from sim.supervisor import DEFAULT_COLLISION_RULE, check_collision_rule
    from sim.world import world_spec

    if workers is not None and workers > MAX_WORKERS:
        raise UserError(f"--workers {workers}: at most {MAX_WORKERS} local worker processes")
    n_workers = workers or min(os.cpu_count() or 1, MAX_WORKERS)
    command = "seedtool " + shlex.join(sys.argv[1:])
    if scheduler is not None and not scheduler.strip():
        raise UserError("--scheduler '': expected a Dask scheduler address, e.g. tcp://host:8786")
    target = None
    if rerun is not None:
        from seedtool.view import check_target

        target = check_target(rerun)
    if resume is not None:
        given = [name for name, v in (("--world", world), ("--scheme", scheme), ("--seed", seed), ("--out", out),
                                      ("--generations", generations), ("--criteria", criteria),
                                      ("--collision-rule", collision_rule), ("--eval-repeats", eval_repeats),
                                      ("--crn", crn), ("--mutation", mutation), ("--reeval", reeval),
                                      ("--engine", engine)) if v is not None]
        if given:
            raise UserError(f"--resume {resume}: the run keeps its own configuration; drop {', '.join(given)}")
        _watched(target, lambda: resume, lambda watch: garun.evolve(
            resume, n_workers, resume=True, command=command, display=not quiet, scheduler=scheduler,
            on_generation=watch))
        return
    scheme_obj = parse_scheme(DEFAULT_SCHEME if scheme is None else scheme)
    spec, name, declared = world_spec(DEFAULT_WORLD if world is None else world)
    seed = DEFAULT_SEED if seed is None else seed
    if collision_rule is not None:
        try:
            check_collision_rule(collision_rule)
        except UserError as err:
            raise UserError(f"--collision-rule: {err}") from None
    if eval_repeats is not None and eval_repeats > MAX_EVAL_REPEATS:
        raise UserError(f"--eval-repeats {eval_repeats}: at most {MAX_EVAL_REPEATS}")
    if mutation is not None and mutation not in BOUNDS:
        raise UserError(f"--mutation {mutation}: expected one of {', '.join(BOUNDS)}")
    if reeval is not None and reeval > MAX_REEVAL:
        raise UserError(f"--reeval {reeval}: at most {MAX_REEVAL}")
    config = RunConfig(world=spec, world_name=name, scheme=scheme_obj.name, seed=seed,
                       generations=generations, criteria=criteria_column(name, criteria, declared),
                       collision_rule=collision_rule or DEFAULT_COLLISION_RULE, eval_repeats=eval_repeats or 1,
                       crn=bool(crn), mutation=mutation or DEFAULT_BOUNDS,
                       reeval=REEVAL_EPISODES if reeval is None else reeval, engine=engine_of(engine))
    run_dir = out if out is not None else Path("runs") / f"{name}-{scheme_obj.name}-s{seed}"
    if scheduler is not None:  # reached before the run directory is made: a run that cannot start leaves none
        from ga.evaluate import dask_client

        dask_client(scheduler).close()

    def start() -> Path:
        rundir.new_run(run_dir, config, command)
        return run_dir

    _watched(target, start, lambda watch: garun.evolve(run_dir, n_workers, command=command, display=not quiet,
                                                       scheduler=scheduler, on_generation=watch))


def _watched(target, start, evolve) -> None:
    """start() (the run directory), then evolve(on_generation) with --rerun's view as on_generation; the
    viewer is started first, so that one that cannot start is refused before the run directory is made."""
    if target is None:
        start()
        evolve(None)
        return
    from ga.rundir import read_manifest
    from seedtool.view import EvolveRecording, release, start_viewer

    viewer = start_viewer(target)
    view, hold = None, False
    try:
        manifest = read_manifest(start())
        cfg = manifest["config"]
        view = EvolveRecording(target, manifest["run_id"], f"{cfg['world_name']} {cfg['scheme']} seed {cfg['seed']}",
                               viewer)
        evolve(view)
        hold = True
    finally:
        if view is not None:
            view.close()
        release(viewer, hold=hold)


def export(
    run: Path = typer.Argument(..., help="A finished run directory."),
    output: Path = typer.Option(None, "-o", "--output", help="Seed file to write (default: ./<run name>.seed.<format>)."),
    fmt: str = typer.Option(None, "--format", help="json or msgpack (default: from the -o suffix, else json)."),
    force: bool = typer.Option(False, "--force", help=FORCE_HELP),
) -> None:
    """Write the seed file of a finished run; refuses an unfinished or damaged run."""
    from ga.rundir import finished_seedfile
    from seeds import seedfile

    if fmt is not None and fmt not in FORMATS:
        raise UserError(f"--format {fmt}: expected json or msgpack")
    if fmt is None:
        fmt = "msgpack" if output is not None and output.name.endswith(".msgpack") else "json"
    if output is None:
        output = Path(f"{run.resolve().name}.seed.{fmt}")
    elif not output.name.endswith(f".{fmt}"):
        raise UserError(f"-o {output}: a {fmt} seed file must end in .{fmt}")
    check_output(output, "-o", force)
    sf = finished_seedfile(run)
    seedfile.save(sf, output, encoding=fmt)  # atomic; WriteFailed (exit 1) if the disk refuses it
    typer.echo(f"wrote {output}")
