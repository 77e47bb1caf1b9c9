"""``hsn-sim train tracker``: PPO (stable-baselines3) on ``hsn_sim/Track-v1`` (or the older ``Track-v0``).

Track-v1 trains on :class:`~hsn_sim.envs.tracking.BatchedTrackingEnv`: N humanoids in one process
as one SB3 ``VecEnv`` (``--n-envs``, default 64), so SB3's PPO, VecNormalize and callbacks work
unchanged. Every choice is made on a validation library (about 10 % of D_T's files,
:mod:`hsn_sim.rl.libraries`), never on D_R: every ``eval_every`` steps the policy tracks
``validation_clips`` of it from their first frames, ``validation.csv`` gets a row (steps, wall
time, success, error) and the best by success is kept.

Run folders follow rl-zoo3's layout, ``<log_folder>/ppo/<Track-vN>_<N>/`` (log_folder:
``--log-folder``, ``$HSN_SIM_RUNS`` or ``runs``; keep it outside the work tree):

    Track-v1.zip, vecnormalize.pkl     the final model and its observation statistics
    best_model.zip, best_vecnormalize.pkl   best on the validation clips (Track-v0: EvalCallback's reward)
    checkpoints/rl_model_<steps>_steps.zip (+ rl_model_vecnormalize_<steps>_steps.pkl, and for
        Track-v1 rl_model_sampling_<steps>_steps.npz: the start sampler's failure statistics)
    validation.csv (Track-v1) or evaluations.npz (Track-v0), config.yml, timing.json, tensorboard/

``--resume RUN`` continues the newest checkpoint of a run exactly: its step counter, its
learning-rate schedule (progress = steps / total steps) and its normalisation statistics.
``--init-from POLICY`` starts a new run from an exported policy's weights and statistics
(fine-tuning); a policy trained without ``far_frames`` may start a run that observes them: the
new inputs get zero weights, so it acts exactly as before until training finds a use for them,
and statistics from its own rollout (:func:`widened`). ``--controller-envs N`` makes N of the
environments run inside the controller's own loop (:mod:`hsn_sim.controller.env`, with the memory bank
of the dataset cache): ``hsn_sim/ControlTrack-v1`` beside the batched Track-v1 ones (one
:class:`~hsn_sim.rl.vec_concat.ConcatVecEnv`; validation stays on the library's clips), or
``hsn_sim/ControlTrack-v0``, where the evaluation then runs too.
``ray`` (``--ray ADDRESS|local --ray-workers W``) collects the rollouts on a Ray cluster instead:
W actors of ``n_envs`` environments each, one VecEnv of W x ``n_envs`` to the same learner
(:mod:`hsn_sim.rl.ray_env`). Track-v1's ``threads`` are the cores a run uses: the batched env's physics
threads, and torch's in PPO's updates (:class:`UpdateThreads`; one while collecting); give two runs on a
2-core machine one each, since torch's threads stall when another process holds a core. Track-v0 trains
with one torch thread and runs a DummyVecEnv: on a small CPU machine a SubprocVecEnv's pipe round trips cost more than they save.
"""

from __future__ import annotations

import csv
import json
import os
import re
import shutil
import time
from dataclasses import asdict, dataclass, field
from pathlib import Path

import gymnasium as gym
import numpy as np
import torch
import yaml
from stable_baselines3 import PPO
from stable_baselines3.common.callbacks import BaseCallback, CallbackList, CheckpointCallback, EvalCallback
from stable_baselines3.common.monitor import Monitor
from stable_baselines3.common.vec_env import DummyVecEnv, VecMonitor, VecNormalize

from hsn_sim.envs.library import MotionLibrary
from hsn_sim.envs.track import check_far_frames
from hsn_sim.envs.tracking import BatchedTrackingEnv, TrackingConfig
from hsn_sim.envs.tracking.config import ActionConfig
from hsn_sim.rl.vec_concat import ConcatVecEnv

ENV_ID = "hsn_sim/Track-v1"
V0_ENV_ID = "hsn_sim/Track-v0"
CONTROLLER_ENV_ID = "hsn_sim/ControlTrack-v0"  # Track-v1 runs its loop envs unwrapped (VecMonitor over all)
RUNS_ENV = "HSN_SIM_RUNS"


def default_log_folder() -> str:
    """``$HSN_SIM_RUNS``, or ``runs`` in the working directory."""
    return os.environ.get(RUNS_ENV) or "runs"


@dataclass
class TrackerConfig:
    """PPO and run settings. For Track-v1 every setting of the task is ``task`` (a
    :class:`TrackingConfig` as a dict); ``future_frames`` ... ``controller_*`` are Track-v0's."""

    motions: str  # path of a MotionLibrary .npz
    eval_motions: str | None = None  # Track-v1: the validation library
    env_id: str = ENV_ID
    task: dict | None = None  # Track-v1's TrackingConfig.to_dict() (default: TrackingConfig())
    timesteps: int = 2_000_000
    n_envs: int = 64
    threads: int = 2  # Track-v1: the batched env's physics threads and torch's in PPO's updates
    seed: int = 0
    log_folder: str = "runs"
    learning_rate: float = 1e-4
    target_kl: float | None = 0.1  # stop an update's epochs early beyond 1.5x this KL
    n_steps: int = 64  # per env
    batch_size: int = 2048
    n_epochs: int = 4
    gamma: float = 0.99
    gae_lambda: float = 0.95
    clip_range: float = 0.2
    log_std_init: float = -1.0
    net_arch: list[int] = field(default_factory=lambda: [512, 256])
    # Track-v0's observation and termination (Track-v1's are in its task: task.observation, task.termination)
    future_frames: int = 2
    far_frames: list[int] = field(default_factory=list)  # farther reference frames observed
    termination_distance: float = 0.3
    phase_obs: bool = False  # DeepMimic's one-clip mode: the clip's phase in the observation
    controller_envs: int = 0  # how many of the n_envs run the controller's loop (ControlTrack-v1 or -v0)
    controller_cache: str | None = None  # dataset cache whose training-split walks make their memory bank
    controller_excluded_styles: list[str] | None = None  # style prefixes left out of that bank (None: none)
    controller_style: str | None = None  # Track-v1: the loop's plans through the style model (a label or 'random')
    # Track-v1: of the controller_envs, how many plan on the packaged walks, as the controller does with nothing
    # imported (their stop goes into the model's keyframe), without a style
    controller_packaged_envs: int = 0
    controller_termination: float = 0.5  # m of mean body error that ends an episode in the loop
    init_from: str | None = None  # exported policy folder a new run starts from
    checkpoint_every: int = 1_000_000
    eval_every: int = 500_000
    eval_episodes: int = 10  # Track-v0's EvalCallback episodes
    validation_clips: int = 64  # Track-v1: validation clips tracked at each evaluation (spread over the library)
    device: str = "cpu"
    ray: str | None = None  # Track-v1 on a Ray cluster: its address, or "local" (hsn_sim.rl.ray_env)
    ray_workers: int = 1  # with ray: Ray actors of n_envs environments each

    def __post_init__(self):
        if self.env_id not in (ENV_ID, V0_ENV_ID):
            raise ValueError(f"env_id must be {ENV_ID!r} or {V0_ENV_ID!r}, got {self.env_id!r}")
        if not 0 <= self.controller_envs <= self.n_envs:
            raise ValueError(f"controller_envs must be between 0 and n_envs={self.n_envs}, got {self.controller_envs}")
        if self.batch_size > self.n_steps * self.envs_total:
            raise ValueError(
                f"batch_size {self.batch_size} is larger than a rollout (n_steps {self.n_steps} x {self.envs_total} envs)"
            )
        if self.env_id == ENV_ID:
            if self.controller_style is not None and not self.controller_envs:
                raise ValueError("controller_style styles the controller's loop: give controller_envs too")
            if not 0 <= self.controller_packaged_envs <= self.controller_envs:
                raise ValueError(
                    f"controller_packaged_envs must be between 0 and controller_envs={self.controller_envs}, "
                    f"got {self.controller_packaged_envs}"
                )
            if self.controller_envs >= self.n_envs:
                raise ValueError(
                    f"controller_envs {self.controller_envs}: Track-v1 keeps at least one batched env of n_envs={self.n_envs}"
                )
            self.task = TrackingConfig.from_dict(self.task).to_dict() if self.task else TrackingConfig().to_dict()
            if self.far_frames or self.phase_obs or self.future_frames != 2:
                raise ValueError(
                    f"{ENV_ID} observes what its task says (task.observation: future_frames, far_frames, phase); "
                    f"future_frames={self.future_frames}, far_frames={self.far_frames} and phase_obs={self.phase_obs} "
                    f"are {V0_ENV_ID}'s"
                )
        if self.ray:
            from hsn_sim.rl.ray_env import require_ray

            if self.env_id != ENV_ID or self.controller_envs:
                raise ValueError(f"ray runs {ENV_ID}'s batched environments, not {self.env_id} or the controller's loop")
            if self.ray_workers < 1:
                raise ValueError(f"ray_workers must be >= 1, got {self.ray_workers}")
            require_ray()
        self.far_frames = list(check_far_frames(self.far_frames, self.future_frames))

    @property
    def envs_total(self) -> int:
        """Environments the learner sees: n_envs, or n_envs of each of ray_workers."""
        return self.n_envs * (self.ray_workers if self.ray else 1)

    @property
    def observation(self) -> tuple[int, tuple[int, ...], bool]:
        """What the policy observes: the next reference frames, the farther offsets and whether the phase."""
        if self.env_id == ENV_ID:
            o = self.tracking.observation
            return o.future_frames, tuple(o.far_frames), o.phase
        return self.future_frames, tuple(self.far_frames), self.phase_obs

    @property
    def run_prefix(self) -> str:
        return self.env_id.split("/")[1]

    @property
    def tracking(self) -> TrackingConfig:
        return TrackingConfig.from_dict(self.task)


def learning_rate_schedule(config: TrackerConfig):
    """Linear decay of the learning rate over the run's timesteps, to 5 % of it."""
    return lambda progress: config.learning_rate * max(progress, 0.05)


def monitored_env(env_id: str, seed: int, info_keywords: tuple[str, ...], **kwargs):
    """A thunk making one Monitor-wrapped environment, reset with ``seed``."""

    def thunk():
        env = Monitor(gym.make(env_id, **kwargs), info_keywords=info_keywords)
        env.reset(seed=seed)
        return env

    return thunk


def make_env(library: MotionLibrary, config: TrackerConfig, seed: int):
    return monitored_env(
        V0_ENV_ID,
        seed,
        ("fell",),
        motions=library,
        future_frames=config.future_frames,
        far_frames=tuple(config.far_frames),
        termination_distance=config.termination_distance,
        phase_obs=config.phase_obs,
    )


def make_controller_env(generator, config: TrackerConfig, seed: int):
    return monitored_env(
        CONTROLLER_ENV_ID,
        seed,
        ("fell", "goals_reached"),
        generator=generator,
        future_frames=config.future_frames,
        far_frames=tuple(config.far_frames),
        termination_distance=config.controller_termination,
    )


def controller_generator(config: TrackerConfig):
    """The controller's generator, on the run's dataset cache, shared by the loop environments."""
    from hsn_sim.controller.setup import controller_generator as generator_on
    from hsn_sim.data.dataset import list_imports
    from hsn_sim.paths import cache_dir

    cache = Path(config.controller_cache) if config.controller_cache else cache_dir()
    if not list_imports(cache):  # the demo's packaged bank would change what the run trains on
        raise FileNotFoundError(
            f"controller_cache {cache}: no imported dataset for the loop's memory bank; run `hsn-sim data import` "
            "or resume with --controller-envs N --cache FOLDER"
        )
    style_model = None
    if config.controller_style is not None:
        from hsn_sim.generator.style import default_style_model

        style_model = default_style_model()
    return generator_on(cache, style_model, tuple(config.controller_excluded_styles or ()))


def make_loop_envs(generator, config: TrackerConfig, seed: int, n: int, style: str | None = None) -> DummyVecEnv:
    """n Track-v1 environments in the controller's loop, in the run's task (its perturbations included)."""
    from hsn_sim.controller.env import control_track_v1

    task = config.tracking
    loop = DummyVecEnv(
        [lambda: control_track_v1(generator, task, termination_distance=config.controller_termination, style=style)] * n
    )
    loop.seed(seed)
    return loop


def make_vec_env(library: MotionLibrary, config: TrackerConfig, seed: int, n: int, controller_envs: int = 0, generator=None):
    """n environments, the last ``controller_envs`` of them in the controller's loop; Track-v1's batched."""
    if config.ray:
        from hsn_sim.rl.ray_env import ray_vec_env

        return VecMonitor(ray_vec_env(library, config, seed), info_keywords=("fell",))
    if config.env_id == ENV_ID:
        env = BatchedTrackingEnv(library, n - controller_envs, config.tracking, threads=config.threads)
        env.seed(seed)
        if controller_envs:
            packaged, parts = min(config.controller_packaged_envs, controller_envs), [env]
            if controller_envs > packaged:  # on the run's memory bank
                first = seed + n - controller_envs
                parts.append(make_loop_envs(generator, config, first, controller_envs - packaged, config.controller_style))
            if packaged:  # on the packaged walks, as the controller plans with nothing imported
                from hsn_sim.controller.setup import controller_generator as generator_on

                parts.append(make_loop_envs(generator_on(None), config, seed + n - packaged, packaged))
            env = ConcatVecEnv(parts)
        return VecMonitor(env, info_keywords=("fell",))
    thunks = [
        make_controller_env(generator, config, seed + k) if k >= n - controller_envs else make_env(library, config, seed + k)
        for k in range(n)
    ]
    return DummyVecEnv(thunks)


def check_compatible(policy_folder: str, config: TrackerConfig) -> bool:
    """A policy to fine-tune must observe what this run's environments give it (and suit this installation),
    or, trained without far frames, a prefix of it, and have this run's number of hidden layers, none wider
    than this run's; returns whether it is to be rebuilt (:func:`widened`: its observation, its layers or
    its action scales change)."""
    from hsn_sim.rl.policy import TrackerPolicy

    policy = TrackerPolicy.load(policy_folder)
    future, far, phase = config.observation
    for key, value in (("future_frames", future), ("phase_obs", phase)):
        if getattr(policy, key) != value:
            raise ValueError(f"{policy_folder}: trained with {key}={getattr(policy, key)}, this run has {value}")
    if policy.far_frames != far and (policy.far_frames or phase):
        # widening appends the far frames' inputs: only a policy without any has them last
        raise ValueError(f"{policy_folder}: trained with far_frames={list(policy.far_frames)}, this run has {list(far)}")
    layers = policy.model.policy.net_arch  # {"pi": widths, "vf": widths}, as new_model makes it
    for part, have in layers.items():
        if len(have) != len(config.net_arch) or any(n > w for n, w in zip(have, config.net_arch, strict=True)):
            raise ValueError(
                f"{policy_folder}: its {part} layers are {list(have)}; this run's net_arch {list(config.net_arch)} must have "
                "as many layers, none narrower (a policy is widened, never cut)"
            )
    if policy.far_frames != far or any(list(have) != list(config.net_arch) for have in layers.values()):
        return True
    return bool(np.any(action_ratio(policy, config) != 1.0))


def action_ratio(policy, config: TrackerConfig) -> np.ndarray:
    """(35,) the policy's rad per unit of action over this run's (Track-v0's fixed scales are the defaults)."""
    trained = policy.task.action if policy.task is not None else ActionConfig()
    run = config.tracking.action if config.env_id == ENV_ID else ActionConfig()
    return action_scales(trained) / action_scales(run)


def action_scales(action: ActionConfig) -> np.ndarray:
    """(35,) rad per unit of action on the packaged humanoid."""
    from hsn_sim.sim.model import load_humanoid

    return action.scales(load_humanoid().model.actuator_ctrlrange)


def new_model(envs, config: TrackerConfig, run: Path) -> PPO:
    return PPO(
        "MlpPolicy",
        envs,
        learning_rate=learning_rate_schedule(config),
        target_kl=config.target_kl,
        n_steps=config.n_steps,
        batch_size=config.batch_size,
        n_epochs=config.n_epochs,
        gamma=config.gamma,
        gae_lambda=config.gae_lambda,
        clip_range=config.clip_range,
        policy_kwargs={
            "net_arch": {"pi": config.net_arch, "vf": config.net_arch},
            "log_std_init": config.log_std_init,
            "activation_fn": torch.nn.ReLU,
        },
        tensorboard_log=str(run / "tensorboard"),
        seed=config.seed,
        device=config.device,
        verbose=0,
    )


def widened(policy_folder: str, envs, config: TrackerConfig, run: Path, warmup_steps: int = 4096) -> tuple[PPO, VecNormalize]:
    """A new model and statistics for ``envs`` from a policy whose observation is a prefix of theirs and
    whose hidden layers are at most as wide as ``config.net_arch``, that acts and values exactly as the
    policy does: each layer keeps the old weights between old units, the weights into old units from new
    inputs or new units are zero, and new units start as a new model's do (their output reaches nothing
    old until training moves those zeros); under other action scales the action head and the log std are
    rescaled, so that the PD targets and their exploration noise in radians stay the policy's. New inputs'
    normalisation starts from ``warmup_steps`` of the policy's own deterministic rollout in ``envs`` (a far
    frame's differences to the simulation are many times a near frame's: normalised by the near ones'
    statistics they would hit the clip bounds and their first updates would throw the policy)."""
    from hsn_sim.rl.policy import TrackerPolicy

    policy = TrackerPolicy.load(policy_folder, device=config.device)
    old, old_stats = policy.model, policy.normalizer
    # actions in units of this run's scales: the same PD targets as the policy's own (an action beyond the
    # old bound of 1 now reaches past the old offsets: that is the point of a larger scale)
    ratio = action_ratio(policy, config)
    n_old = old.observation_space.shape[0]
    samples = np.zeros((1, 0))
    if envs.observation_space.shape[0] > n_old:
        samples, obs = [], envs.reset()
        for _ in range(max(warmup_steps // envs.num_envs, 1)):
            action, _ = old.predict(old_stats.normalize_obs(obs[:, :n_old]), deterministic=True)
            obs, _, _, _ = envs.step(np.clip(action * ratio, -1.0, 1.0))
            samples.append(obs[:, n_old:])
        samples = np.concatenate(samples)
    envs = VecNormalize(envs, norm_obs=True, norm_reward=False, gamma=config.gamma, clip_obs=old_stats.clip_obs)
    envs.obs_rms.mean = np.concatenate([old_stats.obs_rms.mean, samples.mean(axis=0)])
    envs.obs_rms.var = np.concatenate([old_stats.obs_rms.var, samples.var(axis=0)])
    envs.obs_rms.count = old_stats.obs_rms.count
    model = new_model(envs, config, run)
    state = model.policy.state_dict()
    for key, value in old.policy.state_dict().items():
        fresh = state[key]
        if value.ndim != fresh.ndim or any(o > f for o, f in zip(value.shape, fresh.shape, strict=True)):
            raise ValueError(f"{policy_folder}: parameter {key} of shape {tuple(value.shape)} does not fit {tuple(fresh.shape)}")
        if value.ndim == 2:  # (out, in): old units keep their weights, and nothing new feeds them
            fresh[: value.shape[0]] = 0.0
            fresh[: value.shape[0], : value.shape[1]] = value
        else:  # a bias or log std: the old units' values, the new units' as a new model starts them
            fresh[: value.shape[0]] = value
    model.policy.load_state_dict(state)
    rescale_action_head(model, ratio)
    return model, envs


def rescale_action_head(model: PPO, ratio: np.ndarray) -> None:
    """Act in units of other action scales (``ratio``: old / new, per actuator) with the same PD targets
    and exploration noise in radians: the action head's rows and bias times ``ratio``, the log std plus
    log ``ratio``; Adam's moments of the head follow (its gradients are divided by ``ratio``)."""
    policy = model.policy
    r = torch.as_tensor(ratio, dtype=policy.log_std.dtype)
    with torch.no_grad():
        for param, factor in ((policy.action_net.weight, r[:, None]), (policy.action_net.bias, r)):
            param.mul_(factor)
            moments = policy.optimizer.state.get(param, {})
            if moments:
                moments["exp_avg"].div_(factor)
                moments["exp_avg_sq"].div_(factor**2)
        policy.log_std.add_(torch.log(r))


def rescale_checkpoint(run: Path, before: ActionConfig, after: ActionConfig) -> Path | None:
    """A run to be continued under other action scales: its latest checkpoint's action head rescaled in
    place (:func:`rescale_action_head`), so that it resumes acting as it did; returns the file changed."""
    ratio = action_scales(before) / action_scales(after)
    if np.array_equal(ratio, np.ones_like(ratio)):
        return None
    model_path = latest_checkpoint(run)[0]
    model = PPO.load(model_path, device="cpu")
    rescale_action_head(model, ratio)
    model.save(model_path)
    return model_path


def next_run_folder(log_folder: Path, prefix: str) -> Path:
    root = log_folder / "ppo"
    root.mkdir(parents=True, exist_ok=True)
    ids = [int(m.group(1)) for p in root.iterdir() if (m := re.fullmatch(rf"{prefix}_(\d+)", p.name))]
    return root / f"{prefix}_{max(ids, default=0) + 1}"


def checkpoints(run: Path) -> dict[int, tuple[Path, Path]]:
    """A run's checkpoints that have their normalisation statistics: step count -> (model zip, statistics)."""
    found = {}
    for zip_path in (run / "checkpoints").glob("rl_model_*_steps.zip"):
        steps = int(re.search(r"rl_model_(\d+)_steps", zip_path.name).group(1))
        stats = run / "checkpoints" / f"rl_model_vecnormalize_{steps}_steps.pkl"
        if stats.is_file():
            found[steps] = (zip_path, stats)
    return found


def latest_checkpoint(run: Path) -> tuple[Path, Path, int]:
    found = checkpoints(run)
    if not found:
        raise FileNotFoundError(f"{run}: no checkpoint with its normalisation statistics in {run / 'checkpoints'}")
    steps = max(found)
    return *found[steps], steps


def run_from_policy(
    policy: Path,
    log_folder: Path,
    motions: str | None = None,
    eval_motions: str | None = None,
    controller_cache: str | None = None,
) -> Path:
    """A new run folder that resumes an exported policy's training (its ``training.yml``, weights with
    the optimizer's state, statistics and sampler statistics) as a checkpoint, e.g. a milestone of
    ``policies/`` on another machine. Its libraries are ``motions`` / ``eval_motions`` when given, and the
    memory bank of its loop environments comes from ``controller_cache`` (the recorded paths belong to the
    machine it was trained on)."""
    policy = Path(policy)
    if not (policy / "training.yml").is_file():
        raise FileNotFoundError(f"{policy}: no training.yml; only a policy exported from a run can be resumed")
    saved = yaml.safe_load((policy / "training.yml").read_text())
    given = (("motions", motions), ("eval_motions", eval_motions), ("controller_cache", controller_cache))
    saved.update({k: v for k, v in given if v})
    missing = [f"{k}={saved[k]}" for k in ("motions", "eval_motions") if saved.get(k) and not Path(saved[k]).is_file()]
    if missing:
        raise FileNotFoundError(
            f"{policy}: its libraries are not on this machine ({', '.join(missing)}); give --motions/--eval-motions"
        )
    steps = int(json.loads((policy / "policy.json").read_text())["num_timesteps"])
    config = TrackerConfig(**{**saved, "log_folder": str(log_folder)})
    run = next_run_folder(log_folder, config.run_prefix)
    (run / "checkpoints").mkdir(parents=True)
    (run / "config.yml").write_text(yaml.safe_dump(asdict(config), sort_keys=False))
    shutil.copyfile(policy / "model.zip", run / "checkpoints" / f"rl_model_{steps}_steps.zip")
    shutil.copyfile(policy / "vecnormalize.pkl", run / "checkpoints" / f"rl_model_vecnormalize_{steps}_steps.pkl")
    if (policy / "sampling.npz").is_file():
        shutil.copyfile(policy / "sampling.npz", run / "checkpoints" / f"rl_model_sampling_{steps}_steps.npz")
    for name in ("validation.csv", "timing.json"):
        if (policy / name).is_file():
            shutil.copyfile(policy / name, run / name)
    (run / "changes.log").write_text(f"{time.strftime('%Y-%m-%d %H:%M:%S')} resumed from {policy} at {steps} steps\n")
    return run


def export_run(run: Path, out: Path, checkpoint: tuple[Path, Path]) -> Path:
    """Export a run's model (``checkpoint``: model zip and statistics) as a policy folder that can also be
    resumed (:func:`run_from_policy`): its training.yml, step count, sampler statistics and learning curve."""
    from stable_baselines3 import PPO

    from hsn_sim.rl.policy import export_policy

    model, stats = checkpoint
    steps = int(PPO.load(model, device="cpu").num_timesteps)
    config = yaml.safe_load((run / "config.yml").read_text())
    folder = export_policy(
        model, stats, out, config, {"source_run": run.name, "source_model": model.name, "num_timesteps": steps}
    )
    # no paths of this machine: the libraries by file name (a resume names them, run_from_policy)
    for key in ("motions", "eval_motions", "controller_cache", "init_from"):
        if config.get(key):
            config[key] = Path(config[key]).name
    config["log_folder"] = "runs"
    (folder / "training.yml").write_text(yaml.safe_dump(config, sort_keys=False))
    sampling = run / "checkpoints" / f"rl_model_sampling_{steps}_steps.npz"
    if sampling.is_file():
        shutil.copyfile(sampling, folder / "sampling.npz")
    if (run / "validation.csv").is_file():  # the curve up to the exported checkpoint
        with open(run / "validation.csv") as f:
            write_rows(folder / "validation.csv", [r for r in csv.DictReader(f) if int(r["steps"]) <= steps])
    if (run / "timing.json").is_file():
        shutil.copyfile(run / "timing.json", folder / "timing.json")
    return folder


def saved_config(run: Path, timesteps: int | None = None) -> TrackerConfig:
    """A run's TrackerConfig from its config.yml (one written before Track-v1 is a Track-v0 run)."""
    saved = yaml.safe_load((run / "config.yml").read_text())
    saved.setdefault("env_id", V0_ENV_ID)
    return TrackerConfig(**{**saved, "timesteps": timesteps or saved["timesteps"]})


def train_tracker(
    config: TrackerConfig, resume: str | None = None, progress_bar: bool = True, timesteps: int | None = None
) -> Path:
    """Train (or resume) a tracker; returns the run folder. A resumed run takes its configuration from its
    config.yml, its total steps from ``timesteps`` when given."""
    torch.set_num_threads(1)
    if resume:
        run = Path(resume)
        config = saved_config(run, timesteps)
    else:
        run = next_run_folder(Path(config.log_folder), config.run_prefix)
        run.mkdir(parents=True)
        (run / "config.yml").write_text(yaml.safe_dump(asdict(config), sort_keys=False))
    v1 = config.env_id == ENV_ID
    library = MotionLibrary.load(config.motions)
    eval_library = MotionLibrary.load(config.eval_motions) if config.eval_motions else library
    generator = controller_generator(config) if config.controller_envs else None
    envs = make_vec_env(library, config, config.seed, config.n_envs, config.controller_envs, generator)
    del library  # its frames live on as the batched env's bank
    widen = bool(config.init_from) and not resume and check_compatible(config.init_from, config)
    steps_done = 0
    if widen:
        model, envs = widened(config.init_from, envs, config, run)
    elif resume or config.init_from:
        if resume:
            model_path, stats_path, steps_done = latest_checkpoint(run)
        else:
            model_path, stats_path = Path(config.init_from) / "model.zip", Path(config.init_from) / "vecnormalize.pkl"
        envs = VecNormalize.load(str(stats_path), envs)
        envs.training = True
        # hyperparameters come from config.yml, so a run can also be continued with changed ones
        schedule = learning_rate_schedule(config)
        model = PPO.load(
            model_path,
            env=envs,
            device=config.device,
            custom_objects={"learning_rate": schedule, "lr_schedule": schedule, "target_kl": config.target_kl},
        )
        if not resume:  # a new run from another's weights counts its own steps
            model.num_timesteps = 0
        model.tensorboard_log = str(run / "tensorboard")  # the saved model names the folder of the run it began in
    else:
        envs = VecNormalize(envs, norm_obs=True, norm_reward=False, gamma=config.gamma)
        model = new_model(envs, config, run)
    if v1 and (resume or config.init_from):
        # a new run from a policy takes over its failure statistics too: afresh, the starts would go uniformly
        # to clips the policy already tracks until some 20,000 episodes had been seen
        if resume:
            sampling = run / "checkpoints" / f"rl_model_sampling_{steps_done}_steps.npz"
        else:
            sampling = Path(config.init_from) / "sampling.npz"
        if sampling.is_file():
            with np.load(sampling) as f:
                sampler = start_sampler(envs)
                try:
                    taken = sampler.load_state(dict(f))
                except ValueError as exc:  # the run goes on with another library: its statistics start afresh
                    print(f"{sampling}: not loaded ({exc}); failure statistics start afresh")
                else:
                    if taken < len(sampler.clip_names):  # another library: the clips both hold keep theirs
                        print(
                            f"{sampling}: failure statistics of {taken} of this library's {len(sampler.clip_names)} clips taken over"
                        )
    checkpoints = (SamplingCheckpoint if v1 else CheckpointCallback)(
        save_freq=max(config.checkpoint_every // config.envs_total, 1),
        save_path=str(run / "checkpoints"),
        save_vecnormalize=True,
    )
    if v1:
        evaluator = ValidationCallback(eval_library, config, run, resumed_at=steps_done if resume else None)
    else:
        eval_env = make_vec_env(eval_library, config, config.seed + 1000, 1, min(config.controller_envs, 1), generator)
        eval_env = VecNormalize(eval_env, norm_obs=True, norm_reward=False, training=False)
        evaluator = EvalWithStats(
            eval_env,
            n_eval_episodes=config.eval_episodes,
            eval_freq=max(config.eval_every // config.envs_total, 1),
            log_path=str(run),
            best_model_save_path=str(run),
            deterministic=True,
        )
        if resume and (run / "evaluations.npz").is_file():  # keep the evaluation history and the best score
            with np.load(run / "evaluations.npz") as past:
                evaluator.evaluations_timesteps = past["timesteps"].tolist()
                evaluator.evaluations_results = past["results"].tolist()
                evaluator.evaluations_length = past["ep_lengths"].tolist()
            if evaluator.evaluations_results:
                evaluator.best_mean_reward = float(np.max(np.mean(evaluator.evaluations_results, axis=1)))
    start = time.time()
    remaining = config.timesteps - model.num_timesteps
    if remaining <= 0:
        print(f"{run}: already at {model.num_timesteps} of its {config.timesteps} steps; give more timesteps to continue")
    else:
        model.learn(
            total_timesteps=remaining,
            callback=CallbackList([checkpoints, evaluator, *ray_callbacks(config), *update_threads(config)]),
            reset_num_timesteps=not resume,
            progress_bar=progress_bar,
            tb_log_name="PPO",
        )
    model.save(run / f"{config.run_prefix}.zip")
    envs.save(str(run / "vecnormalize.pkl"))
    envs.close()  # a Ray run's workers free their cores
    with open(run / "timing.json", "a") as f:
        f.write(json.dumps({"steps": int(model.num_timesteps), "seconds": time.time() - start, "resumed": bool(resume)}) + "\n")
    return run


def update_threads(config: TrackerConfig) -> list[BaseCallback]:
    return [UpdateThreads(config.threads)] if config.env_id == ENV_ID else []  # Track-v0 keeps one thread


def ray_callbacks(config: TrackerConfig) -> list[BaseCallback]:
    if not config.ray:
        return []
    from hsn_sim.rl.ray_env import RestartCount

    return [RestartCount()]


class UpdateThreads(BaseCallback):
    """Torch's threads: ``threads`` in PPO's update (its minibatches are most of a step's cost), one while
    collecting, where each forward pass is small and the physics thread pool has the cores."""

    def __init__(self, threads: int):
        super().__init__()
        self.threads = threads

    def _on_rollout_start(self) -> None:
        torch.set_num_threads(1)

    def _on_rollout_end(self) -> None:
        torch.set_num_threads(self.threads)

    def _on_step(self) -> bool:
        return True


def start_sampler(envs):
    """The start sampler whose failure statistics checkpoints save: the BatchedTrackingEnv's under
    VecNormalize / VecMonitor wrappers, or a Ray run's driver's (:class:`~hsn_sim.rl.ray_env.RayVecEnv`)."""
    while hasattr(envs, "venv"):
        envs = envs.venv
    if isinstance(envs, ConcatVecEnv):  # the batched part first, the controller's loop after it
        envs = envs.parts[0]
    return envs.batch.sampler if isinstance(envs, BatchedTrackingEnv) else envs.sampler


class SamplingCheckpoint(CheckpointCallback):
    """CheckpointCallback that also saves the start sampler's failure statistics, so that a resumed
    run samples as the interrupted one would have."""

    def _on_step(self) -> bool:
        if self.n_calls % self.save_freq == 0:
            state = start_sampler(self.training_env).state(named=True)
            path = Path(self.save_path) / f"{self.name_prefix}_sampling_{self.num_timesteps}_steps.npz"
            path.parent.mkdir(parents=True, exist_ok=True)
            np.savez(path, **state)
        return super()._on_step()


VALIDATION_FIELDS = ("steps", "wall_seconds", "success_rate", "mean_joint_error_mm", "fall_rate", "episodes")


def write_rows(path: Path, rows: list[dict]) -> None:
    """Replace a CSV file of VALIDATION_FIELDS rows whole (a temporary file renamed over it)."""
    tmp = path.with_suffix(".csv.tmp")
    with open(tmp, "w", newline="") as f:
        writer = csv.DictWriter(f, fieldnames=VALIDATION_FIELDS)
        writer.writeheader()
        writer.writerows(rows)
    os.replace(tmp, path)


class ValidationCallback(BaseCallback):
    """Every ``eval_every`` steps: the deterministic policy tracks ``validation_clips`` clips of the
    validation library from their first frames (perturbations off); a row of ``validation.csv``,
    TensorBoard's ``eval/`` scalars, and the best model by success rate (then error) kept as
    ``best_model.zip`` with ``best_vecnormalize.pkl``. A run resumed at ``resumed_at`` steps forgets the
    rows after that step (validations of the steps it takes again), so the curve is one line."""

    def __init__(self, library: MotionLibrary, config: TrackerConfig, run: Path, resumed_at: int | None = None):
        super().__init__()
        from hsn_sim.envs.tracking.motions import ReferenceBank

        self.config, self.run = config, run
        task = config.tracking
        self.bank = ReferenceBank(library, task.physics.control_hz)
        n = len(self.bank)
        self.clips = np.linspace(0, n - 1, min(config.validation_clips, n)).round().astype(int).tolist()
        self.every = max(config.eval_every // config.envs_total, 1)
        self.csv = run / "validation.csv"
        self.best = (-1.0, 0.0)
        self.wall_offset = 0.0
        if self.csv.is_file():
            with open(self.csv) as f:
                rows = list(csv.DictReader(f))
            if resumed_at is not None and any(int(r["steps"]) > resumed_at for r in rows):
                rows = [r for r in rows if int(r["steps"]) <= resumed_at]
                write_rows(self.csv, rows)
            if rows:
                self.best = max((float(r["success_rate"]), -float(r["mean_joint_error_mm"])) for r in rows)
                self.wall_offset = float(rows[-1]["wall_seconds"])
        self.started = time.time()

    def _on_step(self) -> bool:
        if self.n_calls % self.every == 0:
            self.validate()
        return True

    def validate(self) -> dict:
        from hsn_sim.rl.rollouts import summary, track_clips

        normalizer = self.model.get_vec_normalize_env()

        def act(obs):
            action, _ = self.model.predict(normalizer.normalize_obs(obs), deterministic=True)
            return action

        result = summary(track_clips(act, self.bank, self.config.tracking, self.clips, threads=self.config.threads))
        row = {
            "steps": self.num_timesteps,
            "wall_seconds": round(self.wall_offset + time.time() - self.started, 1),
            **{k: result[k] for k in VALIDATION_FIELDS[2:]},
        }
        new = not self.csv.is_file()
        with open(self.csv, "a", newline="") as f:
            writer = csv.DictWriter(f, fieldnames=VALIDATION_FIELDS)
            if new:
                writer.writeheader()
            writer.writerow(row)
        for key in ("success_rate", "mean_joint_error_mm", "fall_rate"):
            self.logger.record(f"eval/{key}", result[key])
        score = (result["success_rate"], -result["mean_joint_error_mm"])
        if score > self.best:
            self.best = score
            self.model.save(self.run / "best_model.zip")
            normalizer.save(str(self.run / "best_vecnormalize.pkl"))
        return row


class EvalWithStats(EvalCallback):
    """EvalCallback that also saves the normalisation statistics beside the best model."""

    def _on_step(self) -> bool:
        best = self.best_mean_reward
        result = super()._on_step()
        if self.best_mean_reward > best and self.best_model_save_path is not None:
            self.model.get_vec_normalize_env().save(str(Path(self.best_model_save_path) / "best_vecnormalize.pkl"))
        return result


def build_library(
    cache: str | Path, contents: list[str], split: str, out: str | Path, max_clips: int | None = None, seed: int = 0
) -> MotionLibrary:
    """A MotionLibrary of the cache's clips whose content label ends with one of ``contents``."""
    from hsn_sim.data.dataset import Dataset

    ds = Dataset.load(cache)
    picks = [
        i for i, c in enumerate(ds.clips) if c.split == split and c.content and any(c.content.endswith("_" + k) for k in contents)
    ]
    if not picks:
        raise ValueError(f"no {split} clips with content {contents} in {cache}")
    if max_clips and len(picks) > max_clips:
        picks = sorted(np.random.default_rng(seed).choice(picks, max_clips, replace=False).tolist())
    from hsn_sim.progress import progress

    motions = [ds.motion(i) for i in progress(picks, desc=f"reading {split} clips", unit=" clips")]
    library = MotionLibrary.from_motions(motions, show_progress=True)
    library.save(out)
    return library
