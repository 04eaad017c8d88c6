"""Simulation speed: simulated seconds per wall second of the full control loop (IR, camera, blob
finder, supervisor, dummies and the given controller), on one core and on all of them, for each of
the given engines in the same run, the two figures measured episode by episode in turn."""

from __future__ import annotations

import os
import time
from collections.abc import Callable, Sequence
from concurrent.futures import ProcessPoolExecutor
from multiprocessing import get_context

import numpy as np

from seeds.loop import Controller
from seeds.robot import IR_PERIOD_S

ControllerFactory = Callable[[np.random.Generator], Controller]  # picklable: the workers build their own


def _robot(world: str, engine: str, controller: ControllerFactory):
    """A simulator of the engine, its kernels loaded and its caches warm (loading is not simulation)."""
    from seeds.loop import run
    from sim.robot import SimRobot

    robot = SimRobot(world, engine=engine)
    run(robot, controller(np.random.default_rng(0)), max_time=1.0)
    return robot


def _episode(robot, controller: ControllerFactory, seed: int, seconds: float) -> tuple[float, float]:
    """(simulated s, wall s) of one episode from seed, up to `seconds`."""
    from seeds.loop import run

    robot.reset(seed)
    ctl = controller(np.random.default_rng(seed))
    start = time.perf_counter()
    status = run(robot, ctl, max_time=seconds)
    return status.time_s, time.perf_counter() - start


_warm = None  # a worker process's simulator (_start_worker)


def _start_worker(world: str, engine: str, controller: ControllerFactory) -> None:
    global _warm
    _warm = _robot(world, engine, controller)


def _pid() -> int:
    return os.getpid()


def _worker_episode(controller: ControllerFactory, seed: int, seconds: float) -> float:
    """A worker's episode on its warm simulator: the simulated seconds."""
    return _episode(_warm, controller, seed, seconds)[0]


def speed(world: str, engines: Sequence[str], controller: ControllerFactory, *, episodes: int = 4,
          seconds: float = 600.0, workers: int | None = None) -> list[dict]:
    """Speed factors of each engine: per core, one process running the engines' episodes in turn, and
    aggregate over `workers` processes (each running the same episode at once), seed by seed, the two
    interleaved so that a change in the machine's load falls on every engine and on both figures alike.
    With one worker the aggregate is the per-core figure itself (parallel efficiency 1 by construction)."""
    workers = workers or os.cpu_count() or 1
    robots = {e: _robot(world, e, controller) for e in engines}
    one = {e: [0.0, 0.0] for e in engines}
    many = {e: [0.0, 0.0] for e in engines}
    pools = {} if workers == 1 else {
        e: ProcessPoolExecutor(workers, mp_context=get_context("spawn"), initializer=_start_worker,
                               initargs=(world, e, controller)) for e in engines}
    try:
        for pool in pools.values():  # start-up (a process, its imports, the engine's loading) is not simulation
            started: set[int] = set()
            while len(started) < workers:
                started |= {job.result() for job in [pool.submit(_pid) for _ in range(workers)]}
        for seed in range(episodes):
            for e, robot in robots.items():
                s, w = _episode(robot, controller, seed, seconds)
                one[e][0] += s
                one[e][1] += w
            for e, pool in pools.items():
                start = time.perf_counter()
                jobs = [pool.submit(_worker_episode, controller, seed, seconds) for _ in range(workers)]
                many[e][0] += sum(j.result() for j in jobs)
                many[e][1] += time.perf_counter() - start
    finally:
        for robot in robots.values():
            robot.close()
        for pool in pools.values():
            pool.shutdown()
    out = []
    for e in engines:
        (sim_1, wall_1), per_core = one[e], one[e][0] / one[e][1]
        all_cores = per_core if workers == 1 else many[e][0] / many[e][1]
        out.append({
            "engine": e,
            "speed_factor_per_core": round(per_core, 1),
            "speed_factor_all_cores": round(all_cores, 1),
            "workers": workers,
            "parallel_efficiency": round(all_cores / (per_core * workers), 3),
            "us_per_control_step": round(wall_1 / (sim_1 / IR_PERIOD_S) * 1e6, 1),
        })
    return out
