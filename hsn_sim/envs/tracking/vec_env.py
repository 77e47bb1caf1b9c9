"""``BatchedTrackingEnv``: N tracking environments in one process as a stable-baselines3 ``VecEnv``.

It is Track-v1 (:class:`hsn_sim.envs.tracking.env.TrackingEnv`) N times over, stepped together by
:class:`~hsn_sim.envs.tracking.batch.TrackingBatch`: environment i with seed s steps exactly as
``gym.make("hsn_sim/Track-v1")`` reset with seed s, given the same actions (with the adaptive
sampling statistics left out, as the single env has its own). Done environments reset
automatically: their ``info`` holds ``terminal_observation`` and ``TimeLimit.truncated`` (true for
a time limit or the reference's end, so that PPO bootstraps the value there), ``fell``,
``body_error``, ``clip``, ``frame`` and ``physics_error`` when the physics diverged.
"""

from __future__ import annotations

import gymnasium as gym
import numpy as np
from gymnasium.utils import seeding
from stable_baselines3.common.vec_env.base_vec_env import VecEnv

from hsn_sim.envs.library import MotionLibrary
from hsn_sim.envs.tracking.batch import TrackingBatch
from hsn_sim.envs.tracking.config import DEFAULT_CONFIG, TrackingConfig
from hsn_sim.envs.tracking.motions import ReferenceBank
from hsn_sim.envs.tracking.observations import observation_size


def spaces(config: TrackingConfig, nu: int = 35) -> tuple[gym.spaces.Box, gym.spaces.Box]:
    obs = gym.spaces.Box(-np.inf, np.inf, shape=(observation_size(config.observation),), dtype=np.float32)
    return obs, gym.spaces.Box(-1.0, 1.0, shape=(nu,), dtype=np.float32)


class OneObjectVecEnv(VecEnv):
    """A VecEnv that is one object rather than a list of envs: attributes and methods are its own for every index."""

    def _indices(self, indices) -> list[int]:
        if indices is None:
            return list(range(self.num_envs))
        return [indices] if isinstance(indices, int) else list(indices)

    def get_attr(self, attr_name: str, indices=None) -> list:
        return [getattr(self, attr_name) for _ in self._indices(indices)]

    def set_attr(self, attr_name: str, value, indices=None) -> None:
        setattr(self, attr_name, value)

    def env_method(self, method_name: str, *method_args, indices=None, **method_kwargs) -> list:
        return [getattr(self, method_name)(*method_args, **method_kwargs) for _ in self._indices(indices)]

    def env_is_wrapped(self, wrapper_class, indices=None) -> list[bool]:
        return [False for _ in self._indices(indices)]


class BatchedTrackingEnv(OneObjectVecEnv):
    def __init__(
        self,
        motions: MotionLibrary | ReferenceBank,
        n_envs: int = 64,
        config: TrackingConfig = DEFAULT_CONFIG,
        threads: int = 2,
    ):
        bank = motions if isinstance(motions, ReferenceBank) else ReferenceBank(motions, config.physics.control_hz)
        self.batch = TrackingBatch(bank, config, n_envs, threads)
        self.config = config
        obs_space, act_space = spaces(config, len(self.batch.action_scale))
        self.render_mode = None
        super().__init__(n_envs, obs_space, act_space)
        self._actions = None

    def reset(self) -> np.ndarray:
        for i in range(self.num_envs):
            if self._seeds[i] is not None:
                self.batch.rngs[i] = seeding.np_random(self._seeds[i])[0]
            self._reset(i, self._options[i] or {})
        self._reset_seeds()
        self._reset_options()
        return self.batch.observe()

    def _reset(self, i: int, options: dict) -> None:
        if "clip" in options:
            self.batch.reset_env(i, options["clip"], options.get("frame", 0))
        else:
            self.batch.reset_env(i)

    def step_async(self, actions: np.ndarray) -> None:
        self._actions = actions

    def step_wait(self):
        out = self.batch.step(self._actions)
        b = self.batch
        timeout = b.steps >= self.config.max_episode_steps
        terminated = out["terminated"]
        truncated = ~terminated & (out["reference_ended"] | timeout)
        dones = terminated | truncated
        obs = b.observe()
        infos: list[dict] = [{} for _ in range(self.num_envs)]
        done_ids = np.flatnonzero(dones)
        ended = []
        for i in done_ids:
            info = infos[i]
            info["terminal_observation"] = obs[i].copy()
            info["TimeLimit.truncated"] = bool(truncated[i])
            info["fell"] = bool(out["fell"][i])
            info["body_error"] = float(out["body_error"][i])
            info["clip"] = b.bank.names[b.clip[i]]
            info["frame"] = int(b.frame[i])
            if out["physics_error"][i] is not None:
                info["physics_error"] = out["physics_error"][i]
            ended.append((int(b.clip[i]), int(b.start_frame[i]), int(b.frame[i]), bool(terminated[i])))
        b.sampler.record(ended)
        for i in done_ids:
            self._reset(i, {})
        if len(done_ids):
            obs[done_ids] = b.observe(done_ids)
        self.last_step = out
        return obs, out["reward"].astype(np.float32), dones, infos

    def close(self) -> None:
        self.batch.close()
