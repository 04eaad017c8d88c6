"""A unit of an experiment (one GA run, one episode, one re-evaluation) and the seeds units derive.

Kept apart from the runner so that the modules defining units need not import the runner that
executes them (experiments/runner.py imports every unit kind's `run_unit`).
"""

from __future__ import annotations

from dataclasses import dataclass
from zlib import crc32

import numpy as np


@dataclass(frozen=True)
class Unit:
    key: str  # a relative path without suffix, unique in the experiment: "ga/world1/5x5/r03"
    spec: dict  # plain data; spec["kind"] picks the function that runs it
    cost: float = 1.0  # a rough relative duration: the costliest are submitted first


def derived_seed(seed: int, *labels: str | int) -> int:
    """A 32-bit seed for one unit: `SeedSequence(seed, spawn_key=labels)`, strings by CRC-32, so
    every unit gets a distinct, stable seed that depends only on the user's --seed and its labels."""
    key = tuple(crc32(x.encode()) if isinstance(x, str) else int(x) for x in labels)
    return int(np.random.SeedSequence(int(seed), spawn_key=key).generate_state(1)[0])
