"""`seedtool`: one typer app; each command lives in its own module of this package."""

from __future__ import annotations

import functools
import signal
import sys
import threading

import typer

from seeds import __version__
from seeds.errors import LinkLost, LinkRefused, UserError, WriteFailed, one_line

app = typer.Typer(
    no_args_is_help=True,
    add_completion=False,
    pretty_exceptions_enable=False,
    help="Evolve e-puck behaviours in pybullet (long-term phase) and run them in an idiotypic "
    "immune network on a simulated or real e-puck (short-term phase).",
)


def _version(value: bool) -> None:
    if value:
        typer.echo(f"seedtool {__version__}")
        raise typer.Exit()


@app.callback()
def _root(
    version: bool = typer.Option(False, "--version", callback=_version, is_eager=True, help="Print the version."),
) -> None:
    pass


def _register() -> None:
    from seedtool import (bench, calibrate, evolve, experiment, export_bag, mock_cmd, replay, run, serial_cmd, validate,
                          world, zenoh_cmd)

    app.command("validate")(validate.validate)
    app.command("evolve")(evolve.evolve)
    app.command("export")(evolve.export)
    app.command("run")(run.run)
    app.command("replay")(replay.replay)
    app.command("export-bag")(export_bag.export_bag)
    app.add_typer(bench.app, name="bench")
    app.command("world")(world.world)
    app.command("serve")(zenoh_cmd.serve)
    app.command("calibrate")(calibrate.calibrate)
    mock_app = typer.Typer(no_args_is_help=True, help="Hardware-in-the-loop e-pucks backed by the simulator.")
    mock_app.command("serial")(serial_cmd.mock_serial)
    mock_app.command("wifi")(mock_cmd.mock_wifi)
    mock_app.command("zenoh")(zenoh_cmd.mock_zenoh)
    app.add_typer(mock_app, name="mock")
    app.add_typer(experiment.app, name="experiment")


_register()


@functools.cache
def _command():
    """The click command typer builds from the app (once: building it costs more than most commands)."""
    return typer.main.get_command(app)


def _terminate(signum, frame) -> None:
    raise KeyboardInterrupt  # SIGTERM ends a command like Ctrl-C: its cleanup and summary still run


def _say(text: str) -> None:
    """One bounded line on stderr (a stderr that cannot be written says nothing)."""
    try:
        print(one_line(text), file=sys.stderr, flush=True)
    except OSError:
        pass


def main() -> None:
    """Entry point: user errors become one line on stderr and exit status 2, a file the disk refuses
    exit 1, a robot link that is lost or refused exit 3; never a traceback."""
    if threading.current_thread() is threading.main_thread():
        signal.signal(signal.SIGTERM, _terminate)
    try:
        code = _command()(prog_name="seedtool", standalone_mode=False)
        if code == 130:  # typer's own exit for Ctrl-C
            _say("seedtool: interrupted")
        sys.exit(code if isinstance(code, int) else 0)
    except LinkRefused as err:
        _say(f"seedtool: refused: {err}")
        sys.exit(3)
    except LinkLost as err:
        _say(f"seedtool: link lost: {err}")
        sys.exit(3)
    except UserError as err:
        _say(f"seedtool: error: {err}")
        sys.exit(2)
    except WriteFailed as err:
        _say(f"seedtool: error: {err}")
        sys.exit(1)
    except typer.Exit as ex:
        sys.exit(ex.exit_code)
    except typer.Abort:
        _say("seedtool: aborted")
        sys.exit(130)
    except KeyboardInterrupt:
        _say("seedtool: interrupted")
        sys.exit(130)
    except Exception as err:
        # Usage errors (unknown option, missing argument, a value out of range) come from the click
        # that typer bundles: one line like every other user error, help asked for as it comes.
        if callable(getattr(err, "show", None)) and isinstance(getattr(err, "exit_code", None), int):
            ctx = getattr(err, "ctx", None)
            if not callable(getattr(err, "format_message", None)) or type(err).__name__ == "NoArgsIsHelpError":
                err.show()
            else:
                where = ctx.command_path if ctx is not None else "seedtool"
                message = " ".join(err.format_message().split())
                _say(f"seedtool: error: {message} (see {where} --help)")
            sys.exit(err.exit_code)
        raise
