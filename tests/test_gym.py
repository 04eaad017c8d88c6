"""gymenv: the simulated e-puck as a Gymnasium environment, checked by Gymnasium's own env_checker and
against `seedtool run`'s loop on the same seed."""

from __future__ import annotations

import dataclasses
import math
import warnings
from pathlib import Path

import gymnasium as gym
import numpy as np
import pytest
from gymnasium.utils.env_checker import check_env

import gymenv
from gymenv.env import WHEEL_ACTION_SCALE, EPuckEnv, default_seeds, env_id
from seeds.behaviours import wheels
from seeds.loop import run
from seeds.reinforcement import score
from seeds.seedfile import load
from sim.robot import SimRobot
from sim.supervisor import TIME_LIMIT_S
from sim.world import WORLDS_DIR
from test_video import robot_at
from tiny_worlds import SEALED, reachable

IDS = gymenv.register_worlds()


def test_every_built_in_world_is_registered():
    assert set(IDS) == {env_id(p.stem) for p in WORLDS_DIR.glob("*.toml")} >= {
        "seedtool/EPuck-World1-v0", "seedtool/EPuck-World2-v0", "seedtool/EPuck-World3-v0", "seedtool/EPuck-Trap-v0"}
    env = gym.make("gymenv:seedtool/EPuck-Trap-v0")  # the module:id form imports the package first
    assert env.unwrapped.world.name == "trap"
    env.close()


@pytest.mark.parametrize("action", ["antibody", "wheels"])
@pytest.mark.parametrize("env_id", IDS)
def test_check_env_passes_without_a_warning(env_id, action):
    env = gym.make(env_id, action=action)
    try:
        with warnings.catch_warnings():
            warnings.simplefilter("error")  # the checker's advice (spaces, seeding, render, close) counts too
            check_env(env.unwrapped)
    finally:
        env.close()


def _episode(env, seed: int, steps: int) -> list:
    obs, info = env.reset(seed=seed)
    env.action_space.seed(seed)
    out = [(obs, info)]
    for _ in range(steps):
        out.append(env.step(env.action_space.sample()))
    return out


@pytest.mark.parametrize("action", ["antibody", "wheels"])
def test_the_same_seed_gives_the_same_episode_bit_for_bit(action):
    a, b = EPuckEnv("world2", action), EPuckEnv("world2", action)
    try:
        first = _episode(a, 11, 400)
        assert repr(_episode(a, 11, 400)) == repr(first)  # again, in the same env
        assert repr(_episode(b, 11, 400)) == repr(first)  # and in another
        assert repr(_episode(b, 12, 400)) != repr(first)
        a.reset(seed=3), b.reset(seed=3)
        follow_a, follow_b = a.reset(), b.reset()  # the next episode's seed comes from the generator seed 3 started
        assert repr(follow_a) == repr(follow_b) != repr(a.reset(seed=3))
    finally:
        a.close()
        b.close()


class FirstOfItsGroup:
    """A seeds.loop.Controller: always the first antibody of the present antigen's group."""

    def __init__(self, behaviours, rng):
        self.behaviours, self.rng = behaviours, rng

    def act(self, sensed, t):
        marker = sensed.marker
        return wheels(self.behaviours[5 * int(sensed.antigen)], None if marker is None else marker.x, self.rng)


def test_an_episode_is_the_run_seedtool_runs_on_that_seed():
    """The antibody action on seed 4 is the loop of `seedtool run --seed 4`: the same poses step by step,
    the same final Status, and a reward that is Table 4's score of every change of antigen."""
    behaviours = [ab.behaviour for g in load(default_seeds("world1")).antibodies for ab in g]
    robot = SimRobot("world1", seed=4)
    seen, poses = [], []
    status = run(robot, FirstOfItsGroup(behaviours, np.random.default_rng(4)), max_time=60,
                 on_step=lambda t, sensed, speeds: (seen.append(sensed), poses.append(robot.pose)))
    robot.close()
    env = EPuckEnv("world1")
    obs, info = env.reset(seed=4)
    env_poses, rewards = [env.robot.pose], []
    for _ in range(len(seen)):
        obs, reward, terminated, truncated, info = env.step(5 * obs["antigen"])
        rewards.append(reward)
        env_poses.append(env.robot.pose)
    env.close()
    assert env_poses[:-1] == poses and len(poses) == 313
    assert info["status"] == dataclasses.asdict(status)
    assert rewards[:-1] == [score(a, b) for a, b in zip(seen, seen[1:])]
    assert not terminated and not truncated


def test_termination_at_the_finish_and_truncation_at_the_time_limit(tmp_path):
    (tmp_path / "near.toml").write_text(reachable("near", finish_x=0.3))
    (tmp_path / "sealed.toml").write_text(SEALED)
    env = EPuckEnv(str(tmp_path / "near.toml"), action="wheels")
    env.reset(seed=0)
    for k in range(100):
        _, _, terminated, truncated, info = env.step(np.array([0.5, 0.5], np.float32))
        if terminated:
            break
    assert terminated and not truncated and info["status"]["completed"] and k < 30
    assert info["wheels"] == (0.5 * WHEEL_ACTION_SCALE, 0.5 * WHEEL_ACTION_SCALE)
    env.close()
    env = EPuckEnv(str(tmp_path / "sealed.toml"), action="wheels")
    env.reset(seed=0)
    steps = 0
    while True:
        steps += 1
        _, _, terminated, truncated, info = env.step(np.zeros(2, np.float32))
        if terminated or truncated:
            break
    assert truncated and not terminated and info["status"]["time_s"] >= TIME_LIMIT_S
    assert steps == math.ceil(TIME_LIMIT_S / 0.192)
    env.close()


def test_render_draws_the_robot_where_it_is():
    env = EPuckEnv("world1", render_mode="rgb_array")
    env.reset(seed=2)
    for _ in range(50):
        env.step(5)
    frame = env.render()
    assert frame.dtype == np.uint8 and frame.ndim == 3
    x, y, _ = env.robot.pose
    want = env._film.px(x, y)
    got = robot_at(np.ascontiguousarray(frame[..., ::-1]), want)  # the helper looks for BGR red
    assert got is not None and math.dist(got, want) < 1.0
    env.close()
    env.close()  # a second close is allowed


def test_bad_arguments_are_refused():
    with pytest.raises(ValueError, match="action 'both'"):
        EPuckEnv("world1", action="both")
    with pytest.raises(ValueError, match="render_mode 'human'"):
        EPuckEnv("world1", render_mode="human")


def test_the_documented_random_agent_runs_as_it_stands(capsys):
    doc = (Path(__file__).parent.parent / "docs" / "gym.md").read_text()
    example = doc.split("```python\n", 1)[1].split("```", 1)[0]
    exec(compile(example, "docs/gym.md", "exec"), {})
    out = capsys.readouterr().out
    assert out.startswith("random antibodies: return ") and "'done': True" in out


def test_an_action_outside_the_space_is_refused_naming_it():
    """Before, -1 ran antibody 39 (and info said -1) and 40 or 2**70 raised a bare IndexError."""
    env = EPuckEnv("world1")
    env.reset(seed=0)
    for bad in (-1, 40, 2**70, 3.5, "3", True, None, [1, 2]):
        with pytest.raises(ValueError, match=r"is not in the action space Discrete\(40\)"):
            env.step(bad)
    assert env.step(np.int64(39))[4]["antibody"] == 39 and env.step(0)[4]["antibody"] == 0
    env.close()
    env = EPuckEnv("world1", action="wheels")
    env.reset(seed=0)
    for bad in (np.array([np.nan, 0.0]), [1.0], [[1.0, 1.0]], "fast", np.array([np.inf, 1.0])):
        with pytest.raises(ValueError, match=r"is not in the action space Box\(-1.0, 1.0, \(2,\), float32\)"):
            env.step(bad)
    assert env.step([2.0, -0.5])[4]["wheels"] == (WHEEL_ACTION_SCALE, -0.5 * WHEEL_ACTION_SCALE)  # clipped
    env.close()


def test_step_before_reset_after_the_episode_and_after_close_raise_gymnasiums_errors(tmp_path):
    """Before: stepping past truncation kept simulating, and a step after close() surfaced pybullet's
    "Not connected to physics server"."""
    (tmp_path / "near.toml").write_text(reachable("near", finish_x=0.3))
    env = EPuckEnv(str(tmp_path / "near.toml"), action="wheels")
    with pytest.raises(gym.error.ResetNeeded, match="before reset"):
        env.step([0.5, 0.5])
    env.reset(seed=0)
    while not env.step([0.5, 0.5])[2]:
        pass
    t = env.robot.status().time_s
    with pytest.raises(gym.error.ResetNeeded, match="episode has ended"):
        env.step([0.5, 0.5])
    assert env.robot.status().time_s == t  # nothing simulated
    assert env.reset(seed=1)[1]["status"]["time_s"] == 0.0 and not env.step([0.5, 0.5])[2]
    env.close()
    for call in (lambda: env.step([0.5, 0.5]), lambda: env.reset(seed=0)):
        with pytest.raises(gym.error.ClosedEnvironmentError, match="after close"):
            call()
