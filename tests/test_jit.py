"""A damaged numba disk cache (a file cut short, garbage, empty files under NUMBA_CACHE_DIR) is compiled
past with one line, for every kernel: they all take `njit` from seeds.jit. Before, the first call of a
kernel raised UnpicklingError from inside numba (a traceback in `run --engine compiled`, `mock wifi`,
`evolve`), and an empty index EOFError, which the CLI took for Ctrl-C ("seedtool: aborted", exit 130)."""

from __future__ import annotations

import os
import subprocess
import sys
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]
KERNEL = "from seeds.jit import njit\n\n\n@njit(cache=True)\ndef twice(x):\n    return 2 * x\n"


def _call(tmp_path: Path) -> subprocess.CompletedProcess:
    env = {**os.environ, "NUMBA_CACHE_DIR": str(tmp_path / "cache"), "PYTHONPATH": f"{tmp_path}{os.pathsep}{ROOT}"}
    return subprocess.run([sys.executable, "-c", "import kernel; print(kernel.twice(21))"], capture_output=True,
                          text=True, timeout=120, env=env, cwd=tmp_path)


def _truncate(path: Path) -> None:
    path.write_bytes(path.read_bytes()[:40])


def _garbage(path: Path) -> None:
    path.write_bytes(bytes(range(256)) * 3)


def _empty(path: Path) -> None:
    path.write_bytes(b"")


DAMAGE = [("nbc", _truncate), ("nbc", _garbage), ("nbi", _garbage), ("nbi", _truncate), ("*", _empty)]


@pytest.mark.parametrize("suffix, damage", DAMAGE, ids=[f"{s}-{d.__name__[1:]}" for s, d in DAMAGE])
def test_a_damaged_cache_entry_is_compiled_afresh_with_one_line(tmp_path, suffix, damage):
    (tmp_path / "kernel.py").write_text(KERNEL)
    first = _call(tmp_path)
    assert first.returncode == 0 and first.stdout == "42\n" and first.stderr == "", first.stderr
    entries = sorted((tmp_path / "cache").rglob(f"*.{suffix}"))
    assert entries
    for path in entries:
        damage(path)
    again = _call(tmp_path)
    assert again.returncode == 0 and again.stdout == "42\n", again.stderr
    lines = again.stderr.splitlines()
    assert len(lines) == 1 and lines[0].startswith("seedtool: damaged numba cache entries in "), again.stderr
    healed = _call(tmp_path)  # numba wrote the entry again
    assert healed.returncode == 0 and healed.stdout == "42\n" and healed.stderr == "", healed.stderr


def test_every_kernel_module_compiles_through_seeds_jit():
    """One place handles the cache: no module of the project takes njit (or jit) from numba directly."""
    direct = [str(p.relative_to(ROOT)) for package in ("seeds", "sim", "ais_runtime", "ga", "bridge", "experiments",
                                                        "gymenv", "seedtool")
              for p in (ROOT / package).rglob("*.py")
              if p.name != "jit.py" and any(s in p.read_text() for s in ("from numba import", "numba.njit", "numba.jit"))]
    assert direct == []
