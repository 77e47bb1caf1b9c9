"""``ConcatVecEnv``: several stable-baselines3 VecEnvs of the same spaces as one, in order.

Training mixes the batched Track-v1 environments with a few in the controller's loop: PPO, VecNormalize
and VecMonitor see one VecEnv whose environments 0 .. n0-1 are the first part's, n0 .. n0+n1-1 the
second's, and so on. Each part resets its own done environments (``terminal_observation`` and
``TimeLimit.truncated`` in their infos, as SB3's VecEnvs do).
"""

from __future__ import annotations

import numpy as np
from stable_baselines3.common.vec_env.base_vec_env import VecEnv


class ConcatVecEnv(VecEnv):
    def __init__(self, parts: list[VecEnv]):
        if not parts:
            raise ValueError("ConcatVecEnv needs at least one VecEnv")
        first = parts[0]
        for k, part in enumerate(parts[1:], 1):
            if part.observation_space != first.observation_space or part.action_space != first.action_space:
                raise ValueError(
                    f"part {k} has observation {part.observation_space} and action {part.action_space}; "
                    f"part 0 has {first.observation_space} and {first.action_space}"
                )
        self.parts = parts
        self.offsets = np.cumsum([0] + [p.num_envs for p in parts])
        super().__init__(int(self.offsets[-1]), first.observation_space, first.action_space)

    def _split(self, indices) -> list[tuple[VecEnv, list[int]]]:
        """(part, its local indices) for the global ``indices`` (None: all), in order."""
        if indices is None:
            indices = range(self.num_envs)
        elif isinstance(indices, int | np.integer):
            indices = [indices]
        out: list[tuple[VecEnv, list[int]]] = []
        for i in indices:
            if not 0 <= i < self.num_envs:
                raise IndexError(f"environment {i} of {self.num_envs}")
            k = int(np.searchsorted(self.offsets, i, side="right")) - 1
            if out and out[-1][0] is self.parts[k]:
                out[-1][1].append(int(i - self.offsets[k]))
            else:
                out.append((self.parts[k], [int(i - self.offsets[k])]))
        return out

    def seed(self, seed: int | None = None):
        return [s for k, part in enumerate(self.parts) for s in part.seed(None if seed is None else seed + int(self.offsets[k]))]

    def set_options(self, options=None) -> None:
        for k, part in enumerate(self.parts):
            part.set_options(options[self.offsets[k] : self.offsets[k + 1]] if isinstance(options, list) else options)

    def reset(self):
        obs = np.concatenate([part.reset() for part in self.parts])
        self.reset_infos = [info for part in self.parts for info in part.reset_infos]
        return obs

    def step_async(self, actions: np.ndarray) -> None:
        for k, part in enumerate(self.parts):
            part.step_async(actions[self.offsets[k] : self.offsets[k + 1]])

    def step_wait(self):
        results = [part.step_wait() for part in self.parts]
        obs, rewards, dones = (np.concatenate([r[j] for r in results]) for j in range(3))
        return obs, rewards, dones, [info for r in results for info in r[3]]

    def close(self) -> None:
        for part in self.parts:
            part.close()

    def get_attr(self, attr_name: str, indices=None) -> list:
        return [v for part, local in self._split(indices) for v in part.get_attr(attr_name, local)]

    def set_attr(self, attr_name: str, value, indices=None) -> None:
        for part, local in self._split(indices):
            part.set_attr(attr_name, value, local)

    def env_method(self, method_name: str, *method_args, indices=None, **method_kwargs) -> list:
        return [
            v
            for part, local in self._split(indices)
            for v in part.env_method(method_name, *method_args, indices=local, **method_kwargs)
        ]

    def env_is_wrapped(self, wrapper_class, indices=None) -> list[bool]:
        return [v for part, local in self._split(indices) for v in part.env_is_wrapped(wrapper_class, local)]
