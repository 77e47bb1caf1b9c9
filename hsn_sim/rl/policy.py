"""A trained tracker as a plain policy: observation in, action out, with its normalisation statistics.

An exported policy folder holds ``model.zip`` (SB3 PPO), ``vecnormalize.pkl`` (observation
statistics) and ``policy.json`` (what the policy was trained for: environment id, observation
layout version and size, future frames, humanoid model hash, package versions). Loading checks
``policy.json`` against this installation and refuses a mismatch with a clear error.
"""

from __future__ import annotations

import json
import pickle
import platform
import shutil
import warnings
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from hsn_sim.envs.track import OBS_LAYOUT_VERSION, observation_size
from hsn_sim.sim.model import load_humanoid

ENV_ID = "hsn_sim/Track-v0"


def package_versions() -> dict:
    import gymnasium
    import mujoco
    import stable_baselines3
    import torch

    from hsn_sim import __version__

    return {
        "hsn_sim": __version__,
        "mujoco": mujoco.__version__,
        "torch": torch.__version__,
        "stable_baselines3": stable_baselines3.__version__,
        "gymnasium": gymnasium.__version__,
        "numpy": np.__version__,
        "python": platform.python_version(),
    }


@dataclass
class TrackerPolicy:
    model: object  # stable_baselines3.PPO
    normalizer: object  # stable_baselines3 VecNormalize (statistics only)
    meta: dict
    path: Path

    @property
    def future_frames(self) -> int:
        return int(self.meta["future_frames"])

    @property
    def far_frames(self) -> tuple[int, ...]:
        return tuple(self.meta.get("far_frames", ()))

    def act(self, obs: np.ndarray, deterministic: bool = True) -> np.ndarray:
        normalized = self.normalizer.normalize_obs(np.asarray(obs, dtype=np.float32)[None])
        action, _ = self.model.predict(normalized, deterministic=deterministic)
        return action[0]

    @classmethod
    def load(cls, folder: str | Path, device: str = "cpu") -> TrackerPolicy:
        from stable_baselines3 import PPO

        folder = Path(folder)
        meta_path = folder / "policy.json"
        for needed in ("model.zip", "vecnormalize.pkl", "policy.json"):
            if not (folder / needed).is_file():
                raise FileNotFoundError(
                    f"{folder}: not a tracker policy folder (missing {needed}); export one with 'hsn-sim export tracker RUN'"
                )
        try:
            meta = json.loads(meta_path.read_text())
        except json.JSONDecodeError as exc:
            raise ValueError(f"{meta_path}: corrupt policy description ({exc})") from None
        problems = []
        if meta.get("env_id") != ENV_ID:
            problems.append(f"environment {meta.get('env_id')!r} (this hsn_sim has {ENV_ID!r})")
        if meta.get("obs_layout_version") != OBS_LAYOUT_VERSION:
            problems.append(f"observation layout v{meta.get('obs_layout_version')} (this hsn_sim has v{OBS_LAYOUT_VERSION})")
        if meta.get("humanoid_sha256") != load_humanoid().xml_sha256:
            problems.append("another version of assets/humanoid.xml")
        if problems:
            raise ValueError(
                f"{folder}: this policy was trained for " + "; ".join(problems) + ". Retrain it or use a matching hsn_sim."
            )
        try:
            with open(folder / "vecnormalize.pkl", "rb") as f:
                normalizer = pickle.load(f)
            model = PPO.load(folder / "model.zip", device=device)
        except Exception as exc:  # a corrupt zip or pickle can raise almost anything
            raise ValueError(f"{folder}: cannot load the policy files ({type(exc).__name__}: {exc})") from None
        expected = observation_size(meta["future_frames"], meta.get("phase_obs", False), tuple(meta.get("far_frames", ())))
        if model.observation_space.shape != (expected,) or normalizer.obs_rms.mean.shape != (expected,):
            raise ValueError(f"{folder}: observation size {model.observation_space.shape} does not match the layout ({expected})")
        normalizer.training = False
        import mujoco

        trained = meta.get("packages", {}).get("mujoco")
        if trained != mujoco.__version__:  # the physics may differ: the policy may track worse than its card says
            warnings.warn(
                f"{folder}: trained with MuJoCo {trained}, running MuJoCo {mujoco.__version__}; "
                "physics can differ between versions, so it may track worse than it was measured to",
                stacklevel=2,
            )
        return cls(model=model, normalizer=normalizer, meta=meta, path=folder)


def export_policy(model_zip: Path, stats: Path, out: Path, config: dict, extra: dict | None = None) -> Path:
    """Copy a trained model and its statistics into a self-describing policy folder."""
    out.mkdir(parents=True, exist_ok=True)
    shutil.copyfile(model_zip, out / "model.zip")
    shutil.copyfile(stats, out / "vecnormalize.pkl")
    meta = {
        "env_id": ENV_ID,
        "obs_layout_version": OBS_LAYOUT_VERSION,
        "future_frames": config["future_frames"],
        "far_frames": list(config.get("far_frames", [])),
        "phase_obs": bool(config.get("phase_obs", False)),
        "termination_distance": config["termination_distance"],
        "controller_loop_envs": int(config.get("controller_envs", 0)),  # of its training envs, in hsn_sim/ControlTrack-v0
        "humanoid_sha256": load_humanoid().xml_sha256,
        "packages": package_versions(),
        **(extra or {}),
    }
    (out / "policy.json").write_text(json.dumps(meta, indent=1))
    return out
