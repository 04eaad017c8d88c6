"""`seedtool mock serial`: a simulated e-puck speaking advanced sercom on a pty or loopback socket (docs/serial.md)."""

from __future__ import annotations

import json
import signal
import sys

import typer

from seeds import MAX_SEED
from seeds.errors import UserError


def mock_serial(
    world: str = typer.Option("world1", "--world", help="World name or .toml file of the simulated e-puck."),
    seed: int = typer.Option(0, "--seed", min=0, max=MAX_SEED, help="Seed of the sim's noise and of the fault draws."),
    clock: str = typer.Option("realtime", "--clock", help="realtime (a step every 192 ms), xN (N times faster), "
                              "or lockstep (one step per proximity read after the first)."),
    tcp: int = typer.Option(None, "--tcp", help="Listen on 127.0.0.1:PORT (0: any free port) instead of a pty."),
    drop: float = typer.Option(0.0, "--drop", help="Probability that a reply is dropped."),
    garble: float = typer.Option(0.0, "--garble", help="Probability that a reply is garbled."),
    truncate: float = typer.Option(0.0, "--truncate", help="Probability that a reply is cut short."),
    delay_ms: float = typer.Option(0.0, "--delay-ms", help="Hold replies back this many milliseconds..."),
    delay: float = typer.Option(1.0, "--delay", help="...with this probability each."),
    disconnect_after: int = typer.Option(None, "--disconnect-after", help="Drop the link for good after N requests."),
    gui: bool = typer.Option(False, "--gui", help="Show the simulation."),
) -> None:
    """A simulated e-puck speaking advanced sercom on a pty (its path is the first line of stdout) or on
    127.0.0.1; then the supervisor's events as JSON lines."""
    from bridge.mock_serial import Clock, Faults, MockSerial

    faults = Faults(drop=drop, garble=garble, truncate=truncate, delay=delay, delay_ms=delay_ms,
                    disconnect_after=disconnect_after)
    parsed = Clock.parse(clock)
    if tcp is not None and not 0 <= tcp <= 65535:
        raise UserError(f"--tcp {tcp}: a port number 0-65535 expected")
    from sim.robot import SimRobot

    robot = SimRobot(world, seed=seed, gui=gui)

    def emit(event: dict) -> None:
        print(json.dumps(event), flush=True)

    mock = MockSerial(robot, clock=parsed, faults=faults, seed=seed, tcp_port=tcp, on_event=emit)
    print(mock.url, flush=True)
    signal.signal(signal.SIGTERM, lambda *_: sys.exit(0))  # unwinds through serve()'s motor stop
    try:
        mock.serve()
    except KeyboardInterrupt:
        pass
    finally:
        robot.close()
