"""`EPuckEnv`: the simulated e-puck of `seedtool run` as a Gymnasium environment (docs/gym.md).

One step is one control period (IR_PERIOD_S) with section 4.2's sensing schedule (seeds.loop.Senses).
Observation: the 8 raw IR values, the marker as the camera last saw it ([x, size], [0, 0] when unseen)
and the antigen (Table 1). Action, by `action=`: "antibody", the index of one of the seed file's 40
antibodies, whose behaviour drives this step (Table 2's wheel programs, seeds.behaviours.wheels); or
"wheels", both wheel speeds in [-1, 1] of WHEEL_ACTION_SCALE. Reward: Table 4's score of the change
from the last antigen to this one (seeds.reinforcement.score). Terminated at the finish line, truncated
at the supervisor's 1250 s limit; `info["status"]` is the supervisor's Status.

Actions outside the action space are refused (ValueError naming it); step() before reset(), or after the
episode ended until the next reset(), raises Gymnasium's ResetNeeded, and after close() its
ClosedEnvironmentError.

Seeding: reset(seed=s) runs the episode `seedtool run --seed s` runs, the sim from s and the wheel
programs' draws from numpy.random.default_rng(s); reset() without a seed draws the next episode's seed
from the generator the last seed started.
"""

from __future__ import annotations

import dataclasses
from pathlib import Path

import cv2
import gymnasium as gym
import numpy as np
from gymnasium import spaces
from gymnasium.error import ClosedEnvironmentError, ResetNeeded

from seeds.antigens import N_ANTIGENS
from seeds.behaviours import wheels
from seeds.loop import Senses, step_record
from seeds.reinforcement import score
from seeds.robot import IR_PERIOD_S, MAX_WHEEL_SPEED, N_IR
from seeds.seedfile import ANTIBODIES_PER_ANTIGEN
from sim.epuck import IR_MAX
from sim.robot import SimRobot
from sim.world import WORLDS_DIR, load_world

ACTIONS = ("antibody", "wheels")
WHEEL_ACTION_SCALE = MAX_WHEEL_SPEED  # our choice: a "wheels" action of 1 is the e-puck's top speed (1000 steps/s)
EPISODE_SEEDS = 1 << 63  # reset() without a seed draws the episode's seed below this (seeds.MAX_SEED + 1)


def env_id(world: str) -> str:
    """The registered id of a built-in world's environment: world1 -> seedtool/EPuck-World1-v0."""
    return f"seedtool/EPuck-{world[:1].upper()}{world[1:]}-v0"


def register_worlds() -> list[str]:
    """Register an environment for every built-in world (sim/worlds/*.toml); their ids."""
    ids = []
    for path in sorted(WORLDS_DIR.glob("*.toml")):
        ids.append(env_id(path.stem))
        if ids[-1] not in gym.registry:
            gym.register(ids[-1], entry_point="gymenv.env:EPuckEnv", kwargs={"world": path.stem})
    return ids


def default_seeds(world: str) -> Path:
    """The world's shipped reference seeds, else World 1's (as `seedtool experiment adapt` runs the trap)."""
    from ais_runtime.controllers import reference_seeds

    own = reference_seeds(world)
    return own if own.is_file() else reference_seeds("world1")


class EPuckEnv(gym.Env):
    """The simulated e-puck in a world (a built-in name or a .toml file)."""

    metadata = {"render_modes": ["rgb_array"], "render_fps": 1 / IR_PERIOD_S}

    def __init__(self, world: str = "world1", action: str = "antibody", seeds: str | Path | None = None,
                 render_mode: str | None = None, engine: str | None = None):
        if action not in ACTIONS:
            raise ValueError(f"action {action!r}: expected one of {', '.join(ACTIONS)}")
        if render_mode not in (None, *self.metadata["render_modes"]):
            raise ValueError(f"render_mode {render_mode!r}: expected None or rgb_array")
        self.world = load_world(world)
        self.action, self.render_mode = action, render_mode
        self.behaviours = None
        if action == "antibody":
            from seeds.seedfile import load

            groups = load(seeds if seeds is not None else default_seeds(self.world.name)).antibodies
            self.behaviours = [ab.behaviour for group in groups for ab in group]
            self.action_space = spaces.Discrete(len(self.behaviours))
        else:
            self.action_space = spaces.Box(-1.0, 1.0, (2,), np.float32)
        self.observation_space = spaces.Dict({
            "ir": spaces.Box(0.0, float(IR_MAX), (N_IR,), np.float32),
            "marker": spaces.Box(np.array([-1.0, 0.0], np.float32), np.array([1.0, 1.0], np.float32)),
            "antigen": spaces.Discrete(N_ANTIGENS),
        })
        self.robot = SimRobot(self.world, engine=engine)  # engine: sim/engines.py's (None: the default)
        self._closed = False
        self._ended: bool | None = None  # None: never reset; True: terminated or truncated since
        self._film = None

    def reset(self, *, seed: int | None = None, options: dict | None = None):
        if self._closed:
            raise ClosedEnvironmentError("EPuckEnv: reset() after close()")
        super().reset(seed=seed)
        episode = seed if seed is not None else int(self.np_random.integers(EPISODE_SEEDS))
        self.robot.reset(episode)
        self._rng = np.random.default_rng(episode)  # the controller's generator of `seedtool run --seed`
        self._senses = Senses()
        self._obs, self._sensed = self._senses.sense(self.robot)
        self._speeds, self._chosen = (0.0, 0.0), None
        if self.render_mode is not None:
            from sim.video import Film

            self._film = Film(self.world, f"{self.world.name} | gymnasium {self.action} | seed {episode}")
            self._film.frame(self._record(), draw=False)
        self._ended = False
        return self._observation(), self._info(self.robot.status())

    def step(self, action):
        if self._closed:
            raise ClosedEnvironmentError("EPuckEnv: step() after close()")
        if self._ended is None:
            raise ResetNeeded("EPuckEnv: step() before reset()")
        if self._ended:
            raise ResetNeeded("EPuckEnv: the episode has ended (terminated or truncated); call reset() first")
        marker = self._sensed.marker
        if self.behaviours is not None:
            self._chosen = self._antibody(action)
            speeds = wheels(self.behaviours[self._chosen], None if marker is None else marker.x, self._rng)
        else:
            left, right = np.clip(self._wheels(action), -1.0, 1.0) * WHEEL_ACTION_SCALE
            speeds = (float(left), float(right))
        self._speeds = speeds
        self.robot.drive(*speeds)
        self.robot.step()
        status = self.robot.status()
        before = self._sensed
        self._obs, self._sensed = self._senses.sense(self.robot)
        if self._film is not None:
            self._film.frame(self._record(), draw=False)
        self._ended = status.done
        return (self._observation(), float(score(before, self._sensed)), status.completed,
                status.done and not status.completed, self._info(status))

    def _antibody(self, action) -> int:
        """An antibody action, checked: an index the action space holds (a bool is not one)."""
        if isinstance(action, bool | np.bool_) or not self.action_space.contains(action):
            raise ValueError(f"action {action!r} is not in the action space {self.action_space} "
                             f"(an antibody index 0-{self.action_space.n - 1})")
        return int(action)

    def _wheels(self, action) -> np.ndarray:
        """A wheels action as two finite numbers (then clipped to the box, as documented)."""
        try:
            speeds = np.asarray(action, np.float64)
        except (TypeError, ValueError):
            speeds = None
        if speeds is None or speeds.shape != (2,) or not np.isfinite(speeds).all():
            raise ValueError(f"action {action!r} is not in the action space {self.action_space} "
                             "(two finite wheel speeds, clipped to [-1, 1])")
        return speeds

    def _observation(self) -> dict:
        s = self._sensed
        marker = (0.0, 0.0) if s.marker is None else (s.marker.x, s.marker.size)
        return {"ir": np.array(s.prox, np.float32), "marker": np.array(marker, np.float32), "antigen": int(s.antigen)}

    def _info(self, status) -> dict:
        return {"status": dataclasses.asdict(status), "t": self._obs.t, "wheels": self._speeds, "antibody": self._chosen}

    def _record(self) -> dict:
        record = step_record(self._obs.t, self._sensed, self._speeds, self.robot.poses, self.robot.status())
        if self._chosen is not None:
            record["chosen"] = list(divmod(self._chosen, ANTIBODIES_PER_ANTIGEN))
            record["behaviour"] = str(self.behaviours[self._chosen])
        return record

    def render(self):
        """rgb_array: the frame `seedtool replay` would draw of this step (H x W x 3 uint8, RGB)."""
        if self._film is None:
            return None
        return cv2.cvtColor(self._film.frame(self._record()), cv2.COLOR_BGR2RGB)

    def close(self) -> None:
        if not self._closed:
            self._closed = True
            self.robot.close()
