"""ConcatVecEnv: several VecEnvs as one, in order, each resetting its own done environments."""

from __future__ import annotations

import gymnasium as gym
import numpy as np
import pytest
from stable_baselines3.common.vec_env import DummyVecEnv

from hsn_sim.rl.vec_concat import ConcatVecEnv


class Counter(gym.Env):
    """Observation [tag, steps taken]; reward = the action; done after ``length`` steps (truncated)."""

    observation_space = gym.spaces.Box(-np.inf, np.inf, shape=(2,), dtype=np.float32)
    action_space = gym.spaces.Box(-1.0, 1.0, shape=(1,), dtype=np.float32)

    def __init__(self, tag: float, length: int):
        self.tag, self.length, self.steps, self.seeds = tag, length, 0, []

    def reset(self, *, seed=None, options=None):
        super().reset(seed=seed)
        self.seeds.append(seed)
        self.steps = 0
        return np.array([self.tag, 0.0], np.float32), {}

    def step(self, action):
        self.steps += 1
        obs = np.array([self.tag, self.steps], np.float32)
        return obs, float(action[0]), False, self.steps >= self.length, {}


def test_environments_keep_their_order_rewards_and_automatic_resets():
    a = DummyVecEnv([lambda: Counter(1.0, 3), lambda: Counter(2.0, 3)])
    b = DummyVecEnv([lambda: Counter(3.0, 2)])
    env = ConcatVecEnv([a, b])
    assert env.num_envs == 3
    assert env.seed(10) == [10, 11, 12]
    obs = env.reset()
    np.testing.assert_array_equal(obs, [[1, 0], [2, 0], [3, 0]])
    assert env.get_attr("seeds") == [[10], [11], [12]]
    env.step(np.array([[0.1], [0.2], [0.3]], np.float32))
    obs, rewards, dones, infos = env.step(np.array([[0.1], [0.2], [0.3]], np.float32))
    np.testing.assert_allclose(rewards, [0.1, 0.2, 0.3])
    assert dones.tolist() == [False, False, True]  # the third ends after 2 steps and is reset
    np.testing.assert_array_equal(obs, [[1, 2], [2, 2], [3, 0]])
    np.testing.assert_array_equal(infos[2]["terminal_observation"], [3, 2])
    assert infos[2]["TimeLimit.truncated"] and "terminal_observation" not in infos[0]


def test_indices_reach_the_right_part():
    env = ConcatVecEnv([DummyVecEnv([lambda: Counter(1.0, 3)] * 2), DummyVecEnv([lambda: Counter(3.0, 2)] * 2)])
    env.set_attr("length", 9, indices=[1, 2])
    assert env.get_attr("length") == [3, 9, 9, 2]
    assert env.get_attr("tag", indices=3) == [3.0]
    assert env.env_method("reset", indices=[0, 3])[1][0][0] == 3.0
    assert env.env_is_wrapped(gym.Wrapper) == [False] * 4
    with pytest.raises(IndexError, match="environment 4 of 4"):
        env.get_attr("tag", indices=[4])


def test_parts_of_other_spaces_are_refused():
    class Wide(Counter):
        observation_space = gym.spaces.Box(-np.inf, np.inf, shape=(3,), dtype=np.float32)

    with pytest.raises(ValueError, match="part 1 has observation"):
        ConcatVecEnv([DummyVecEnv([lambda: Counter(1.0, 3)]), DummyVecEnv([lambda: Wide(1.0, 3)])])
