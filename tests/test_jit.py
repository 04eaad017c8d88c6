"""A damaged numba disk cache (a file cut short, garbage, empty files under NUMBA_CACHE_DIR) is compiled
past with one line, for every kernel: they all take `njit` from seeds.jit. Before, the first call of a
kernel raised UnpicklingError from inside numba (a traceback in `run --engine compiled`, `mock wifi`,
`evolve`), and an empty index EOFError, which the CLI took for Ctrl-C ("seedtool: aborted", exit 130)."""

from __future__ import annotations

import importlib
import shutil
import sys
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
KERNEL = "from seeds.jit import njit\n\n\n@njit(cache=True)\ndef twice(x):\n    return 2 * x\n"


def _truncate(path: Path) -> None:
    path.write_bytes(path.read_bytes()[:40])


def _garbage(path: Path) -> None:
    path.write_bytes(bytes(range(256)) * 3)


def _empty(path: Path) -> None:
    path.write_bytes(b"")


DAMAGE = [("nbc", _truncate), ("nbc", _garbage), ("nbi", _garbage), ("nbi", _truncate), ("*", _empty)]


def test_a_damaged_cache_entry_is_compiled_afresh_with_one_line(tmp_path, monkeypatch, capsys):
    """Each damage on a copy of a good cache, the kernel's module imported afresh (a new dispatcher reads
    numba's real disk cache, as a new process would): it still answers, with one line; numba then writes
    the entry again, so the next import says nothing."""
    import numba

    from seeds import jit

    cache, good = tmp_path / "cache", tmp_path / "good"
    monkeypatch.setattr(numba.config, "CACHE_DIR", str(cache))
    monkeypatch.syspath_prepend(str(tmp_path))
    (tmp_path / "damaged_kernel.py").write_text(KERNEL)

    def call() -> tuple[int, list[str]]:
        monkeypatch.setattr(jit, "_said", False)  # its one line is once a process
        sys.modules.pop("damaged_kernel", None)
        value = importlib.import_module("damaged_kernel").twice(21)
        return value, capsys.readouterr().err.splitlines()

    assert call() == (42, [])
    shutil.copytree(cache, good)
    for suffix, damage in DAMAGE:
        shutil.rmtree(cache)
        shutil.copytree(good, cache)
        entries = sorted(cache.rglob(f"*.{suffix}"))
        assert entries, suffix
        for path in entries:
            damage(path)
        value, lines = call()
        assert value == 42 and len(lines) == 1, (damage.__name__, suffix, lines)
        assert lines[0].startswith("seedtool: damaged numba cache entries in "), lines
        assert call() == (42, [])  # written again


def test_every_kernel_module_compiles_through_seeds_jit():
    """One place handles the cache: no module of the project takes njit (or jit) from numba directly."""
    direct = [str(p.relative_to(ROOT)) for package in ("seeds", "sim", "ais_runtime", "ga", "bridge", "experiments",
                                                        "gymenv", "seedtool")
              for p in (ROOT / package).rglob("*.py")
              if p.name != "jit.py" and any(s in p.read_text() for s in ("from numba import", "numba.njit", "numba.jit"))]
    assert direct == []
