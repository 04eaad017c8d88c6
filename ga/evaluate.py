"""Evaluation: each robot runs the course in a simulator; robots are evaluated in parallel.

A task is small plain data (the robot's behaviours as dicts, its seed key and how to evaluate it); a
result is the supervisor's t_i and c_i plus the robot's behaviours and L after the run. An evaluation
is `repeats` episodes run one after the other, the robot keeping its behaviours and L from one to
the next (the paper: 1); t and c are their means. The seeds of episode r come from
`numpy.random.SeedSequence` keyed by (run seed, generation, population, robot[, r]) (r = 0 keeps the
key of a single episode), or with common random numbers by (run seed, generation, CRN, r): every
robot of a generation then meets the same sensor noise and draws the same random numbers. Results
never depend on how many workers there are or which one ran what. Every worker process builds ONE
SimRobot in its initializer and resets it for each evaluation. With a Dask scheduler the tasks go to
the cluster instead: each Dask worker keeps one SimRobot per world, built from the world's TOML text
sent with the task, so workers need seedtool installed but not the run's files.
"""

from __future__ import annotations

import multiprocessing
import multiprocessing.connection
import os
import signal
import threading
from collections.abc import Callable, Sequence
from concurrent.futures import ProcessPoolExecutor, as_completed
from dataclasses import dataclass

import numpy as np

from ga.controller import GAController
from ga.population import Genome, genome_from_plain, genome_to_plain
from seeds.antigens import N_ANTIGENS
from seeds.errors import UserError
from seeds.loop import run
from sim.engines import DEFAULT_ENGINE
from sim.supervisor import DEFAULT_COLLISION_RULE, check_collision_rule

SCHEDULER_TIMEOUT_S = 30  # how long to keep trying to reach a Dask scheduler before giving up
START_METHOD = "forkserver"  # pybullet is not fork-safe once a client exists; forkserver forks a clean server
MAX_WORKERS = 256  # our choice: local worker processes at most (each holds a simulator, ~90 MB)
MAX_EVAL_REPEATS = 100  # our choice: the mean of 100 episodes already has a tenth of one episode's spread
ORPHAN_EXIT = 3  # a worker's exit status when it ends because its parent died


CRN = 2**32 - 1  # the spawn-key slot of common random numbers (no population has this index)


@dataclass(frozen=True)
class Task:
    key: tuple[int, int, int, int]  # (run seed, generation, population, robot)
    genome: list  # genome_to_plain(...)
    collision_rule: str = DEFAULT_COLLISION_RULE  # sim/supervisor.py
    repeats: int = 1  # episodes per evaluation
    crn: bool = False  # common random numbers within the generation

    def plain(self) -> dict:
        return {"key": list(self.key), "genome": self.genome, "collision_rule": self.collision_rule,
                "repeats": self.repeats, "crn": self.crn}


@dataclass(frozen=True)
class Result:
    t: float  # t_i: the supervisor's time with its limit and penalties (section 4.2), mean over the episodes
    c: float  # c_i: collisions (the run's rule), mean over the episodes
    genome: Genome  # the robot's behaviours after its run (some may have been replaced)
    L: tuple[int, ...]
    time_s: float  # simulated seconds the run took
    uses: tuple[int, ...] = (0,) * N_ANTIGENS  # per antigen: control steps its behaviour acted (ga/controller.py)
    age: tuple[int, ...] = (0,) * N_ANTIGENS  # per antigen: control steps its behaviour existed
    completed: int = 0  # episodes that crossed the finish line


def evaluation_seeds(key: Sequence[int]) -> tuple[int, np.random.Generator]:
    """The simulator's seed and the controller's generator for one episode."""
    run_seed, *rest = key
    sim_ss, ctrl_ss = np.random.SeedSequence(int(run_seed), spawn_key=tuple(int(k) for k in rest)).spawn(2)
    return int(sim_ss.generate_state(1)[0]), np.random.default_rng(ctrl_ss)


def episode_key(key: Sequence[int], r: int, crn: bool = False) -> tuple[int, ...]:
    """The seed key of episode r of the evaluation with task key (run seed, generation, population, robot)."""
    base = (key[0], key[1], CRN) if crn else tuple(key)
    return (*base, r) if r or crn else base


def episode(robot, genome, L, key: Sequence[int], collision_rule: str, uses=None, age=None, on_step=None):
    """One episode of a GA robot from behaviours and L (and its counters: GAController); (Status, the
    controller after the run). on_step: as seeds.loop.run's."""
    sim_seed, rng = evaluation_seeds(key)
    controller = GAController(genome, rng, L, uses=uses, age=age)
    robot.reset(sim_seed)
    robot.supervisor.collision_rule = check_collision_rule(collision_rule)
    return run(robot, controller, on_step=on_step), controller


def evaluate(robot, task: dict) -> dict:
    """Run one robot through the course `repeats` times; the plain result (see Result)."""
    genome, L = genome_from_plain(task["genome"]), None
    uses = age = None
    t = c = time_s = 0.0
    completed = 0
    repeats = int(task.get("repeats", 1))
    for r in range(repeats):
        status, controller = episode(robot, genome, L, episode_key(task["key"], r, task.get("crn", False)),
                                     task.get("collision_rule", DEFAULT_COLLISION_RULE), uses, age)
        genome, L, uses, age = controller.behaviours, controller.L, controller.uses, controller.age
        t, c, time_s = t + status.t_i, c + status.collisions, time_s + status.time_s
        completed += bool(status.completed)
    return {"t": float(t / repeats), "c": c / repeats if repeats > 1 else int(c), "genome": genome_to_plain(genome),
            "L": list(L), "time_s": float(time_s), "uses": list(uses), "age": list(age), "completed": completed}


def result_from_plain(d: dict) -> Result:
    return Result(float(d["t"]), d["c"], genome_from_plain(d["genome"]), tuple(int(x) for x in d["L"]),
                  float(d["time_s"]), tuple(int(x) for x in d["uses"]), tuple(int(x) for x in d["age"]),
                  int(d["completed"]))


_ROBOT = None  # the worker's simulator


def _make_robot(world: str, engine: str):
    from sim.robot import SimRobot

    return SimRobot(world, seed=0, engine=engine)


def exit_with_parent() -> None:
    """In a pool worker: exit at once when the process that started the pool dies, even by SIGKILL.

    A forkserver worker is the forkserver's child, and the forkserver lives as long as any worker, so
    neither PR_SET_PDEATHSIG nor the pool's own queues end it: left alone it finishes its queued
    tasks and then waits forever. multiprocessing's parent sentinel (a pipe end whose other end only
    the parent holds) becomes readable when the parent is gone, on every platform and start method."""
    parent = multiprocessing.parent_process()
    if parent is None:
        return

    def watch() -> None:
        multiprocessing.connection.wait([parent.sentinel])
        os._exit(ORPHAN_EXIT)

    threading.Thread(target=watch, name="exit-with-parent", daemon=True).start()


def _init_worker(world: str, engine: str) -> None:
    global _ROBOT
    signal.signal(signal.SIGINT, signal.SIG_IGN)  # the parent handles Ctrl-C and shuts the pool down
    exit_with_parent()
    _ROBOT = _make_robot(world, engine)


def _work(task: dict) -> dict:
    return evaluate(_ROBOT, task)


_CLUSTER_ROBOTS: dict = {}  # on a Dask worker: one simulator per world text and engine


def _cluster_work(world: str, world_toml: str, engine: str, task: dict) -> dict:
    robot = _CLUSTER_ROBOTS.get((world_toml, engine))
    if robot is None:
        from sim.robot import SimRobot
        from sim.world import world_from_text

        robot = _CLUSTER_ROBOTS[world_toml, engine] = SimRobot(world_from_text(world_toml, world), seed=0, engine=engine)
    return evaluate(robot, task)


def dask_client(scheduler: str):
    """A Dask client of the scheduler at this address; UserError if Dask is missing or it cannot be reached."""
    try:
        from distributed import Client
    except ImportError:
        raise UserError("--scheduler needs Dask: pip install 'seedtool[cluster]'") from None
    try:
        return Client(scheduler, timeout=f"{SCHEDULER_TIMEOUT_S}s")
    except OSError as err:
        raise UserError(f"--scheduler {scheduler}: cannot reach the Dask scheduler ({err})") from None


class Evaluator:
    """Evaluates tasks on `workers` local processes (1: in this process) or, given a scheduler address,
    on a Dask cluster, in the named simulation engine (sim/engines.py); results in task order."""

    def __init__(self, world: str, workers: int, scheduler: str | None = None, engine: str = DEFAULT_ENGINE) -> None:
        self.world = world
        self.engine = engine
        self.workers = max(1, int(workers))
        self.scheduler = scheduler
        self._robot = None
        self._pool: ProcessPoolExecutor | None = None
        self._client = None
        self._world_toml = ""

    def __enter__(self) -> Evaluator:
        return self

    def __exit__(self, *exc) -> None:
        self.close(abort=exc[0] is not None)

    def map(self, tasks: Sequence[Task], on_result: Callable[[int], None] | None = None) -> list[Result]:
        plain = [t.plain() for t in tasks]
        out: list[dict | None] = [None] * len(plain)
        if self.scheduler is None and self.workers == 1:
            if self._robot is None:
                self._robot = _make_robot(self.world, self.engine)
            for i, task in enumerate(plain):
                out[i] = evaluate(self._robot, task)
                if on_result:
                    on_result(i)
            return [result_from_plain(d) for d in out]
        if self.scheduler is not None:
            from distributed import as_completed as completed

            client, text = self._dask()
            futures = {client.submit(_cluster_work, self.world, text, self.engine, task, pure=False): i for i, task in enumerate(plain)}
        else:
            completed = as_completed
            if self._pool is None:
                self._pool = ProcessPoolExecutor(self.workers, mp_context=multiprocessing.get_context(START_METHOD),
                                                 initializer=_init_worker, initargs=(self.world, self.engine))
            futures = {self._pool.submit(_work, task): i for i, task in enumerate(plain)}
        for future in completed(futures):
            i = futures[future]
            out[i] = future.result()
            if on_result:
                on_result(i)
        return [result_from_plain(d) for d in out]

    def _dask(self):
        if self._client is None:
            from seeds.files import read_bounded
            from sim.world import MAX_BYTES, resolve

            self._client = dask_client(self.scheduler)
            self._world_toml = read_bounded(resolve(self.world), MAX_BYTES).decode("utf-8")
        return self._client, self._world_toml

    def close(self, abort: bool = False) -> None:
        if self._client is not None:
            client, self._client = self._client, None
            client.close()
        if self._robot is not None:
            self._robot.close()
            self._robot = None
        if self._pool is not None:
            pool, self._pool = self._pool, None
            if abort:  # don't wait for running episodes: stop the workers now
                for process in list(getattr(pool, "_processes", {}).values()):
                    process.terminate()
            pool.shutdown(wait=not abort, cancel_futures=True)
