"""Benchmark: the tracking environment and PPO training, beside their references, in one run.

Measures (one process, torch with one thread):
  - raw mj_step rate of the hsn_sim humanoid and of gymnasium's Humanoid-v5,
  - Track-v0 env steps/s with random actions, split into physics time and the env's own Python time,
  - SB3 PPO training env steps/s on Track-v0 and on Humanoid-v5 with the same network, n_envs and threads.
Usage: python scripts/bench_env.py [--library LIB.npz] [--ppo-steps N] [--json out.json]
"""

from __future__ import annotations

import argparse
import json
import time

import gymnasium as gym
import mujoco
import torch

import hsn_sim  # noqa: F401
from hsn_sim.envs.library import MotionLibrary
from hsn_sim.io.load import load_motion
from hsn_sim.paths import data_dir


def raw_steps_per_second(model: mujoco.MjModel, seconds: float = 3.0) -> float:
    data = mujoco.MjData(model)
    mujoco.mj_resetData(model, data)
    n, start = 0, time.perf_counter()
    while time.perf_counter() - start < seconds:
        mujoco.mj_step(model, data, nstep=100)
        n += 100
    return n / (time.perf_counter() - start)


def env_rate(env: gym.Env, steps: int = 3000) -> float:
    env.reset(seed=0)
    env.action_space.seed(0)
    start = time.perf_counter()
    for _ in range(steps):
        _, _, term, trunc, _ = env.step(env.action_space.sample())
        if term or trunc:
            env.reset()
    return steps / (time.perf_counter() - start)


def ppo_rate(make, steps: int, net_arch) -> float:
    from stable_baselines3 import PPO
    from stable_baselines3.common.vec_env import DummyVecEnv, VecNormalize

    venv = VecNormalize(DummyVecEnv([make, make]), norm_reward=False)
    model = PPO(
        "MlpPolicy", venv, n_steps=2048, batch_size=1024, n_epochs=4, policy_kwargs={"net_arch": net_arch}, seed=0, verbose=0
    )
    model.learn(4096)  # warm-up: first rollout and update
    start = time.perf_counter()
    model.learn(steps, reset_num_timesteps=False)
    return steps / (time.perf_counter() - start)


def main() -> None:
    parser = argparse.ArgumentParser()
    parser.add_argument("--library", help="MotionLibrary .npz (default: a Bandai-Namco walk from $HSN_SIM_DATA)")
    parser.add_argument("--ppo-steps", type=int, default=16384)
    parser.add_argument("--json")
    args = parser.parse_args()
    torch.set_num_threads(1)
    if args.library:
        library = MotionLibrary.load(args.library)
    else:
        library = MotionLibrary.from_motions([load_motion(data_dir() / "bandai-namco-1/data/dataset-1_walk_normal_001.bvh")])
    track = gym.make("hsn_sim/Track-v0", motions=library)
    ref = gym.make("Humanoid-v5")
    out = {}
    sub = track.unwrapped.substeps
    out["raw_mj_step_hsn_humanoid"] = raw_steps_per_second(track.unwrapped.model)
    out["raw_mj_step_humanoid_v5"] = raw_steps_per_second(ref.unwrapped.model)
    out["env_steps_track_v0"] = env_rate(track)
    out["env_steps_humanoid_v5"] = env_rate(ref)
    physics = sub / out["raw_mj_step_hsn_humanoid"]
    total = 1.0 / out["env_steps_track_v0"]
    out["track_v0_physics_ms_per_step"] = physics * 1000
    out["track_v0_python_ms_per_step"] = (total - physics) * 1000
    net = [512, 256]
    out["ppo_steps_track_v0"] = ppo_rate(lambda: gym.make("hsn_sim/Track-v0", motions=library), args.ppo_steps, net)
    out["ppo_steps_humanoid_v5"] = ppo_rate(lambda: gym.make("Humanoid-v5"), args.ppo_steps, net)
    out["ppo_ratio_track_over_humanoid_v5"] = out["ppo_steps_track_v0"] / out["ppo_steps_humanoid_v5"]
    for k, v in out.items():
        print(f"{k:36s} {v:10.3f}")
    if args.json:
        with open(args.json, "w") as f:
            json.dump(out, f, indent=1)


if __name__ == "__main__":
    main()
