"""The run store (resumable, atomic) and the executor backends (local processes or a Dask cluster).

An experiment is a list of units: one GA run, one controller episode, or one re-evaluation. A unit is plain data (its
key and spec); `execute(spec)` runs it anywhere and returns a plain result. The store keeps each
finished unit's result as its own JSON file under `<out>/results/`, written atomically the moment
it arrives, so a killed experiment loses only the units that were running; re-run with the same
out dir, it skips every unit whose stored spec equals the new one and refuses a different spec
under the same key (a changed --seed, world or option needs another --out).
"""

from __future__ import annotations

import json
import multiprocessing
import os
import signal
import sys
import time
from collections import Counter
from collections.abc import Callable, Iterable
from concurrent.futures import FIRST_COMPLETED, ProcessPoolExecutor, wait
from pathlib import Path
from zlib import crc32

from experiments.episodes import run_unit as run_episode
from experiments.ga import run_reeval
from experiments.ga import run_unit as run_ga
from experiments.units import Unit
from ga.evaluate import SCHEDULER_TIMEOUT_S
from seeds import __version__
from seeds.errors import UserError
from seeds.files import FileRefused, load_json, reason, write_atomic

RESULTS = "results"
BACKENDS = ("local", "dask")
START_METHOD = "spawn"  # pool workers are children of the experiment, so they die with it (PDEATHSIG)
RESULT_FORMAT = "seedtool.experiment-result"
MAX_RESULT_BYTES = 64 << 20  # our choice: a GA run's result (seed file, history, final five) is ~100 KiB
STOP_GRACE_S = 5.0  # our choice: on Ctrl-C a GA unit marks its run interrupted (a checkpoint) in this time, then its worker is killed
STOPPED_EXIT = 143  # a worker's exit status when SIGTERM stopped its unit (128 + SIGTERM)


KINDS = {"ga": run_ga, "episode": run_episode, "reeval": run_reeval}  # spec["kind"] -> the function that runs it


def execute(spec: dict) -> dict:
    """Run one unit (in whatever process or machine it lands on)."""
    run_unit = KINDS.get(spec["kind"])
    if run_unit is None:
        raise ValueError(f"unknown unit kind {spec['kind']!r}")
    return run_unit(spec)


# --- the store -------------------------------------------------------------------------------------


# Where a unit keeps its scratch files, not what it computes: a stored result still belongs to its unit
# after the experiment folder was moved or copied (a finished GA run no longer needs its run directory;
# an unfinished one resumes from the copy the new location's spec names).
LOCATION_KEYS = ("scratch",)


def _what(spec: dict) -> dict:
    return {k: v for k, v in spec.items() if k not in LOCATION_KEYS} if isinstance(spec, dict) else spec


class Store:
    """Finished units' results under <out>/results/<key>.json; the folder is made when the first unit
    is about to run (`create`), so an experiment refused before that leaves nothing behind."""

    def __init__(self, out: Path) -> None:
        self.out = Path(out)
        if self.out.exists() and not self.out.is_dir():
            raise UserError(f"--out {out}: exists and is not a folder")

    def create(self) -> None:
        try:
            (self.out / RESULTS).mkdir(parents=True, exist_ok=True)
        except OSError as err:
            raise UserError(f"--out {self.out}: cannot create the folder ({reason(err)})") from None

    def path(self, key: str) -> Path:
        return self.out / RESULTS / f"{key}.json"

    def get(self, unit: Unit) -> dict | None:
        """The stored result of this unit, None if not run yet; UserError if another spec ran under its key."""
        path = self.path(unit.key)
        if not os.path.lexists(path):
            return None
        doc = self._read(path, "running it again")
        if doc is None:
            return None
        if _what(doc["spec"]) != _what(unit.spec):
            raise UserError(f"--out {self.out}: {path.relative_to(self.out)} holds a run of another "
                            f"configuration; choose another --out")
        return doc["result"]

    @staticmethod
    def _read(path: Path, then: str) -> dict | None:
        """A stored result document, or None (said on stderr) if it is not one: write_atomic cannot leave a
        damaged file behind, but a person or a full disk can."""
        try:
            doc = load_json(path, MAX_RESULT_BYTES)
        except FileRefused as err:
            problem = err.problem
        else:
            if isinstance(doc, dict) and isinstance(doc.get("key"), str) and "spec" in doc and isinstance(doc.get("result"), dict):
                return doc
            problem = "not a stored result (an object with key, spec and result)"
        print(f"seedtool experiment: {path}: {problem}; {then}", file=sys.stderr)
        return None

    def put(self, unit: Unit, result: dict) -> None:
        path = self.path(unit.key)
        path.parent.mkdir(parents=True, exist_ok=True)
        doc = {"format": RESULT_FORMAT, "key": unit.key, "spec": unit.spec, "result": result, "tool_version": __version__}
        write_atomic(path, json.dumps(doc, indent=1, allow_nan=False) + "\n")

    def _docs(self, prefix: str = ""):
        """Every readable stored result document under prefix (a folder), in path order."""
        for path in sorted((self.out / RESULTS / prefix).rglob("*.json")):
            if not path.name.startswith("."):
                doc = self._read(path, "left out")
                if doc is not None:
                    yield doc

    def scan(self, prefix: str) -> dict[str, dict]:
        """Every stored result whose key starts with prefix (a folder), by key."""
        return {doc["key"]: doc["result"] for doc in self._docs(prefix)}

    def versions(self) -> dict[tuple[str, str], int]:
        """How many stored results each (top folder, tool version) has: a resumed experiment may hold
        units made by an earlier seedtool."""
        return dict(Counter((doc["key"].split("/")[0], str(doc.get("tool_version", "?"))) for doc in self._docs()))


# --- executors -------------------------------------------------------------------------------------


def run_units(units: Iterable[Unit], store: Store, *, backend: str = "local", workers: int = 1,
              scheduler: str | None = None, progress: Callable[[Unit, dict, int, int], None] | None = None
              ) -> dict[str, dict]:
    """Run every unit not already in the store; all results by key (stored and new)."""
    units = list(units)
    keys = [u.key for u in units]
    if len(set(keys)) != len(keys):
        raise ValueError("duplicate unit keys")
    store.create()
    results: dict[str, dict] = {}
    todo = []
    for u in units:
        r = store.get(u)
        if r is None:
            todo.append(u)
        else:
            results[u.key] = r
    todo.sort(key=lambda u: -u.cost)
    done = len(results)

    def finished(unit: Unit, result: dict) -> None:
        nonlocal done
        store.put(unit, result)
        results[unit.key] = result
        done += 1
        if progress is not None:
            progress(unit, result, done, len(units))

    if todo:
        if backend == "local":
            _local(todo, workers, finished)
        elif backend == "dask":
            _dask(todo, workers, scheduler, finished)
        else:
            raise UserError(f"--backend {backend}: expected one of {', '.join(BACKENDS)}")
    return {k: results[k] for k in keys}


def _init_worker() -> None:
    signal.signal(signal.SIGINT, signal.SIG_IGN)  # the parent handles Ctrl-C
    if sys.platform.startswith("linux"):  # die with the experiment, even on SIGKILL
        import ctypes

        PR_SET_PDEATHSIG = 1
        ctypes.CDLL(None, use_errno=True).prctl(PR_SET_PDEATHSIG, signal.SIGKILL)
        if os.getppid() == 1:
            os._exit(1)


def _local(todo: list[Unit], workers: int, finished) -> None:
    if workers <= 1:
        for u in todo:
            finished(u, execute(u.spec))
        return
    pool = ProcessPoolExecutor(workers, mp_context=multiprocessing.get_context(START_METHOD), initializer=_init_worker)
    try:
        pending = {pool.submit(_work, u.spec): u for u in todo}
        while pending:
            ready, _ = wait(pending, return_when=FIRST_COMPLETED)
            for f in ready:
                finished(pending.pop(f), f.result())
    except BaseException:
        _stop_pool(pool)
        raise
    pool.shutdown()


def _work(spec: dict) -> dict:
    """execute() in a pool worker. A unit that _stop_pool's SIGTERM interrupted (a GA run takes it as
    Ctrl-C and marks itself interrupted) ends its worker, which would otherwise go on to the next unit
    queued for it."""
    try:
        return execute(spec)
    except KeyboardInterrupt:
        os._exit(STOPPED_EXIT)


def _stop_pool(pool: ProcessPoolExecutor) -> None:
    """Stop every worker now: SIGTERM (a GA unit marks its run interrupted and resumable, an episode just
    ends), then SIGKILL after STOP_GRACE_S."""
    processes = list(getattr(pool, "_processes", {}).values())
    pool.shutdown(wait=False, cancel_futures=True)
    for p in processes:
        p.terminate()
    deadline = time.monotonic() + STOP_GRACE_S
    for p in processes:
        p.join(max(0.0, deadline - time.monotonic()))
        if p.is_alive():
            p.kill()


def _dask(todo: list[Unit], workers: int, scheduler: str | None, finished) -> None:
    try:
        from distributed import Client, LocalCluster, as_completed
    except ImportError:
        raise UserError("--backend dask needs Dask: pip install 'seedtool[cluster]'") from None
    cluster = None
    try:
        if scheduler:
            client = Client(scheduler, timeout=f"{SCHEDULER_TIMEOUT_S}s")
        else:
            cluster = LocalCluster(n_workers=max(1, workers), threads_per_worker=1, processes=True,
                                   host="127.0.0.1", dashboard_address=None)
            client = Client(cluster)
    except OSError as err:
        raise UserError(f"--scheduler {scheduler}: cannot reach the Dask scheduler ({err})") from None
    try:
        futures = {client.submit(execute, u.spec, key=f"seedtool-{u.key}-{crc32(json.dumps(u.spec).encode()):08x}",
                                 pure=False, priority=int(u.cost)): u for u in todo}
        for f in as_completed(futures):
            finished(futures[f], f.result())
    finally:
        client.close()
        if cluster is not None:
            cluster.close()
