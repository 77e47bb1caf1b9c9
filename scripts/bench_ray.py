"""Benchmark: Ray rollouts against the local batched env on this machine, in one run, and a projection
to clusters from the measured figures.

Measures (random actions in [-0.3, 0.3], the same sequence for both; Track-v1's default task):
  - env steps/s of the local BatchedTrackingEnv of 2N humanoids with 2 physics threads (a local run's
    default), and of a RayVecEnv of 2 workers x N (one core, one physics thread each) on a local Ray
    of 2 CPUs, alternated over ``--rounds`` rounds so that other load on the machine affects both alike;
  - the transport cost: per-step round trips to 2 workers that return a step's payload as a worker
    does (N observations in pieces of under 100 kB, rewards, dones) without stepping anything, per env;
  - the learner: PPO's update (TrackerConfig's defaults, every epoch: target_kl off) per million samples,
    and its policy's forward pass per sample (the driver's inference while collecting), torch with one
    thread as training runs.
The projection: nodes x cores x (Ray env steps/s per worker core measured here) for the sampling rate
S; the driver's cost per sample c = update + inference + transport; synchronous PPO runs at
1 / (1/S + c) and is learner-bound once S > 1/c.
Usage: python scripts/bench_ray.py [--n-envs 64] [--steps 150] [--rounds 2] [--json docs/bench_ray.json]
"""

from __future__ import annotations

import argparse
import json
import os
import platform
import time

import numpy as np
import torch

from hsn_sim.envs.tracking import BatchedTrackingEnv, TrackingConfig
from hsn_sim.envs.tracking.motions import ReferenceBank
from hsn_sim.envs.tracking.references import packaged_library
from hsn_sim.rl import ray_env

WORKERS = 2


def steps_per_second(env, actions: np.ndarray) -> float:
    env.seed(0)
    env.reset()
    env.step(actions[0])  # warm-up (a Ray rollout's first step also takes the snapshots)
    start = time.perf_counter()
    for a in actions[1:]:
        env.step(a)
    return (len(actions) - 1) * env.num_envs / (time.perf_counter() - start)


class EchoWorker:
    """Returns what a worker's step returns (``EnvWorker.step``), of the same shapes, stepping nothing."""

    def __init__(self, n: int, obs_size: int):
        obs = np.zeros((n, obs_size), np.float32)
        self.out = ((np.zeros(n, np.float32), np.zeros(n, bool), {}, []), *np.array_split(obs, ray_env.obs_chunks(n, obs_size)))

    def step(self, actions: np.ndarray):
        return self.out


def transport_us_per_env(ray, n: int, obs_size: int, steps: int = 300) -> float:
    workers = [ray.remote(num_cpus=1)(EchoWorker).remote(n, obs_size) for _ in range(WORKERS)]
    actions = np.zeros((WORKERS * n, 35), np.float32)
    returns = 1 + ray_env.obs_chunks(n, obs_size)

    def step():
        refs = [w.step.options(num_returns=returns).remote(actions[k * n : (k + 1) * n].copy()) for k, w in enumerate(workers)]
        return [np.concatenate(ray.get(r)[1:]) for r in refs]

    step()
    start = time.perf_counter()
    for _ in range(steps):
        step()
    seconds = (time.perf_counter() - start) / steps
    for w in workers:
        ray.kill(w)
    return seconds / (WORKERS * n) * 1e6


def learner(bank: ReferenceBank, repeats: int = 3) -> dict:
    """PPO's update per million samples and the policy's forward pass per sample."""
    import tempfile
    from pathlib import Path

    from stable_baselines3.common.vec_env import VecMonitor, VecNormalize

    from hsn_sim.rl.train import TrackerConfig, new_model

    torch.set_num_threads(1)
    config = TrackerConfig(motions="", target_kl=None)
    envs = BatchedTrackingEnv(bank, config.n_envs, config.tracking, threads=config.threads)
    envs.seed(0)
    with tempfile.TemporaryDirectory() as tmp:
        model = new_model(VecNormalize(VecMonitor(envs), norm_reward=False), config, Path(tmp))
        model.learn(config.n_steps * config.n_envs)  # one rollout and update: a full buffer
        samples = config.n_steps * config.n_envs
        times = []
        for _ in range(repeats):
            start = time.perf_counter()
            model.train()
            times.append(time.perf_counter() - start)
        obs = torch.as_tensor(model.rollout_buffer.observations[: WORKERS * 32].reshape(-1, envs.observation_space.shape[0]))
        with torch.no_grad():
            model.policy(obs)
            start = time.perf_counter()
            for _ in range(50):
                model.policy(obs)
            forward = (time.perf_counter() - start) / 50 / len(obs)
    envs.close()
    update = float(np.median(times)) / samples
    return {
        "update_seconds_per_million_samples": update * 1e6,
        "forward_us_per_sample": forward * 1e6,
        "buffer_samples": samples,
        "settings": {k: getattr(config, k) for k in ("n_envs", "n_steps", "batch_size", "n_epochs", "net_arch")},
    }


def projection(per_core: float, driver_us: float, cores_per_node: int = 16) -> dict:
    c = driver_us * 1e-6
    out = {"learner_bound_above_steps_per_s": 1 / c, "learner_bound_above_nodes": 1 / c / (cores_per_node * per_core)}
    for nodes in (8, 64):
        sampling = nodes * cores_per_node * per_core
        ppo = 1 / (1 / sampling + c)
        out[f"{nodes}_nodes"] = {
            "sampling_steps_per_s": sampling,
            "hours_to_1e9_sampling_only": 1e9 / sampling / 3600,
            "ppo_steps_per_s": ppo,
            "hours_to_1e9_with_this_learner": 1e9 / ppo / 3600,
            "arithmetic": f"S = {nodes} x {cores_per_node} x {per_core:.1f} = {sampling:.0f} steps/s; "
            f"1e9 / S = {1e9 / sampling / 3600:.2f} h; with c = {driver_us:.1f} us/sample: "
            f"1 / (1/S + c) = {ppo:.0f} steps/s, 1e9 / that = {1e9 / ppo / 3600:.2f} h",
        }
    return out


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    parser.add_argument("--n-envs", type=int, default=64, help="environments per Ray worker (the local env has twice as many)")
    parser.add_argument("--steps", type=int, default=150, help="steps per measurement")
    parser.add_argument("--rounds", type=int, default=2)
    parser.add_argument("--json", help="write the results here")
    args = parser.parse_args()
    config = TrackingConfig()
    bank = ReferenceBank(packaged_library(), config.physics.control_hz)
    n = args.n_envs
    actions = np.random.default_rng(0).uniform(-0.3, 0.3, (args.steps + 1, WORKERS * n, 35)).astype(np.float32)
    ray = ray_env.connect("local", num_cpus=WORKERS, object_store_memory=300 * 2**20)
    local_rates, ray_rates = [], []
    try:
        remote = ray_env.RayVecEnv(bank, config, WORKERS, n, threads=1, rollout_steps=64)
        local = BatchedTrackingEnv(bank, WORKERS * n, config, threads=2)
        for r in range(args.rounds):
            local_rates.append(steps_per_second(local, actions))
            ray_rates.append(steps_per_second(remote, actions))
            print(f"round {r}: local {local_rates[-1]:.0f} env steps/s, Ray {ray_rates[-1]:.0f} env steps/s", flush=True)
        remote.close()
        local.close()
        obs_size = local.observation_space.shape[0]
        transport = transport_us_per_env(ray, n, obs_size)
        transport_1 = transport_us_per_env(ray, 1, obs_size)
    finally:
        ray.shutdown()
    learn = learner(bank)
    local_rate, ray_rate = float(np.mean(local_rates)), float(np.mean(ray_rates))
    per_core = ray_rate / WORKERS
    driver_us = learn["update_seconds_per_million_samples"] + learn["forward_us_per_sample"] + transport
    out = {
        "machine": {"cpus": 2, "python": platform.python_version(), "torch": torch.__version__, "ray": ray.__version__},
        "note": "local and Ray alternate in one run, so the ratio holds on a busy machine too; the machine's load "
        f"average at the start was {os.getloadavg()[0]:.2f}",
        "n_envs": {"local": WORKERS * n, "ray": f"{WORKERS} x {n}"},
        "local_env_steps_per_s": local_rate,
        "ray_env_steps_per_s": ray_rate,
        "ray_over_local": ray_rate / local_rate,
        "rounds": {"local": local_rates, "ray": ray_rates},
        "transport_us_per_env_step": transport,
        "transport_us_per_env_step_1_env_per_worker": transport_1,
        "learner": learn,
        "driver_us_per_sample": driver_us,
        "projection_16_core_nodes": projection(per_core, driver_us),
    }
    text = json.dumps(out, indent=2)
    print(text)
    if args.json:
        with open(args.json, "w") as f:
            f.write(text + "\n")


if __name__ == "__main__":
    main()
