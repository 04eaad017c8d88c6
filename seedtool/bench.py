"""`seedtool bench ...`: speed figures as JSON."""

from __future__ import annotations

import json

import typer

from seeds.errors import UserError

app = typer.Typer(no_args_is_help=True, help="Benchmarks (JSON on stdout).")


@app.command("sim")
def sim(
    world: str = typer.Option("world1", "--world", help="World name or .toml file."),
    episodes: int = typer.Option(4, "--episodes", min=1, help="Episodes per process."),
    seconds: float = typer.Option(600.0, "--seconds", min=1.0, help="Simulated time limit per episode."),
    workers: int = typer.Option(0, "--workers", min=0, help="Processes for the all-cores figure (0: one per core)."),
    as_json: bool = typer.Option(False, "--json", help="Print one JSON object."),
) -> None:
    """Speed factor (simulated s per wall s) of the full control loop, per core and on all cores."""
    from ga.evaluate import MAX_WORKERS
    from sim.bench import speed
    from sim.world import load_world

    if workers > MAX_WORKERS:
        raise UserError(f"--workers {workers}: at most {MAX_WORKERS} processes")
    if not 1.0 <= seconds < float("inf"):
        raise UserError(f"--seconds {seconds}: a finite number >= 1 expected")
    load_world(world)  # a bad world is a one-line error before any process starts
    result = speed(world, episodes=episodes, seconds=seconds, workers=workers or None)
    if as_json:
        typer.echo(json.dumps(result))
    else:
        typer.echo(f"{result['world']}: {result['speed_factor_per_core']}x per core, "
                   f"{result['speed_factor_all_cores']}x on {result['workers']} processes "
                   f"({result['us_per_control_step']} us per control step)")
