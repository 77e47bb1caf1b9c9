"""Tracker training end to end on a tiny budget: run layout, checkpoints, exact resume, export, evaluation
(Track-v0 here; Track-v1's run is in test_tracking_v1.py)."""

from __future__ import annotations

import json
import pickle
import zipfile

import numpy as np
import pytest

from hsn_sim.envs.library import MotionLibrary
from hsn_sim.io.load import load_motion
from hsn_sim.rl.policy import TrackerPolicy, export_policy
from hsn_sim.rl.train import V0_ENV_ID, TrackerConfig, check_compatible, latest_checkpoint, train_tracker


@pytest.fixture(scope="module")
def tiny_run(mocap, tmp_path_factory):
    root = tmp_path_factory.mktemp("train")
    walk = load_motion(mocap / "bandai-namco-1/data/dataset-1_walk_normal_001.bvh").slice(0, 60)
    MotionLibrary.from_motions([walk]).save(root / "lib.npz")
    config = TrackerConfig(
        motions=str(root / "lib.npz"),
        env_id=V0_ENV_ID,
        n_envs=2,
        timesteps=1024,
        n_steps=256,
        batch_size=256,
        n_epochs=1,
        net_arch=[32, 32],
        checkpoint_every=512,
        eval_every=512,
        eval_episodes=1,
        log_folder=str(root / "runs"),
    )
    run = train_tracker(config, progress_bar=False)
    return root, config, run


def tiny_v1_config(root, tmp_path, steps: int, **settings) -> TrackerConfig:
    """A Track-v1 run on the tiny library of ``tiny_run`` that checkpoints and validates once, after ``steps``."""
    from hsn_sim.rl.train import ENV_ID

    return TrackerConfig(
        motions=str(root / "lib.npz"),
        env_id=ENV_ID,
        n_steps=64,
        batch_size=64,
        n_epochs=1,
        net_arch=[32, 32],
        timesteps=steps,
        checkpoint_every=steps,
        eval_every=steps,
        validation_clips=1,
        log_folder=str(tmp_path / "runs"),
        **settings,
    )


def test_run_folder_has_the_rl_zoo_layout(tiny_run):
    _, _, run = tiny_run
    assert run.name == "Track-v0_1" and run.parent.name == "ppo"
    for name in ("Track-v0.zip", "vecnormalize.pkl", "config.yml", "evaluations.npz", "best_model.zip", "best_vecnormalize.pkl"):
        assert (run / name).is_file(), name
    assert (run / "checkpoints" / "rl_model_512_steps.zip").is_file()
    assert (run / "checkpoints" / "rl_model_vecnormalize_512_steps.pkl").is_file()
    assert list((run / "tensorboard").iterdir())


def test_resume_continues_steps_schedule_and_statistics(tiny_run):
    from stable_baselines3 import PPO

    _, config, run = tiny_run
    _, stats_path, steps = latest_checkpoint(run)
    assert steps == 1024
    with open(stats_path, "rb") as f:
        before = pickle.load(f).obs_rms.count
    evaluated = np.load(run / "evaluations.npz")["timesteps"].tolist()
    train_tracker(config, resume=str(run), progress_bar=False, timesteps=1536)
    model = PPO.load(run / "Track-v0.zip")
    assert model.num_timesteps == 1536
    # the schedule's progress is steps / total over the whole run (a fresh start would count from 512 steps)
    assert model._total_timesteps == 1536
    with open(run / "vecnormalize.pkl", "rb") as f:
        assert pickle.load(f).obs_rms.count > before  # statistics kept accumulating from the checkpoint
    assert len((run / "timing.json").read_text().splitlines()) == 2
    # the evaluation history goes on from where it was
    assert np.load(run / "evaluations.npz")["timesteps"].tolist()[: len(evaluated)] == evaluated
    assert len(np.load(run / "evaluations.npz")["timesteps"]) > len(evaluated)


def test_export_load_and_evaluate(tiny_run, tmp_path):
    from hsn_sim.rl.evaluate import evaluate_tracker

    root, config, run = tiny_run
    folder = export_policy(
        run / "best_model.zip",
        run / "best_vecnormalize.pkl",
        tmp_path / "policy",
        {"future_frames": 2, "termination_distance": 0.3},
    )
    with zipfile.ZipFile(folder / "model.zip") as z:  # no folder of the training machine in the file
        assert json.loads(z.read("data"))["tensorboard_log"] is None
    with zipfile.ZipFile(run / "best_model.zip") as z:
        assert json.loads(z.read("data"))["tensorboard_log"]
    policy = TrackerPolicy.load(folder)
    library = MotionLibrary.load(root / "lib.npz")
    report = evaluate_tracker(policy, library, videos=tmp_path / "videos", progress=False)
    assert report["episodes"] == 1 and 0 <= report["success_rate"] <= 1
    assert report["mean_joint_error_mm"] > 0 and (tmp_path / "videos" / "best.mp4").is_file()
    assert np.isfinite(report["feasibility_of_simulation"]["skate_speed"])


def test_a_checkpoint_is_exported_by_its_step_count(tiny_run, tmp_path, capsys):
    from hsn_sim.cli import main

    _, _, run = tiny_run
    out = tmp_path / "at512"
    assert main(["export", "tracker", str(run), "-o", str(out), "--checkpoint", "512"]) == 0
    meta = json.loads((out / "policy.json").read_text())
    assert meta["source_model"] == "rl_model_512_steps.zip" and meta["num_timesteps"] == 512
    assert main(["export", "tracker", str(run), "-o", str(tmp_path / "none"), "--checkpoint", "700"]) == 2
    err = capsys.readouterr().err
    assert "no checkpoint at 700 steps" in err and "512, 1,024" in err and not (tmp_path / "none").exists()
    with pytest.raises(SystemExit):
        main(["export", "tracker", str(run), "-o", str(tmp_path / "x"), "--checkpoint", "newest"])
    assert "give best, latest, final or a checkpoint's step count" in capsys.readouterr().err


def test_mismatched_policy_is_refused(tiny_run, tmp_path):
    _, _, run = tiny_run
    folder = export_policy(
        run / "best_model.zip",
        run / "best_vecnormalize.pkl",
        tmp_path / "policy",
        {"future_frames": 2, "termination_distance": 0.3},
    )
    meta = json.loads((folder / "policy.json").read_text())
    (folder / "policy.json").write_text(json.dumps({**meta, "obs_layout_version": 0}))
    with pytest.raises(ValueError, match="observation layout v0"):
        TrackerPolicy.load(folder)
    (folder / "policy.json").write_text(json.dumps({**meta, "future_frames": 3}))
    with pytest.raises(ValueError, match="observation size"):
        TrackerPolicy.load(folder)
    (folder / "policy.json").write_text(json.dumps(meta))
    (folder / "model.zip").write_bytes(b"garbage")
    with pytest.raises(ValueError, match="cannot load the policy files"):
        TrackerPolicy.load(folder)


def test_widened_policy_acts_as_before_and_normalises_new_inputs_like_the_nearest(tiny_run, tmp_path):
    """A policy without far frames, started on an observation with one: on the old inputs it acts and
    values exactly as before whatever the new inputs hold, and the new inputs are normalised by the
    statistics of the policy's own deterministic rollout."""
    import torch

    from hsn_sim.rl.train import make_vec_env, widened

    root, config, run = tiny_run
    start = export_policy(
        run / "Track-v0.zip", run / "vecnormalize.pkl", tmp_path / "start", {"future_frames": 2, "termination_distance": 0.3}
    )
    old = TrackerPolicy.load(start)
    wide = TrackerConfig(**{**config.__dict__, "far_frames": [6], "init_from": str(start)})
    envs = make_vec_env(MotionLibrary.load(root / "lib.npz"), wide, 0, 1)
    model, stats = widened(str(start), envs, wide, tmp_path, warmup_steps=64)
    n = old.model.observation_space.shape[0]
    assert stats.observation_space.shape == (n + 315,)
    assert np.array_equal(stats.obs_rms.var[:n], old.normalizer.obs_rms.var)
    replay, samples = make_vec_env(MotionLibrary.load(root / "lib.npz"), wide, 0, 1), []
    obs = replay.reset()
    for _ in range(64):
        action, _ = old.model.predict(old.normalizer.normalize_obs(obs[:, :n]), deterministic=True)
        obs, _, _, _ = replay.step(action)
        samples.append(obs[:, n:])
    assert np.allclose(stats.obs_rms.mean[n:], np.concatenate(samples).mean(axis=0))
    assert np.allclose(stats.obs_rms.var[n:], np.concatenate(samples).var(axis=0))
    rng = np.random.default_rng(0)
    obs = rng.normal(size=(4, n + 315)).astype(np.float32)
    stats.training = False
    for junk in (0.0, 50.0):
        wide_obs = obs.copy()
        wide_obs[:, n:] += junk
        acts, _ = model.predict(stats.normalize_obs(wide_obs), deterministic=True)
        old_acts, _ = old.model.predict(old.normalizer.normalize_obs(obs[:, :n]), deterministic=True)
        assert np.allclose(acts, old_acts, atol=1e-5)
        with torch.no_grad():
            values = model.policy.predict_values(torch.as_tensor(stats.normalize_obs(wide_obs)))
            old_values = old.model.policy.predict_values(torch.as_tensor(old.normalizer.normalize_obs(obs[:, :n])))
        assert torch.allclose(values, old_values, atol=1e-5)
    # exported with its far frame, it loads, fine-tunes as it is, and refuses a run without it
    model.save(tmp_path / "wide.zip")
    stats.save(str(tmp_path / "wide.pkl"))
    meta = {"future_frames": 2, "far_frames": [6], "termination_distance": 0.3}
    folder = export_policy(tmp_path / "wide.zip", tmp_path / "wide.pkl", tmp_path / "wide", meta)
    assert TrackerPolicy.load(folder).far_frames == (6,)
    assert check_compatible(str(folder), wide) is False
    with pytest.raises(ValueError, match=r"trained with far_frames=\[6\], this run has \[\]"):
        check_compatible(str(folder), config)


def test_fine_tuning_in_the_controller_loop(tiny_run, imported, tmp_path):
    from stable_baselines3 import PPO

    _, config, run = tiny_run
    start = export_policy(
        run / "Track-v0.zip", run / "vecnormalize.pkl", tmp_path / "start", {"future_frames": 2, "termination_distance": 0.3}
    )
    with open(start / "vecnormalize.pkl", "rb") as f:
        count_before = pickle.load(f).obs_rms.count
    tuned = TrackerConfig(
        **{
            **config.__dict__,
            "log_folder": str(tmp_path / "runs"),
            "timesteps": 512,
            "checkpoint_every": 512,
            "controller_envs": 1,
            "controller_cache": str(imported[0]),
            "init_from": str(start),
        }
    )
    new_run = train_tracker(tuned, progress_bar=False)
    model = PPO.load(new_run / "Track-v0.zip")
    assert model.num_timesteps == 512  # its own step count, not the start's
    with open(new_run / "vecnormalize.pkl", "rb") as f:
        # statistics go on from the start's: 512 steps' observations and each env's first one
        assert pickle.load(f).obs_rms.count == pytest.approx(count_before + 512 + tuned.n_envs)
    assert len(np.load(new_run / "evaluations.npz")["timesteps"]) == 1  # evaluated in the controller's loop
    with pytest.raises(ValueError, match="controller_envs must be between 0 and n_envs=2"):
        TrackerConfig(**{**tuned.__dict__, "controller_envs": 3})


def test_a_track_v1_run_with_environments_in_the_controllers_loop(tiny_run, imported, tmp_path):
    from stable_baselines3 import PPO

    from hsn_sim.rl.train import controller_generator, make_vec_env, start_sampler

    root, _, _ = tiny_run
    config = tiny_v1_config(
        root, tmp_path, 192, n_envs=3, controller_envs=1, controller_cache=str(imported[0]), controller_excluded_styles=[]
    )
    run = train_tracker(config, progress_bar=False)
    assert PPO.load(run / "Track-v1.zip").num_timesteps == 192
    with np.load(run / "checkpoints" / "rl_model_sampling_192_steps.npz") as f:
        assert f["attempts"].sum() > 0  # the batched part's sampler, found beneath the loop's part
    envs = make_vec_env(MotionLibrary.load(root / "lib.npz"), config, 0, 3, 1, controller_generator(config))
    assert envs.num_envs == 3 and start_sampler(envs) is envs.venv.parts[0].batch.sampler


def test_the_controllers_loop_refuses_a_cache_without_an_import(tmp_path):
    from hsn_sim.rl.train import ENV_ID, controller_generator

    config = TrackerConfig(motions="lib.npz", env_id=ENV_ID, controller_envs=1, controller_cache=str(tmp_path))
    with pytest.raises(FileNotFoundError, match=f"controller_cache {tmp_path}: no imported dataset"):
        controller_generator(config)


def test_a_track_v1_policy_starts_a_run_that_observes_far_frames(tiny_run, tmp_path):
    """A Track-v1 policy keeps its observation in its task tree, not in the top-level keys a Track-v0 policy has:
    the check reads it from there, so such a policy can start a run with far frames, which it then observes."""
    from hsn_sim.rl.train import export_run

    root, _, _ = tiny_run
    config = tiny_v1_config(root, tmp_path, 128, n_envs=2)
    run = train_tracker(config, progress_bar=False)
    start = export_run(run, tmp_path / "start", latest_checkpoint(run)[:2])
    assert TrackerPolicy.load(start).far_frames == ()

    def observing(**observation) -> TrackerConfig:
        task = {**config.task, "observation": {**config.task["observation"], **observation}}
        return TrackerConfig(**{**config.__dict__, "task": task, "init_from": str(start)})

    wide = observing(far_frames=[6])
    assert check_compatible(str(start), wide) is True
    with pytest.raises(ValueError, match="trained with future_frames=2, this run has 3"):
        check_compatible(str(start), observing(future_frames=3))
    with pytest.raises(ValueError, match="far_frames=\\[6\\] and phase_obs=False are hsn_sim/Track-v0's"):
        TrackerConfig(**{**config.__dict__, "far_frames": [6]})
    # its start sampler takes over the policy's failure statistics, as a resume does
    with np.load(start / "sampling.npz") as f:
        sampling = dict(f)
    sampling["attempts"][0] += 1000.0
    sampling["failures"][0] += 700.0
    np.savez(start / "sampling.npz", **sampling)
    wide_run = train_tracker(wide, progress_bar=False)
    with np.load(wide_run / "checkpoints" / "rl_model_sampling_128_steps.npz") as f:
        assert f["failures"][0] > 690.0  # the 700 failures, decayed over the run's few episodes
    widened_policy = TrackerPolicy.load(export_run(wide_run, tmp_path / "wide", latest_checkpoint(wide_run)[:2]))
    assert widened_policy.far_frames == (6,)
    assert widened_policy.model.observation_space.shape[0] > TrackerPolicy.load(start).model.observation_space.shape[0]


def test_a_policy_started_under_larger_action_scales_keeps_its_pd_targets(tiny_run, tmp_path):
    """--init-from a Track-v1 policy with another ``action`` section: the new action head times the new
    scales gives the old head times the old scales (the same PD targets) and the exploration noise in
    radians stays."""
    import torch

    from hsn_sim.envs.tracking.config import ActionConfig
    from hsn_sim.rl.train import action_scales, export_run, make_vec_env, widened
    from hsn_sim.sim.model import load_humanoid

    root, _, _ = tiny_run
    config = tiny_v1_config(root, tmp_path, 256, n_envs=2)  # its checkpoint comes after one update: Adam has moments
    run = train_tracker(config, progress_bar=False)
    start = export_run(run, tmp_path / "start", latest_checkpoint(run)[:2])
    old = TrackerPolicy.load(start)
    larger = {"fraction": 0.4, "low": 0.15, "high": 1.2}
    task = {**config.task, "action": larger}
    run_config = TrackerConfig(**{**config.__dict__, "task": task, "init_from": str(start)})
    assert check_compatible(str(start), run_config) is True
    old_scales, new_scales = action_scales(ActionConfig()), action_scales(ActionConfig(**larger))
    knee = load_humanoid().model.actuator("left_knee_flex").id
    assert (old_scales[knee], new_scales[knee]) == pytest.approx((0.6, 0.4 * 2.65))  # its range: -0.05 .. 2.6 rad
    model, stats = widened(str(start), make_vec_env(MotionLibrary.load(root / "lib.npz"), run_config, 0, 1), run_config, tmp_path)
    obs = torch.as_tensor(np.random.default_rng(2).normal(size=(8, old.model.observation_space.shape[0])).astype(np.float32))

    def head(policy):
        with torch.no_grad():
            latent = policy.mlp_extractor.forward_actor(policy.extract_features(obs, policy.pi_features_extractor))
            return policy.action_net(latent).numpy(), policy.log_std.exp().numpy()

    (mean, std), (old_mean, old_std) = head(model.policy), head(old.model.policy)
    assert np.allclose(mean * new_scales, old_mean * old_scales, atol=1e-5)
    assert np.allclose(std * new_scales, old_std * old_scales, atol=1e-6)
    assert not np.allclose(mean, old_mean)  # the head did change
    assert not check_compatible(str(start), TrackerConfig(**{**config.__dict__, "init_from": str(start)}))  # as it is

    # the run itself resumed with the larger scales (--resume RUN --task FILE): its latest checkpoint is
    # rescaled in place, Adam's moments of the head with it, and the change is logged
    import argparse

    from stable_baselines3 import PPO

    from hsn_sim.commands.tracker import _change_run_settings

    checkpoint = latest_checkpoint(run)[0]
    before = PPO.load(checkpoint).policy.optimizer.state_dict()["state"]
    (tmp_path / "task.yml").write_text("action: {fraction: 0.4, high: 1.2}\n")
    args = argparse.Namespace(
        motions=None, eval_motions=None, learning_rate=None, task=str(tmp_path / "task.yml"), ray=None, ray_workers=None,
        threads=None,
    )  # fmt: skip
    args.__dict__.update(
        dict.fromkeys(("controller_envs", "controller_exclude_styles", "controller_style", "controller_packaged_envs"))
    )
    _change_run_settings(run, args, tmp_path, tmp_path)
    resumed = PPO.load(checkpoint).policy
    assert np.allclose(head(resumed)[0] * new_scales, old_mean * old_scales, atol=1e-5)
    after = resumed.optimizer.state_dict()["state"]
    ids = {name: i for i, (name, _) in enumerate(resumed.named_parameters())}
    bias = ids["action_net.bias"]
    ratio = torch.as_tensor(old_scales / new_scales, dtype=torch.float32)
    assert torch.allclose(after[bias]["exp_avg"], before[bias]["exp_avg"] / ratio)
    assert torch.allclose(after[bias]["exp_avg_sq"], before[bias]["exp_avg_sq"] / ratio**2)
    log = (run / "changes.log").read_text()
    assert "action.fraction: 0.25 != 0.4" in log and "action head rescaled" in log


def test_a_policy_widened_in_its_hidden_layers_acts_and_values_as_before(tiny_run, tmp_path):
    """--init-from a 32-32 policy with net_arch 48-40: the same actions and values on any observation, the
    old weights in place and zeros from every new unit into an old one; fewer or narrower layers refused."""
    import torch

    from hsn_sim.rl.train import check_compatible, make_vec_env, widened

    root, config, run = tiny_run
    start = export_policy(
        run / "Track-v0.zip", run / "vecnormalize.pkl", tmp_path / "start", {"future_frames": 2, "termination_distance": 0.3}
    )
    old = TrackerPolicy.load(start)
    wide = TrackerConfig(**{**config.__dict__, "net_arch": [48, 40], "init_from": str(start)})
    assert check_compatible(str(start), wide)
    model, stats = widened(str(start), make_vec_env(MotionLibrary.load(root / "lib.npz"), wide, 0, 1), wide, tmp_path)
    assert model.policy.net_arch == {"pi": [48, 40], "vf": [48, 40]}
    assert np.array_equal(stats.obs_rms.mean, old.normalizer.obs_rms.mean)
    first = model.policy.state_dict()["mlp_extractor.policy_net.2.weight"]
    assert torch.equal(first[:32, :32], old.model.policy.state_dict()["mlp_extractor.policy_net.2.weight"])
    assert not first[:32, 32:].any() and first[32:].abs().sum() > 0  # new units feed only new units
    obs = np.random.default_rng(1).normal(size=(8, old.model.observation_space.shape[0])).astype(np.float32)
    stats.training = False
    acts, _ = model.predict(stats.normalize_obs(obs), deterministic=True)
    old_acts, _ = old.model.predict(old.normalizer.normalize_obs(obs), deterministic=True)
    assert np.allclose(acts, old_acts, atol=1e-5)
    with torch.no_grad():
        values = model.policy.predict_values(torch.as_tensor(stats.normalize_obs(obs)))
        old_values = old.model.policy.predict_values(torch.as_tensor(old.normalizer.normalize_obs(obs)))
    assert torch.allclose(values, old_values, atol=1e-5)
    assert not check_compatible(str(start), TrackerConfig(**{**wide.__dict__, "net_arch": [32, 32]}))  # as it is
    for arch in ([16, 32], [48, 40, 8]):
        with pytest.raises(ValueError, match="none narrower"):
            check_compatible(str(start), TrackerConfig(**{**wide.__dict__, "net_arch": arch}))


def test_act_batch_gives_sb3_predicts_actions():
    """The shipped tracker's fast inference path against SB3's ``predict``: the same actions, bit for bit,
    deterministic and sampled (same torch seed), on observations wide enough to hit the action bounds."""
    import torch

    from hsn_sim.paths import packaged_or_path

    policy = TrackerPolicy.load(packaged_or_path("tracker"))
    size = policy.model.observation_space.shape[0]
    obs = (np.random.default_rng(0).normal(size=(64, size)) * np.geomspace(0.1, 1e3, 64)[:, None]).astype(np.float32)
    normalized = policy.normalizer.normalize_obs(obs)
    expected, _ = policy.model.predict(normalized, deterministic=True)
    space = policy.model.action_space
    assert np.any((expected == space.low) | (expected == space.high))  # the clipping is exercised
    np.testing.assert_array_equal(policy.act_batch(obs), expected)
    np.testing.assert_array_equal(policy.act(obs[3]), policy.model.predict(normalized[3], deterministic=True)[0])
    torch.manual_seed(7)
    sampled, _ = policy.model.predict(normalized, deterministic=False)
    torch.manual_seed(7)
    np.testing.assert_array_equal(policy.act_batch(obs, deterministic=False), sampled)


def test_update_threads_gives_torch_its_threads_in_updates_and_one_while_collecting():
    """UpdateThreads: PPO's update runs with the run's threads, the rollout with one (where the physics pool
    has the cores); the counts are read inside PPO's own collect and train."""
    import gymnasium as gym
    import torch
    from stable_baselines3 import PPO
    from stable_baselines3.common.callbacks import BaseCallback, CallbackList

    from hsn_sim.rl.train import UpdateThreads

    seen = {"collect": set(), "train": set()}

    class Record(BaseCallback):
        def _on_step(self) -> bool:
            seen["collect"].add(torch.get_num_threads())
            return True

    class RecordingPPO(PPO):
        def train(self) -> None:
            seen["train"].add(torch.get_num_threads())
            super().train()

    before = torch.get_num_threads()
    try:
        torch.set_num_threads(3)  # neither count: both phases must set theirs
        model = RecordingPPO("MlpPolicy", gym.make("Pendulum-v1"), n_steps=16, batch_size=16, n_epochs=1, seed=0)
        model.learn(48, callback=CallbackList([UpdateThreads(2), Record()]))
    finally:
        torch.set_num_threads(before)
    assert seen == {"collect": {1}, "train": {2}}
