"""`seedtool world`: check a world file and draw its top view."""

from __future__ import annotations

import json
from pathlib import Path

import typer

from seeds.files import FORCE_HELP, check_output


def world(
    name: str = typer.Argument("world1", help="A built-in world (world1, world2, ...) or a .toml file."),
    png: Path | None = typer.Option(None, "--png", help="Write the top view (walls, doors, markers, obstacles, start, finish) here."),
    as_json: bool = typer.Option(False, "--json", help="Print the summary as one JSON object."),
    force: bool = typer.Option(False, "--force", help=FORCE_HELP),
) -> None:
    """Check a world file (every problem is named) and optionally draw its map."""
    from sim.world import load_world

    w = load_world(name)
    if png is not None:
        from sim.draw import draw_map

        check_output(png, "--png", force)
        draw_map(w, png)  # atomic; WriteFailed (exit 1) if the disk refuses it
    info = {"name": w.name, "file": w.source, "rooms": len(w.rooms), "doors": len(w.doors), "markers": len(w.markers),
            "obstacles": len(w.obstacles), "dummies": len(w.dummies), "criteria": w.criteria,
            "png": str(png) if png else None}
    if as_json:
        typer.echo(json.dumps(info))
    else:
        typer.echo(f"{w.name}: ok ({info['rooms']} rooms, {info['doors']} doors, {info['markers']} markers, "
                   f"{info['obstacles']} obstacles, {info['dummies']} dummy robots){' -> ' + str(png) if png else ''}")
