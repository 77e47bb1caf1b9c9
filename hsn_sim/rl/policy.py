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

from hsn_sim.envs.track import OBS_LAYOUT_VERSION as V0_LAYOUT
from hsn_sim.envs.track import observation_size as v0_observation_size
from hsn_sim.envs.tracking import TrackingConfig
from hsn_sim.envs.tracking.observations import OBS_LAYOUT_VERSION as V1_LAYOUT
from hsn_sim.envs.tracking.observations import observation_size
from hsn_sim.sim.model import load_humanoid

ENV_ID = "hsn_sim/Track-v1"
V0_ENV_ID = "hsn_sim/Track-v0"
LAYOUTS = {ENV_ID: V1_LAYOUT, V0_ENV_ID: V0_LAYOUT}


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
    def task(self) -> TrackingConfig | None:
        """The Track-v1 task it was trained for (None for a Track-v0 policy)."""
        return TrackingConfig.from_dict(self.meta["task"]) if self.meta["env_id"] == ENV_ID else None

    @property
    def future_frames(self) -> int:
        task = self.task
        return task.observation.future_frames if task else int(self.meta["future_frames"])

    @property
    def far_frames(self) -> tuple[int, ...]:
        task = self.task
        return task.observation.far_frames if task else tuple(self.meta.get("far_frames", ()))

    @property
    def phase_obs(self) -> bool:
        task = self.task
        return task.observation.phase if task else bool(self.meta.get("phase_obs", False))

    def act(self, obs: np.ndarray, deterministic: bool = True) -> np.ndarray:
        return self.act_batch(np.asarray(obs)[None], deterministic)[0]

    def act_batch(self, obs: np.ndarray, deterministic: bool = True) -> np.ndarray:
        """Actions (n, 35) for observations (n, D): what SB3's ``predict`` gives, without its per-call
        set-up (it walks every module to set evaluation mode; :meth:`load` sets it once) and, when
        deterministic, without building the action distribution (the mean is the action net's output):
        0.2 ms a call instead of 0.6, a quarter of a controller step."""
        import torch

        normalized = self.normalizer.normalize_obs(np.asarray(obs, dtype=np.float32))
        policy, space = self.model.policy, self.model.action_space
        with torch.no_grad():
            x = torch.as_tensor(normalized, device=policy.device)
            if deterministic:
                latent = policy.mlp_extractor.forward_actor(policy.extract_features(x, policy.pi_features_extractor))
                actions = policy.action_net(latent)
            else:
                actions = policy.get_distribution(x).get_actions(deterministic=False)
        return np.clip(actions.cpu().numpy().reshape(-1, *space.shape), space.low, space.high)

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
        env_id = meta.get("env_id")
        if env_id not in LAYOUTS:
            problems.append(f"environment {env_id!r} (this hsn_sim has {sorted(LAYOUTS)})")
        elif meta.get("obs_layout_version") != LAYOUTS[env_id]:
            problems.append(f"observation layout v{meta.get('obs_layout_version')} (this hsn_sim has v{LAYOUTS[env_id]})")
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
        if env_id == ENV_ID:
            try:
                expected = observation_size(TrackingConfig.from_dict(meta["task"]).observation)
            except (KeyError, ValueError, TypeError) as exc:
                raise ValueError(f"{meta_path}: its task settings do not load ({exc})") from None
        else:
            expected = v0_observation_size(meta["future_frames"], meta.get("phase_obs", False), tuple(meta.get("far_frames", ())))
        if model.observation_space.shape != (expected,) or normalizer.obs_rms.mean.shape != (expected,):
            raise ValueError(f"{folder}: observation size {model.observation_space.shape} does not match the layout ({expected})")
        normalizer.training = False
        from stable_baselines3.common.distributions import DiagGaussianDistribution

        if not isinstance(model.policy.action_dist, DiagGaussianDistribution):  # act_batch takes its mean as the action
            raise ValueError(f"{folder}: a {type(model.policy.action_dist).__name__} policy; hsn_sim trains Gaussian ones")
        model.policy.set_training_mode(False)  # for inference only: act_batch does not set it per call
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
    """Copy a trained model and its statistics into a self-describing policy folder (the model re-saved
    without SB3's ``tensorboard_log``, a folder of the machine that trained it)."""
    missing = [str(p) for p in (model_zip, stats) if not Path(p).is_file()]
    if missing:  # checked before the folder is made, so a failed export leaves nothing behind
        raise FileNotFoundError(f"cannot export: {', '.join(missing)} not found")
    from stable_baselines3 import PPO

    out.mkdir(parents=True, exist_ok=True)
    model = PPO.load(model_zip, device="cpu")
    model.tensorboard_log = None
    model.save(out / "model.zip")
    shutil.copyfile(stats, out / "vecnormalize.pkl")
    env_id = config.get("env_id", V0_ENV_ID)
    if env_id == ENV_ID:
        settings = {"task": TrackingConfig.from_dict(config["task"]).to_dict()}
    else:
        settings = {
            "future_frames": config["future_frames"],
            "far_frames": list(config.get("far_frames", [])),
            "phase_obs": bool(config.get("phase_obs", False)),
            "termination_distance": config["termination_distance"],
            "controller_loop_envs": int(config.get("controller_envs", 0)),  # of its training envs, in ControlTrack-v0
        }
    meta = {
        "env_id": env_id,
        "obs_layout_version": LAYOUTS[env_id],
        **settings,
        "humanoid_sha256": load_humanoid().xml_sha256,
        "packages": package_versions(),
        **(extra or {}),
    }
    (out / "policy.json").write_text(json.dumps(meta, indent=1))
    return out


ONNX_OPSET = 17
ONNX_FILE = "policy.onnx"


def export_onnx(folder: str | Path, opset: int = ONNX_OPSET) -> Path:
    """Write ``policy.onnx`` into a policy folder: one graph from the raw observation (``obs``, (N, D) float32)
    to the deterministic action (``action``, clipped to the action space, as :meth:`TrackerPolicy.act`),
    the observation normalisation (VecNormalize's mean, variance, epsilon and clip) included. The opset is
    recorded in ``policy.json``."""
    import importlib.util

    import torch

    if importlib.util.find_spec("onnx") is None:
        raise ImportError('ONNX export needs the onnx package: pip install "hsn_sim[onnx]" (or -e ".[onnx]" in a checkout)')
    folder = Path(folder)
    policy = TrackerPolicy.load(folder)
    norm, sb3 = policy.normalizer, policy.model.policy
    space = policy.model.action_space

    class Graph(torch.nn.Module):
        def __init__(self):
            super().__init__()
            as_tensor = lambda a: torch.as_tensor(np.asarray(a), dtype=torch.float32)  # noqa: E731
            self.register_buffer("mean", as_tensor(norm.obs_rms.mean))
            self.register_buffer("std", as_tensor(np.sqrt(norm.obs_rms.var + norm.epsilon)))
            self.register_buffer("low", as_tensor(space.low))
            self.register_buffer("high", as_tensor(space.high))
            self.clip = float(norm.clip_obs)
            self.sb3 = sb3

        def forward(self, obs):
            x = torch.clamp((obs - self.mean) / self.std, -self.clip, self.clip) if norm.norm_obs else obs
            latent = self.sb3.mlp_extractor.forward_actor(self.sb3.extract_features(x, self.sb3.pi_features_extractor))
            return torch.minimum(torch.maximum(self.sb3.action_net(latent), self.low), self.high)

    graph = Graph().eval()
    out = folder / ONNX_FILE
    example = torch.zeros(1, policy.model.observation_space.shape[0])
    with torch.no_grad():
        torch.onnx.export(
            graph,
            (example,),
            str(out),
            input_names=["obs"],
            output_names=["action"],
            dynamic_axes={"obs": {0: "batch"}, "action": {0: "batch"}},
            opset_version=opset,
            dynamo=False,  # the TorchScript exporter needs no onnxscript
        )
    meta = json.loads((folder / "policy.json").read_text())
    meta["onnx"] = {
        "file": ONNX_FILE,
        "opset": opset,
        "input": "obs",
        "output": "action",
        "includes": "observation normalisation",
    }
    (folder / "policy.json").write_text(json.dumps(meta, indent=1))
    return out
