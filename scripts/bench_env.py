"""Benchmark: the tracking environments and PPO training on them, beside their references, in one run.

Measures (one process; torch with one thread, as Track-v0 trains, except in Track-v1's PPO updates, which
take TrackerConfig.threads as its training does):
  - raw mj_step rate of the hsn_sim humanoid and of gymnasium's Humanoid-v5,
  - Track-v0 env steps/s with random actions (one env), split into physics and the env's own Python,
  - the batched Track-v1 env (N humanoids, physics threads) steps/s with random actions, split the same way,
  - SB3 PPO training env steps/s: Track-v0 on DummyVecEnv x 2 with its training settings, gymnasium's
    Humanoid-v5 the same way with the same network, and Track-v1's batched env with its training
    settings (TrackerConfig's defaults), split per env step into physics, env Python and learner;
    Track-v0 once more with Track-v1's update threads, so that the ratio is also read at equal threads.
The references are the packaged clips (no data needed) unless --library is given.
  With --net-arch W1,W2 (repeatable), Track-v1's PPO again with those hidden widths.
  With --loop N, N ControlTrack-v1 environments (the controller's loop, as training runs them: the
    cache's memory bank, each plan through the style model in a random style, zero actions) stepped
    as DummyVecEnv, split per env step into the tracking env's step, the planner and the rest.
Usage: python scripts/bench_env.py [--library LIB.npz] [--n-envs 64] [--ppo-steps N] [--net-arch 1024,512] [--loop 16]
       [--json out.json]
"""

from __future__ import annotations

import argparse
import json
import time

import gymnasium as gym
import mujoco
import numpy as np
import torch

import hsn_sim  # noqa: F401
from hsn_sim.commands.common import widths_arg
from hsn_sim.envs.library import MotionLibrary
from hsn_sim.envs.tracking import BatchedTrackingEnv, TrackingConfig
from hsn_sim.envs.tracking.references import packaged_library
from hsn_sim.rl.train import UpdateThreads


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


class Clock:
    """Wall time spent in the methods ``names`` of ``owner``: an object (its calls) or a class (every
    instance's calls), e.g. a batched env's ``run_physics`` (the thread pool's work, seen from the caller)
    or a VecEnv's ``step_wait`` and ``reset`` (everything but the learner)."""

    def __init__(self, owner, *names: str):
        self.seconds = 0.0
        for name in names:
            original = getattr(owner, name)

            def timed(*a, original=original, **k):
                t = time.perf_counter()
                out = original(*a, **k)
                self.seconds += time.perf_counter() - t
                return out

            setattr(owner, name, timed)


def batched_rate(library: MotionLibrary, n_envs: int, steps: int) -> dict:
    venv = BatchedTrackingEnv(library, n_envs, TrackingConfig(), threads=2)
    venv.seed(0)
    venv.reset()
    clock = Clock(venv.batch, "run_physics")
    rng = np.random.default_rng(0)
    batches = max(steps // n_envs, 1)
    start = time.perf_counter()
    for _ in range(batches):
        venv.step(rng.uniform(-1, 1, (n_envs, 35)).astype(np.float32))
    total = time.perf_counter() - start
    env_steps = batches * n_envs
    return {
        "steps_per_s": env_steps / total,
        "physics_us_per_step": clock.seconds / env_steps * 1e6,
        "python_us_per_step": (total - clock.seconds) / env_steps * 1e6,
    }


def ppo_v0_style(make, steps: int, net_arch, update_threads: int = 1) -> float:
    """Track-v0's training settings (n_steps 2048, batch 512, 5 epochs) on DummyVecEnv x 2, torch with
    ``update_threads`` in PPO's updates."""
    from stable_baselines3 import PPO
    from stable_baselines3.common.vec_env import DummyVecEnv, VecNormalize

    venv = VecNormalize(DummyVecEnv([make, make]), norm_reward=False)
    model = PPO(
        "MlpPolicy", venv, n_steps=2048, batch_size=512, n_epochs=5, policy_kwargs={"net_arch": net_arch}, seed=0, verbose=0
    )
    threads = UpdateThreads(update_threads)
    model.learn(4096, callback=threads)  # warm-up: first rollout and update
    start = time.perf_counter()
    model.learn(steps, reset_num_timesteps=False, callback=threads)
    return steps / (time.perf_counter() - start)


def ppo_v1(library: MotionLibrary, n_envs: int, steps: int, net_arch: list[int] | None = None) -> dict:
    """Track-v1's training settings (TrackerConfig's defaults, or another network) on the batched env."""
    from stable_baselines3 import PPO
    from stable_baselines3.common.vec_env import VecMonitor, VecNormalize

    from hsn_sim.rl.train import TrackerConfig

    c = TrackerConfig(motions="", n_envs=n_envs, **({"net_arch": net_arch} if net_arch else {}))
    inner = BatchedTrackingEnv(library, n_envs, c.tracking, threads=c.threads)
    inner.seed(0)
    physics = Clock(inner.batch, "run_physics")
    env = Clock(inner, "step_wait", "reset")
    venv = VecNormalize(VecMonitor(inner), norm_reward=False, gamma=c.gamma)
    model = PPO(
        "MlpPolicy",
        venv,
        learning_rate=c.learning_rate,
        n_steps=c.n_steps,
        batch_size=c.batch_size,
        n_epochs=c.n_epochs,
        gamma=c.gamma,
        target_kl=None,  # every epoch runs: the learner's full cost
        policy_kwargs={"net_arch": {"pi": c.net_arch, "vf": c.net_arch}, "log_std_init": c.log_std_init},
        seed=0,
        verbose=0,
    )
    threads = UpdateThreads(c.threads)
    model.learn(2 * c.n_steps * n_envs, callback=threads)  # warm-up
    physics.seconds = env.seconds = 0.0
    start = time.perf_counter()
    model.learn(steps, reset_num_timesteps=False, callback=threads)
    total = time.perf_counter() - start
    done = model.num_timesteps - 2 * c.n_steps * n_envs
    return {
        "steps_per_s": done / total,
        "physics_us_per_step": physics.seconds / done * 1e6,
        "env_python_us_per_step": (env.seconds - physics.seconds) / done * 1e6,
        "learner_us_per_step": (total - env.seconds) / done * 1e6,
        "settings": {k: getattr(c, k) for k in ("n_envs", "n_steps", "batch_size", "n_epochs", "net_arch", "threads")},
    }


def loop_rate(n_envs: int, steps: int) -> dict:
    """ControlTrack-v1 x ``n_envs`` on DummyVecEnv with zero actions (PD on the controller's reference)."""
    from stable_baselines3.common.vec_env import DummyVecEnv

    from hsn_sim.controller.env import control_track_v1
    from hsn_sim.controller.loop import Controller
    from hsn_sim.controller.setup import controller_generator
    from hsn_sim.envs.tracking.env import TrackingEnv
    from hsn_sim.generator.style import default_style_model
    from hsn_sim.paths import cache_dir

    generator = controller_generator(cache_dir(), default_style_model())
    venv = DummyVecEnv([lambda: control_track_v1(generator, TrackingConfig(), style="random")] * n_envs)
    venv.seed(0)
    venv.reset()
    tracking, planning = Clock(TrackingEnv, "step"), Clock(Controller, "_fill")
    batches = max(steps // n_envs, 1)
    start = time.perf_counter()
    for _ in range(batches):
        venv.step(np.zeros((n_envs, 35), dtype=np.float32))
    total = time.perf_counter() - start
    env_steps = batches * n_envs
    return {
        "n_envs": n_envs,
        "steps_per_s": env_steps / total,
        "tracking_env_us_per_step": tracking.seconds / env_steps * 1e6,
        "planning_us_per_step": planning.seconds / env_steps * 1e6,
        "rest_us_per_step": (total - tracking.seconds - planning.seconds) / env_steps * 1e6,
    }


def main() -> None:
    parser = argparse.ArgumentParser()
    parser.add_argument("--library", help="MotionLibrary .npz (default: the packaged clips)")
    parser.add_argument("--n-envs", type=int, default=64)
    parser.add_argument("--ppo-steps", type=int, default=32768)
    parser.add_argument("--json")
    parser.add_argument(
        "--net-arch",
        type=widths_arg,
        action="append",
        default=[],
        help="also Track-v1 PPO with these hidden widths, e.g. 1024,512",
    )
    parser.add_argument("--loop", type=int, metavar="N", help="also N environments of the controller's loop")
    args = parser.parse_args()
    torch.set_num_threads(1)
    library = MotionLibrary.load(args.library) if args.library else packaged_library()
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
    out["batched_v1_random_actions"] = batched_rate(library, args.n_envs, 16384)
    net = [512, 256]
    out["ppo_steps_track_v0"] = ppo_v0_style(lambda: gym.make("hsn_sim/Track-v0", motions=library), args.ppo_steps, net)
    out["ppo_steps_humanoid_v5"] = ppo_v0_style(lambda: gym.make("Humanoid-v5"), args.ppo_steps, net)
    out["ppo_ratio_track_over_humanoid_v5"] = out["ppo_steps_track_v0"] / out["ppo_steps_humanoid_v5"]
    out["ppo_track_v1_batched"] = ppo_v1(library, args.n_envs, args.ppo_steps * 4)
    out["ppo_ratio_v1_batched_over_v0"] = out["ppo_track_v1_batched"]["steps_per_s"] / out["ppo_steps_track_v0"]
    threads = out["ppo_track_v1_batched"]["settings"]["threads"]
    v0_threads = ppo_v0_style(lambda: gym.make("hsn_sim/Track-v0", motions=library), args.ppo_steps, net, threads)
    out[f"ppo_steps_track_v0_update_threads_{threads}"] = v0_threads
    out["ppo_ratio_v1_batched_over_v0_same_threads"] = out["ppo_track_v1_batched"]["steps_per_s"] / v0_threads
    for widths in args.net_arch:
        out[f"ppo_track_v1_batched_{'-'.join(map(str, widths))}"] = ppo_v1(library, args.n_envs, args.ppo_steps * 4, widths)
    if args.loop:
        out["control_track_v1_loop"] = loop_rate(args.loop, 4096)
    print(json.dumps(out, indent=1))
    if args.json:
        with open(args.json, "w") as f:
            json.dump(out, f, indent=1)


if __name__ == "__main__":
    main()
