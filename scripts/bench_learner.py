"""Benchmark: the cost of PPO's update alone, per env step, for learner settings beside Track-v1's.

Fills one rollout of 64 environments x 64 steps (Track-v1's observation and action sizes, random
observations: the update's cost does not depend on their values) and times ``PPO.train()`` for each
variant of torch threads, minibatch, epochs and hidden widths (every epoch runs: no target_kl), the
best of 3 updates. The first row is TrackerConfig's defaults; each other row changes one setting.

Usage: python scripts/bench_learner.py [--json out.json]
"""

from __future__ import annotations

import argparse
import json
import time
from dataclasses import dataclass

import gymnasium as gym
import numpy as np
import torch
from stable_baselines3 import PPO
from stable_baselines3.common.vec_env import DummyVecEnv

from hsn_sim.envs.tracking.config import TrackingConfig
from hsn_sim.envs.tracking.observations import observation_size
from hsn_sim.rl.train import TrackerConfig
from hsn_sim.sim.model import load_humanoid


@dataclass(frozen=True)
class Variant:
    threads: int
    batch_size: int
    n_epochs: int
    net_arch: tuple[int, ...]


class ShapedEnv(gym.Env):
    """Track-v1's spaces, nothing else: the learner's inputs without any physics."""

    def __init__(self, obs_size: int, act_size: int):
        self.observation_space = gym.spaces.Box(-np.inf, np.inf, (obs_size,), np.float32)
        self.action_space = gym.spaces.Box(-1.0, 1.0, (act_size,), np.float32)
        self.rng = np.random.default_rng(0)

    def reset(self, seed=None, options=None):
        return np.zeros(self.observation_space.shape, np.float32), {}

    def step(self, action):
        return self.rng.normal(size=self.observation_space.shape).astype(np.float32), 1.0, False, False, {}


def update_us_per_step(v: Variant, obs_size: int, act_size: int, config: TrackerConfig) -> float:
    torch.set_num_threads(v.threads)
    venv = DummyVecEnv([lambda: ShapedEnv(obs_size, act_size)] * config.n_envs)
    model = PPO(
        "MlpPolicy",
        venv,
        n_steps=config.n_steps,
        batch_size=v.batch_size,
        n_epochs=v.n_epochs,
        target_kl=None,
        policy_kwargs={"net_arch": {"pi": list(v.net_arch), "vf": list(v.net_arch)}},
        seed=0,
        verbose=0,
    )
    model.learn(config.n_envs * config.n_steps)  # one rollout in the buffer (and one update)
    seconds = []
    for _ in range(3):
        start = time.perf_counter()
        model.train()
        seconds.append(time.perf_counter() - start)
    return min(seconds) / (config.n_envs * config.n_steps) * 1e6


def main() -> None:
    parser = argparse.ArgumentParser()
    parser.add_argument("--json")
    args = parser.parse_args()
    c = TrackerConfig(motions="")
    obs_size = observation_size(TrackingConfig().observation)
    act_size = load_humanoid().model.nu
    default = Variant(c.threads, c.batch_size, c.n_epochs, tuple(c.net_arch))
    variants = [
        default,
        Variant(1, c.batch_size, c.n_epochs, tuple(c.net_arch)),
        Variant(c.threads, 2 * c.batch_size, c.n_epochs, tuple(c.net_arch)),
        Variant(c.threads, c.batch_size // 2, c.n_epochs, tuple(c.net_arch)),
        Variant(c.threads, c.batch_size, c.n_epochs // 2, tuple(c.net_arch)),
        Variant(c.threads, c.batch_size, c.n_epochs, (256, 256)),
    ]
    rows = []
    for v in variants:
        us = update_us_per_step(v, obs_size, act_size, c)
        rows.append({**v.__dict__, "net_arch": list(v.net_arch), "update_us_per_env_step": us})
        print(
            f"threads {v.threads}, minibatch {v.batch_size}, epochs {v.n_epochs}, net {list(v.net_arch)}: {us:.0f} us per env step"
        )
    if args.json:
        with open(args.json, "w") as f:
            json.dump({"observation": obs_size, "action": act_size, "rollout": c.n_envs * c.n_steps, "rows": rows}, f, indent=1)


if __name__ == "__main__":
    main()
