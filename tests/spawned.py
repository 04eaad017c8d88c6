"""Subprocesses in tests with every wait bounded: threads read stdout and stderr line by line, so a
process that hangs or stays silent fails the test with a message and what it printed, never hangs it."""

from __future__ import annotations

import queue
import signal
import subprocess
import sys
import threading
from pathlib import Path

SEEDTOOL = str(Path(sys.executable).with_name("seedtool"))
STARTUP_S = 30.0  # how long a new seedtool process may take to print its first line on a loaded machine


def _sigint_default() -> None:
    signal.signal(signal.SIGINT, signal.SIG_DFL)  # a background job inherits SIGINT ignored; a terminal does not


class Spawned:
    """A running process; `line()` and `wait()` take timeouts, `out` and `err` hold what it printed so far."""

    def __init__(self, args: list[str], *, env: dict | None = None, cwd=None, new_session: bool = False) -> None:
        self.args = args
        self.proc = subprocess.Popen(args, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True, env=env,
                                     cwd=cwd, preexec_fn=_sigint_default, start_new_session=new_session)
        self.pid = self.proc.pid
        self._lines = {"out": queue.Queue(), "err": queue.Queue()}
        self._text = {"out": [], "err": []}
        self._readers = [threading.Thread(target=self._read, args=(name, stream), daemon=True)
                         for name, stream in (("out", self.proc.stdout), ("err", self.proc.stderr))]
        for reader in self._readers:
            reader.start()

    def _read(self, name: str, stream) -> None:
        for line in stream:
            self._text[name].append(line)
            self._lines[name].put(line)
        self._lines[name].put(None)  # end of the stream

    @property
    def out(self) -> str:
        return "".join(self._text["out"])

    @property
    def err(self) -> str:
        return "".join(self._text["err"])

    def line(self, stream: str = "out", timeout: float = STARTUP_S) -> str | None:
        """The next line of stdout ("out") or stderr ("err"); None once the stream has ended."""
        try:
            return self._lines[stream].get(timeout=timeout)
        except queue.Empty:
            raise AssertionError(f"{' '.join(self.args[:3])}: no line on std{stream} within {timeout:g} s; "
                                 f"stderr so far: {self.err[-2000:]!r}") from None

    def until(self, prefix: str, stream: str = "out", timeout: float = STARTUP_S) -> str:
        """Lines of the stream up to the first that starts with prefix (which it returns)."""
        while True:
            line = self.line(stream, timeout)
            if line is None:
                raise AssertionError(f"{' '.join(self.args[:3])} ended (exit {self.proc.poll()}) before printing "
                                     f"a line starting {prefix!r}; stderr: {self.err[-2000:]!r}")
            if line.startswith(prefix):
                return line

    def wait(self, timeout: float) -> int:
        """The exit status, after the process and both readers are done."""
        try:
            code = self.proc.wait(timeout=timeout)
        except subprocess.TimeoutExpired:
            raise AssertionError(f"{' '.join(self.args[:3])} still running after {timeout:g} s; "
                                 f"stderr so far: {self.err[-2000:]!r}") from None
        for reader in self._readers:
            reader.join(timeout)
        return code

    def send_signal(self, sig: int) -> None:
        self.proc.send_signal(sig)

    def kill(self) -> None:
        if self.proc.poll() is None:
            self.proc.kill()
        self.proc.wait(timeout=STARTUP_S)

    def __enter__(self) -> Spawned:
        return self

    def __exit__(self, *exc) -> None:
        self.kill()


def seedtool(*args: str, **kw) -> Spawned:
    return Spawned([SEEDTOOL, *args], **kw)
