"""seedtool's command line run in this process, through the same `main()` the installed command runs:
its exit status, stdout and stderr, with no subprocess to start per case (for the fuzz tests)."""

from __future__ import annotations

import contextlib
import io
import signal
import sys
import threading
import time
import traceback
from dataclasses import dataclass

from seedtool.cli import main


@dataclass
class Outcome:
    code: int
    out: str
    err: str
    seconds: float

    def failed_in_one_line(self) -> bool:
        """Exit 2 with one `seedtool: error: ...` line among what stderr says, and no traceback."""
        errors = [line for line in self.err.splitlines() if line.startswith("seedtool: error: ")]
        return self.code == 2 and len(errors) == 1 and "Traceback" not in self.err

    def refused_in_one_line(self) -> bool:
        """Exit 2 with exactly one line on stderr, `seedtool: error: ...`, and no traceback."""
        lines = self.err.splitlines()
        return (self.code == 2 and len(lines) == 1 and lines[0].startswith("seedtool: error: ")
                and "Traceback" not in self.err)


def cli(*args: str) -> Outcome:
    """`seedtool ARGS` in this process (the working directory is the caller's)."""
    out, err = io.StringIO(), io.StringIO()
    argv, term = sys.argv, signal.getsignal(signal.SIGTERM)
    sys.argv = ["seedtool", *args]
    began = time.perf_counter()
    try:
        with contextlib.redirect_stdout(out), contextlib.redirect_stderr(err):
            try:
                main()
                code = 0
            except SystemExit as ex:
                code = ex.code if isinstance(ex.code, int) else (0 if ex.code is None else 1)
            except Exception:  # what the installed command would print as a traceback
                traceback.print_exc()
                code = 1
    finally:
        sys.argv = argv
        if threading.current_thread() is threading.main_thread():
            signal.signal(signal.SIGTERM, term)  # main() makes SIGTERM an interrupt; not for the test process
    return Outcome(code, out.getvalue(), err.getvalue(), time.perf_counter() - began)
