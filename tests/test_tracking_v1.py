"""hsn_sim/Track-v1 and its batched VecEnv: equality step for step, automatic reset and bootstrapping,
the config round trip, each reward term on hand-computed cases, sampling, refusals."""

from __future__ import annotations

import dataclasses
import json
from pathlib import Path

import gymnasium as gym
import numpy as np
import pytest

import hsn_sim  # noqa: F401  (registers the environments)
from hsn_sim.envs.library import CLIP_FIELDS, MotionLibrary
from hsn_sim.envs.tracking import BatchedTrackingEnv, TrackingConfig, TrackingEnv
from hsn_sim.envs.tracking import rewards as R
from hsn_sim.envs.tracking.config import NO_PERTURBATIONS, ActionConfig, RewardConfig, SamplingConfig, Term, TerminationConfig
from hsn_sim.envs.tracking.motions import ReferenceBank, StartSampler
from hsn_sim.envs.tracking.references import held, packaged_library, standing_pose
from hsn_sim.envs.tracking.state import RefFrame, SimState
from tests.scripts import load_script

ROOT = Path(__file__).resolve().parents[1]

FIXED = TrackingConfig(sampling=SamplingConfig(adaptive=False))  # each single env keeps its own statistics
NO_LOOP_CHANGE = {
    "controller_envs": None,
    "controller_exclude_styles": None,
    "controller_style": None,
    "controller_packaged_envs": None,
}


@pytest.fixture(scope="module")
def library() -> MotionLibrary:
    return packaged_library()


def test_batched_env_equals_single_envs_step_for_step(library):
    n, seed = 3, 11
    venv = BatchedTrackingEnv(library, n, FIXED, threads=2)
    venv.seed(seed)
    obs = venv.reset()
    singles = [gym.make("hsn_sim/Track-v1", motions=library, config=FIXED, max_episode_steps=40) for _ in range(n)]
    venv.config = dataclasses.replace(FIXED, episode_seconds=40 / 30)  # the same time limit
    single_obs = [e.reset(seed=seed + i)[0] for i, e in enumerate(singles)]
    assert np.array_equal(obs, np.array(single_obs))
    rng = np.random.default_rng(0)
    episodes = truncations = 0
    for _ in range(150):
        actions = rng.uniform(-0.2, 0.2, (n, 35)).astype(np.float32)
        obs, rewards, dones, infos = venv.step(actions)
        for i, env in enumerate(singles):
            o, r, terminated, truncated, _ = env.step(actions[i])
            assert rewards[i] == np.float32(r)
            assert dones[i] == (terminated or truncated)
            if terminated or truncated:
                episodes += 1
                truncations += truncated
                assert infos[i]["TimeLimit.truncated"] == (truncated and not terminated)
                assert np.array_equal(infos[i]["terminal_observation"], o)
                o, _ = env.reset()
            assert np.array_equal(obs[i], o)
    assert episodes >= n and truncations >= 1  # both kinds of episode end were compared


def test_truncated_step_bootstraps_the_value(library):
    """PPO's rollout adds gamma * V(terminal observation) to the reward of a time-limit step, and only there."""
    import torch
    from stable_baselines3 import PPO

    config = dataclasses.replace(FIXED, episode_seconds=5 / 30, perturbation=NO_PERTURBATIONS)
    venv = BatchedTrackingEnv(library, 2, config)
    model = PPO("MlpPolicy", venv, n_steps=8, batch_size=16, gamma=0.9, policy_kwargs={"net_arch": [16]}, seed=0)
    seen = []
    original = venv.step_wait

    def recording_step_wait():
        out = original()
        seen.append((out[1].copy(), [dict(i) for i in out[3]]))
        return out

    venv.step_wait = recording_step_wait
    _, callback = model._setup_learn(8, callback=None)
    callback.on_training_start(locals(), globals())
    model.collect_rollouts(model.env, callback, model.rollout_buffer, n_rollout_steps=8)
    rewards = model.rollout_buffer.rewards
    for step, (raw, infos) in enumerate(seen):
        for env in range(2):
            if infos[env].get("TimeLimit.truncated"):
                with torch.no_grad():
                    value = model.policy.predict_values(torch.as_tensor(infos[env]["terminal_observation"][None]))
                assert step == 4  # the fifth step of each episode hits the limit of 5 steps
                assert rewards[step, env] == pytest.approx(raw[env] + 0.9 * float(value), rel=1e-5)
            else:
                assert rewards[step, env] == raw[env]
    assert all(seen[4][1][env].get("TimeLimit.truncated") for env in range(2))


def test_config_round_trips_through_json():
    config = TrackingConfig(reward=RewardConfig(terms=(Term("pose", 1.0, 2.0), Term("foot_slip", 0.5, 3.0))))
    back = TrackingConfig.from_dict(json.loads(json.dumps(config.to_dict())))
    assert back == config and back.differences(config) == []
    changed = dataclasses.replace(config, episode_seconds=20.0)
    assert config.differences(changed) == ["episode_seconds: 10.0 != 20.0"]
    assert [d.split(":")[0] for d in TrackingConfig().differences(config)] == ["reward.terms"]
    with pytest.raises(ValueError, match="unknown setting"):
        TrackingConfig.from_dict({"physics": {"physics_hz": 120, "warp": 3}})
    with pytest.raises(ValueError, match="unknown reward term.*known: \\['body_position', 'com'"):
        RewardConfig(terms=(Term("posture", 1.0, 1.0),))
    with pytest.raises(ValueError, match="multiple of control_hz"):
        TrackingConfig.from_dict({"physics": {"physics_hz": 100}})


def test_merged_changes_only_the_settings_named():
    base = TrackingConfig()
    terms = [{"name": "body_position", "weight": 0.5, "scale": 100.0}]
    merged = base.merged({"termination": {"distance": 0.3}, "reward": {"terms": terms}})
    assert sorted(d.split(":")[0] for d in base.differences(merged)) == ["reward.terms", "termination.distance"]
    assert merged.termination == TerminationConfig(distance=0.3) and merged.reward.terms == (Term("body_position", 0.5, 100.0),)
    with pytest.raises(ValueError, match="task.termination: unknown setting.*'distnce'"):
        base.merged({"termination": {"distnce": 0.3}})
    with pytest.raises(ValueError, match="unknown reward term"):
        base.merged({"reward": {"terms": [{"name": "posture", "weight": 1.0, "scale": 1.0}]}})


@pytest.mark.parametrize("task_file", sorted((ROOT / "scripts" / "tracker_tasks").glob("*.yml")), ids=lambda p: p.name)
def test_each_task_file_applies_to_the_shipped_policy_as_written(task_file):
    from hsn_sim.commands.tracker import _resumed_task, _task_overrides

    overrides = _task_overrides(str(task_file))
    saved = json.loads((ROOT / "policies" / "tracker" / "policy.json").read_text())["task"]
    before, after = _resumed_task(saved, overrides, str(task_file))
    assert {d.split(".")[0] for d in before.differences(after)} <= set(overrides)
    for section, settings in overrides.items():
        if section == "reward":
            assert after.reward.terms == tuple(Term(**t) for t in settings["terms"])
            continue
        for name, value in settings.items():
            assert getattr(getattr(after, section), name) == (tuple(value) if isinstance(value, list) else value)


def _states(n=1):
    z = np.zeros
    sim = SimState(
        joint_pos=z((n, 35)),
        joint_vel=z((n, 35)),
        root_lin_vel=z((n, 3)),
        root_ang_vel=z((n, 3)),
        body_pos=z((n, 21, 3)),
        body_rot=np.tile(np.eye(3), (n, 21, 1, 1)),
        body_vel=z((n, 21, 3)),
        body_angvel=z((n, 21, 3)),
        com_vel=z((n, 3)),
        foot_vel=z((n, 2, 3)),
        foot_contact=np.zeros((n, 2), bool),
    )
    ref = RefFrame(**{f.name: getattr(sim, f.name).copy() for f in dataclasses.fields(RefFrame)})
    return sim, ref


def test_reward_terms_on_hand_computed_cases():
    sim, ref = _states()
    ref.joint_pos[0, :3] = [0.1, -0.2, 0.3]  # 0.01 + 0.04 + 0.09
    assert R.pose(sim, ref)[0] == pytest.approx(0.14)
    ref.joint_vel[0, 5] = 2.0
    assert R.velocity(sim, ref)[0] == pytest.approx(4.0)
    ref.body_pos[0, 0] = [0.3, 0.4, 0.0]  # the pelvis is not an end effector: 0.25 m^2 only in root
    ref.body_pos[0, 8] = [0.1, 0.0, 0.0]  # left wrist (canonical index 8)
    assert R.end_effector(sim, ref)[0] == pytest.approx(0.01)
    c, s = np.cos(0.5), np.sin(0.5)
    ref.body_rot[0, 0] = [[c, -s, 0], [s, c, 0], [0, 0, 1]]  # 0.5 rad about z
    ref.root_lin_vel[0] = [1.0, 0, 0]
    ref.root_ang_vel[0] = [0, 0, 2.0]
    assert R.root(sim, ref)[0] == pytest.approx(0.25 + 0.1 * 0.25 + 0.01 * 1.0 + 0.001 * 4.0)
    ref.com_vel[0] = [0.0, 0.3, 0.4]
    assert R.com(sim, ref)[0] == pytest.approx(0.25)
    sim.foot_vel[0] = [[0.3, 0.4, 5.0], [1.0, 0.0, 0.0]]  # vertical speed does not count
    sim.foot_contact[0] = [True, False]  # a foot in the air may move
    assert R.foot_slip(sim, ref)[0] == pytest.approx(0.25)
    # every body, in the world: pelvis 0.25 m^2 + left wrist 0.01 m^2 over 21 bodies
    assert R.body_position(sim, ref)[0] == pytest.approx(0.26 / 21)
    terms = (Term("pose", 0.5, 2.0), Term("com", 0.25, 10.0))
    values = R.reward_terms(terms, sim, ref)
    assert values[0] == pytest.approx([np.exp(-0.28), np.exp(-2.5)])
    assert R.total_reward(terms, values)[0] == pytest.approx(0.5 * np.exp(-0.28) + 0.25 * np.exp(-2.5))


def test_track_v1_with_no_arguments_passes_the_env_checker():
    from gymnasium.utils.env_checker import check_env

    env = gym.make("hsn_sim/Track-v1")
    check_env(env.unwrapped, skip_render_check=True)
    obs, info = env.reset(seed=0)
    assert obs.shape == (943,) and info["clip"]


def test_bad_actions_and_options_are_refused(library):
    env = TrackingEnv(library)
    env.reset(seed=0)
    with pytest.raises(ValueError, match="shape"):
        env.step(np.zeros(34))
    bad = np.zeros(35)
    bad[4] = np.nan
    with pytest.raises(ValueError, match=r"NaN or inf at \(env, actuator\) \[\[0, 4\]\]"):
        env.step(bad)
    for bad in (11, -1, 1.5, True):
        with pytest.raises(ValueError, match=r"options\['clip'\] = .*: give a clip index 0 to 10"):
            env.reset(options={"clip": bad})
    with pytest.raises(ValueError, match=r"options\['frame'\] = 500: clip .* starts at frames 0 to"):
        env.reset(options={"clip": 0, "frame": 500})


def test_step_at_the_reference_end_is_refused_and_after_a_fall_warned(library):
    env = TrackingEnv(library, FIXED.evaluation())
    last = len(library.clips[2]) - 2
    env.reset(seed=0, options={"clip": 2, "frame": last})
    _, _, terminated, truncated, info = env.step(np.zeros(35))
    assert truncated and not terminated and info["reference_ended"]
    with pytest.raises(RuntimeError, match="after the reference ended"):
        env.step(np.zeros(35))
    env.reset(seed=0, options={"clip": 0, "frame": 0})
    for _ in range(200):  # PD on a walk's reference alone does not balance
        _, _, terminated, _, _ = env.step(np.zeros(35))
        if terminated:
            break
    assert terminated
    with pytest.warns(UserWarning, match="after the episode ended"):
        env.step(np.zeros(35))


def test_standing_held_by_pd_alone():
    """A standing reference: PD on it (zero action) stands 10 s at the default rate without perturbations."""
    clip = held(standing_pose(), 10.0)
    assert np.all(clip.qvel == 0) and np.all(clip.body_vel == 0)
    env = TrackingEnv(MotionLibrary([clip]), FIXED.evaluation())
    env.reset(seed=0, options={"clip": 0, "frame": 0})
    for _ in range(len(clip) - 1):
        _, _, terminated, truncated, info = env.step(np.zeros(35))
        assert not terminated
    assert truncated and info["body_error"] < 0.02


def test_a_velocity_lead_moves_the_pd_targets_ahead_and_cuts_the_servos_lag(library):
    """target = q_ref(t + 1) + lead * dq_ref(t + 1) + scale * a, clipped to the ranges; on the packaged
    run (knees up to 16 rad/s) zero actions with the lead kv / kp - 1 / 30 follow the legs closer."""
    run = next(i for i, c in enumerate(library.clips) if "run" in c.name)
    lag = {}
    for lead in (0.0, 0.067):
        config = dataclasses.replace(FIXED.evaluation(), action=ActionConfig(velocity_lead=lead))
        env = TrackingEnv(library, config)
        env.reset(seed=0, options={"clip": run, "frame": 10})
        core = env.batch
        g = core.bank.start[run] + 11
        action = np.linspace(-1.0, 1.0, 35)
        env.step(action)
        expected = core.bank.qpos[g, core.actuator_qpos] + lead * core.bank.qvel[g, core.actuator_dof]
        expected = np.clip(expected + core.action_scale * action, core.ctrl_low, core.ctrl_high)
        np.testing.assert_allclose(core.datas[0].ctrl, expected)
        env.reset(seed=0, options={"clip": run, "frame": 10})
        legs = [a for a in range(35) if any(k in env.batch.models[0].actuator(a).name for k in ("knee", "hip_flex"))]
        errors = []
        for t in range(8):
            env.step(np.zeros(35))
            g = core.bank.start[run] + 11 + t
            errors.append(np.abs(core.qpos[0, core.actuator_qpos] - core.bank.qpos[g, core.actuator_qpos])[legs])
        lag[lead] = float(np.mean(errors))
    assert lag[0.067] < 0.6 * lag[0.0], lag
    with pytest.raises(ValueError, match="velocity_lead is in seconds"):
        ActionConfig(velocity_lead=1.0)


def test_a_loaded_library_and_its_bank_hold_one_copy_of_the_frames(library, tmp_path):
    library.save(tmp_path / "lib.npz")
    loaded = MotionLibrary.load(tmp_path / "lib.npz")
    bank = ReferenceBank(loaded, 30)
    for k, (clip, original) in enumerate(zip(loaded.clips, library.clips, strict=True)):
        for field in CLIP_FIELDS:
            assert np.shares_memory(getattr(clip, field), getattr(bank, field)), (k, field)
            saved = getattr(original, field).astype(np.float32).astype(np.float64)  # the file holds float32
            assert np.array_equal(getattr(clip, field), saved), (k, field)
            assert np.array_equal(getattr(bank, field)[bank.start[k] : bank.last[k] + 1], saved), (k, field)
    # clips that do not view one whole array in order (a subset, or built in memory) are copied
    for other in (loaded.subset(3, seed=1), library):
        bank = ReferenceBank(other, 30)
        for k, clip in enumerate(other.clips):
            assert not np.shares_memory(clip.body_rot, bank.body_rot), k
            assert np.array_equal(bank.body_rot[bank.start[k] : bank.last[k] + 1], clip.body_rot), k


def test_start_sampler_follows_failures_with_a_uniform_floor(library):
    bank = ReferenceBank(library, 30)
    sampler = StartSampler(bank, SamplingConfig(uniform_share=0.25, preceding_weight=0.5), 30)
    n = len(sampler)
    assert np.allclose(sampler.probabilities(), sampler.base)
    assert np.allclose(np.bincount(sampler.bin_clip, weights=sampler.base), 1 / len(library))  # the clips' weights are equal
    sampler.record([(1, 0, 95, True)])  # clip 1, failed at frame 95: bin 3 of that clip (30-frame bins)
    b = sampler.clip_first_bin[1] + 3
    p = sampler.probabilities()
    score = np.zeros(n)  # failures / (attempts + 1): bins 0-3 of clip 1 were attempted once
    score[b] = 1.0 / 2.0
    score[b - 1] = 0.5 / 2.0  # the preceding bin shares the failure by preceding_weight
    assert np.allclose(p, 0.25 * sampler.base + 0.75 * score / score.sum())
    rng = np.random.default_rng(0)
    draws = [sampler.sample(rng) for _ in range(4000)]
    in_bin = np.mean([c == 1 and 90 <= f < 120 for c, f in draws])
    assert in_bin == pytest.approx(p[b], abs=0.03)


def test_weight_failures_lets_a_clips_weight_scale_its_failure_share(library):
    weights = np.ones(len(library))
    weights[2] = 3.0
    bank = ReferenceBank(MotionLibrary(library.clips, weights), 30)
    episodes = [(1, 0, 40, True), (2, 0, 40, True)]  # both failed in their bin 1, bin 0 attempted too
    plain = StartSampler(bank, SamplingConfig(uniform_share=0.25, preceding_weight=0.5), 30)
    weighted = StartSampler(bank, SamplingConfig(uniform_share=0.25, preceding_weight=0.5, weight_failures=True), 30)
    for sampler in (plain, weighted):
        sampler.record(episodes)
    share = {}
    for name, sampler in (("plain", plain), ("weighted", weighted)):
        p = sampler.probabilities() - 0.25 * sampler.base  # the failure share alone
        share[name] = [p[sampler.clip_first_bin[k] : sampler.clip_last_bin[k] + 1].sum() for k in (1, 2)]
    # each clip's bins score 1/2 + 0.5/2; plain: the two clips halve the 0.75
    assert share["plain"] == pytest.approx([0.375, 0.375])
    # weighted: scores x base; clip 2's bins have 3x clip 1's base if both clips have as many bins
    ratio = weighted.base[weighted.clip_first_bin[2]] / weighted.base[weighted.clip_first_bin[1]]
    assert share["weighted"] == pytest.approx([0.75 / (1 + ratio), 0.75 * ratio / (1 + ratio)])
    assert ratio == pytest.approx(3.0 * plain.clip_bins[1] / plain.clip_bins[2])


def test_a_clip_of_weight_zero_never_starts_an_episode_whatever_its_failures(library):
    config = SamplingConfig(uniform_share=0.25, preceding_weight=0.5)
    old = StartSampler(ReferenceBank(library, 30), config, 30)
    old.record([(1, 0, 95, True), (2, 0, 40, True)])
    weights = np.ones(len(library))
    weights[1] = 0.0  # clip 1 left out by its weight; its failure stays in the statistics
    new = StartSampler(ReferenceBank(MotionLibrary(library.clips, weights), 30), config, 30)
    assert new.load_state(old.state(named=True)) == len(library)
    p = new.probabilities()
    ones = slice(new.clip_first_bin[1], new.clip_last_bin[1] + 1)
    assert new.failures[ones].sum() > 0 and not p[ones].any()
    b = new.clip_first_bin[2] + 1  # clip 2 failed at frame 40: its bin 1, attempted with bin 0
    score = np.zeros(len(new))
    score[b], score[b - 1] = 1.0 / 2.0, 0.5 / 2.0
    assert np.allclose(p, 0.25 * new.base + 0.75 * score / score.sum())
    rng = np.random.default_rng(0)
    assert all(new.sample(rng)[0] != 1 for _ in range(2000))
    only = StartSampler(ReferenceBank(MotionLibrary(library.clips, weights), 30), config, 30)
    only.record([(1, 0, 95, True)])  # the only failures are a weightless clip's: the base alone
    assert np.allclose(only.probabilities(), only.base)


def test_a_sampler_of_another_library_takes_over_the_statistics_of_the_clips_both_hold(library):
    config = SamplingConfig(uniform_share=0.25, preceding_weight=0.5)
    old = StartSampler(ReferenceBank(library, 30), config, 30)
    old.record([(1, 0, 95, True), (2, 0, 40, False)])
    state = old.state(named=True)
    assert list(state["names"]) == [c.name for c in library.clips]
    # the new library: clip 0 left out, the others in another order, one clip of its own
    clips = [library.clips[2], held(standing_pose(), 5.0, name="new standing"), library.clips[1]]
    new = StartSampler(ReferenceBank(MotionLibrary(clips), 30), config, 30)
    assert new.load_state(state) == 2
    for k, was in ((0, 2), (2, 1)):  # the clip's bins, where they lie in each library
        a, b = new.clip_first_bin[k], new.clip_last_bin[k] + 1
        c = old.clip_first_bin[was]
        np.testing.assert_array_equal(new.attempts[a:b], old.attempts[c : c + b - a])
        np.testing.assert_array_equal(new.failures[a:b], old.failures[c : c + b - a])
    fresh = slice(new.clip_first_bin[1], new.clip_last_bin[1] + 1)
    assert not new.attempts[fresh].any() and not new.failures[fresh].any()
    assert new.failures.sum() == old.failures.sum() > 0  # clip 1's failure came along
    with pytest.raises(ValueError, match="bins"):
        new.load_state({k: v for k, v in state.items() if k in ("attempts", "failures")})  # unnamed: whole or nothing


def test_a_v1_run_validates_checkpoints_its_sampler_and_resumes(library, tmp_path, monkeypatch):
    from stable_baselines3 import PPO

    from hsn_sim.rl.train import TrackerConfig, train_tracker

    library.save(tmp_path / "lib.npz")
    config = TrackerConfig(
        motions=str(tmp_path / "lib.npz"),
        eval_motions=str(tmp_path / "lib.npz"),
        n_envs=4,
        n_steps=32,
        batch_size=64,
        n_epochs=1,
        net_arch=[32, 32],
        timesteps=256,
        checkpoint_every=128,
        eval_every=128,
        validation_clips=2,
        log_folder=str(tmp_path / "runs"),
    )
    run = train_tracker(config, progress_bar=False)
    assert run.name == "Track-v1_1"
    for name in ("Track-v1.zip", "vecnormalize.pkl", "best_model.zip", "best_vecnormalize.pkl", "validation.csv"):
        assert (run / name).is_file(), name
    rows = (run / "validation.csv").read_text().splitlines()
    assert rows[0].startswith("steps,wall_seconds,success_rate") and [r.split(",")[0] for r in rows[1:]] == ["128", "256"]
    with np.load(run / "checkpoints" / "rl_model_sampling_256_steps.npz") as f:
        saved = dict(f)
    assert saved["attempts"].sum() > 0  # episodes ended and were recorded

    loaded = {}
    original = StartSampler.load_state

    def spying(self, state):
        taken = original(self, state)
        loaded["attempts"] = self.attempts.copy()
        return taken

    monkeypatch.setattr(StartSampler, "load_state", spying)
    train_tracker(config, resume=str(run), progress_bar=False, timesteps=384)
    assert np.array_equal(loaded["attempts"], saved["attempts"])  # the sampler resumed with its statistics
    assert PPO.load(run / "Track-v1.zip").num_timesteps == 384
    assert len((run / "validation.csv").read_text().splitlines()) == 4

    # a milestone exported into a policy folder resumes on another machine, in a new run folder
    from hsn_sim.rl.policy import TrackerPolicy
    from hsn_sim.rl.train import export_run, latest_checkpoint, run_from_policy, saved_config

    milestone = export_run(run, tmp_path / "milestone", latest_checkpoint(run)[:2])
    assert TrackerPolicy.load(milestone).task == config.tracking
    earlier = export_run(
        run,
        tmp_path / "at_256",
        (run / "checkpoints" / "rl_model_256_steps.zip", run / "checkpoints" / "rl_model_vecnormalize_256_steps.pkl"),
    )
    assert [r.split(",")[0] for r in (earlier / "validation.csv").read_text().splitlines()[1:]] == [
        "128",
        "256",
    ]  # its curve ends there
    assert json.loads((milestone / "policy.json").read_text())["num_timesteps"] == 384
    loaded.clear()
    saved = (milestone / "training.yml").read_text()
    assert "lib.npz" in saved and str(tmp_path) not in saved  # no paths of this machine
    with pytest.raises(FileNotFoundError, match="give --motions/--eval-motions"):
        run_from_policy(milestone, tmp_path / "elsewhere")
    library_path = str(tmp_path / "lib.npz")
    second = run_from_policy(milestone, tmp_path / "elsewhere", library_path, library_path)
    train_tracker(config, resume=str(second), progress_bar=False, timesteps=512)
    with np.load(milestone / "sampling.npz") as f:
        assert np.array_equal(loaded["attempts"], f["attempts"])
    assert PPO.load(second / "Track-v1.zip").num_timesteps == 512
    assert list((second / "tensorboard").glob("*/events.out.tfevents.*"))  # its own folder, not the first run's
    assert len((second / "validation.csv").read_text().splitlines()) == 5  # the curve goes on
    third = run_from_policy(milestone, tmp_path / "elsewhere", library_path, library_path, str(tmp_path / "cache"))
    assert saved_config(third).controller_cache == str(tmp_path / "cache")  # this machine's, for loop environments


def test_a_resumed_run_forgets_the_validations_after_its_checkpoint(library, tmp_path):
    from hsn_sim.rl.train import VALIDATION_FIELDS, TrackerConfig, ValidationCallback

    rows = [f"{s},{w},{r},100.0,0.0,64" for s, w, r in ((100, 10.0, 0.5), (200, 20.0, 0.6), (300, 30.0, 0.9))]
    (tmp_path / "validation.csv").write_text("\n".join([",".join(VALIDATION_FIELDS), *rows]) + "\n")
    callback = ValidationCallback(library, TrackerConfig(motions=""), tmp_path, resumed_at=200)
    kept = (tmp_path / "validation.csv").read_text().splitlines()
    assert [r.split(",")[0] for r in kept[1:]] == ["100", "200"]  # 300 is taken again from the checkpoint at 200
    assert callback.best == (0.6, -100.0) and callback.wall_offset == 20.0


def test_a_resume_goes_on_at_a_changed_learning_rate_and_logs_it(tmp_path):
    import argparse

    import yaml

    from hsn_sim.commands.tracker import _change_run_settings
    from hsn_sim.rl.train import learning_rate_schedule, saved_config

    run = tmp_path / "Track-v1_1"
    run.mkdir()
    (run / "config.yml").write_text(yaml.safe_dump({"motions": "a.npz", "learning_rate": 2e-4, "timesteps": 100}))
    args = argparse.Namespace(
        motions=None, eval_motions=None, learning_rate=1e-4, task=None, ray=None, ray_workers=None, threads=1,
        **NO_LOOP_CHANGE,
    )  # fmt: skip
    _change_run_settings(run, args, tmp_path, tmp_path)
    config = saved_config(run, None)
    assert config.learning_rate == 1e-4 and config.motions == "a.npz" and config.threads == 1
    assert learning_rate_schedule(config)(0.5) == pytest.approx(0.5e-4)
    assert "'learning_rate': 0.0001" in (run / "changes.log").read_text()


def test_a_resume_goes_on_with_changed_task_settings_but_keeps_its_observation(tmp_path):
    import argparse

    import yaml

    from hsn_sim.commands.tracker import _change_run_settings
    from hsn_sim.rl.train import saved_config

    run = tmp_path / "Track-v1_1"
    run.mkdir()
    (run / "config.yml").write_text(yaml.safe_dump({"motions": "a.npz", "timesteps": 100, "task": TrackingConfig().to_dict()}))
    task = tmp_path / "task.yml"
    task.write_text("termination: {distance: 0.3}\nreward:\n  terms:\n  - {name: body_position, weight: 1.0, scale: 100.0}\n")
    args = argparse.Namespace(
        motions=None, eval_motions=None, learning_rate=None, task=str(task), ray=None, ray_workers=None, threads=None,
        **NO_LOOP_CHANGE,
    )  # fmt: skip
    _change_run_settings(run, args, tmp_path, tmp_path)
    tracking = saved_config(run, None).tracking
    assert tracking.termination.distance == 0.3 and tracking.reward.names == ("body_position",)
    assert tracking.observation == TrackingConfig().observation
    assert "termination.distance: 0.5 != 0.3" in (run / "changes.log").read_text()
    task.write_text("observation: {future_frames: 3}\n")
    with pytest.raises(ValueError, match="keeps its observation"):
        _change_run_settings(run, args, tmp_path, tmp_path)


def test_a_resume_goes_on_with_environments_in_the_controllers_loop(tmp_path):
    import argparse

    import yaml

    from hsn_sim.commands.tracker import _change_run_settings
    from hsn_sim.rl.train import TrackerConfig, saved_config

    run = tmp_path / "Track-v1_1"
    run.mkdir()
    saved = {"motions": "a.npz", "timesteps": 100, "n_envs": 64, "controller_cache": "hsn_sim"}  # as exported
    (run / "config.yml").write_text(yaml.safe_dump(saved))
    args = argparse.Namespace(
        motions=None, eval_motions=None, learning_rate=None, task=None, ray=None, ray_workers=None, threads=None,
        controller_envs=2, controller_exclude_styles=(), controller_style="random", controller_packaged_envs=1,
    )  # fmt: skip
    _change_run_settings(run, args, tmp_path, tmp_path / "cache")
    config = saved_config(run, None)
    assert config.controller_envs == 2 and config.controller_excluded_styles == [] and config.controller_style == "random"
    assert config.controller_packaged_envs == 1
    assert config.controller_cache == str(tmp_path / "cache")
    assert "'controller_envs': 2" in (run / "changes.log").read_text()
    with pytest.raises(ValueError, match="at least one batched env of n_envs=64"):
        TrackerConfig(motions="", controller_envs=64)
    with pytest.raises(ValueError, match="give controller_envs too"):
        TrackerConfig(motions="", controller_style="random")
    with pytest.raises(ValueError, match="controller_packaged_envs must be between 0 and controller_envs=2, got 3"):
        TrackerConfig(motions="", controller_envs=2, controller_packaged_envs=3)


def test_loop_environments_on_the_packaged_walks_plan_as_the_controller_does_with_nothing_imported(library):
    from hsn_sim.controller.setup import demo_bank
    from hsn_sim.rl.train import TrackerConfig, make_vec_env

    config = TrackerConfig(motions="", n_envs=4, n_steps=512, controller_envs=2, controller_packaged_envs=2)
    venv = make_vec_env(library, config, 0, 4, 2, generator=None)  # no imported bank needed: every loop env is packaged
    batched, loop = venv.venv.parts
    assert (batched.num_envs, loop.num_envs) == (2, 2)
    bank = demo_bank(None)
    for env in loop.envs:
        inner = env.unwrapped
        assert inner.style is None and len(inner.generator.bank) == len(bank) == 351
        assert {c.group for c in inner.generator.bank.dataset.clips} == {"pybullet"}
    obs = venv.reset()
    obs, _, _, _ = venv.step(np.zeros((4, 35), dtype=np.float32))
    assert obs.shape == (4, venv.observation_space.shape[0]) and np.isfinite(obs).all()
    from hsn_sim.generator.search import packaged_bank

    with pytest.raises(ValueError, match="none of the contents \\['dance'\\] is packaged"):
        packaged_bank(contents=("dance",))  # not the packaged clips instead


def test_the_cli_resumes_a_loop_run_with_its_plans_styled(tmp_path, monkeypatch):
    import yaml

    import hsn_sim.rl.train
    from hsn_sim.cli import main

    run = tmp_path / "Track-v1_1"
    run.mkdir()
    saved = {"motions": "a.npz", "timesteps": 100, "n_envs": 64, "controller_envs": 16, "controller_cache": "c"}
    (run / "config.yml").write_text(yaml.safe_dump(saved))
    resumed = {}
    monkeypatch.setattr(hsn_sim.rl.train, "train_tracker", lambda config, resume, timesteps: resumed.update(run=resume))
    assert main(["train", "tracker", "--resume", str(run), "--controller-style", "random"]) == 0
    assert resumed["run"] == str(run)
    config = hsn_sim.rl.train.saved_config(run, None)
    assert config.controller_envs == 16 and config.controller_style == "random"


def test_the_cli_sets_a_new_runs_network_and_refuses_to_change_a_runs(tmp_path, monkeypatch, capsys):
    import hsn_sim.rl.train
    from hsn_sim.cli import main

    started = {}
    monkeypatch.setattr(hsn_sim.rl.train, "train_tracker", lambda config, resume, timesteps: started.update(config=config))
    lib = tmp_path / "lib.npz"
    MotionLibrary.packaged().save(lib)
    assert main(["train", "tracker", "--motions", str(lib), "--net-arch", "1024,512", "--log-folder", str(tmp_path)]) == 0
    assert started["config"].net_arch == [1024, 512]
    assert main(["train", "tracker", "--resume", str(tmp_path / "run"), "--net-arch", "1024,512"]) != 0
    assert "a run keeps its network" in capsys.readouterr().err
    with pytest.raises(SystemExit):
        main(["train", "tracker", "--net-arch", "1024,0"])
    assert "layer widths" in capsys.readouterr().err


def test_restoring_a_saved_state_replays_exactly_and_forgets_later_warnings(library):
    from hsn_sim.envs.tracking.batch import TrackingBatch

    batch = TrackingBatch(ReferenceBank(library, 30), FIXED.evaluation(), 1)
    batch.reset_env(0, 0, 0)
    saved = batch.save_state(0)
    actions = np.random.default_rng(0).uniform(-0.2, 0.2, (5, 1, 35))
    first = [batch.step(a)["reward"][0] for a in actions]
    batch.datas[0].warning.number[2] += 1  # a warning after the snapshot (as a physics error would leave)
    batch.restore_state(0, saved)
    assert [batch.step(a)["reward"][0] for a in actions] == first
    assert batch.physics_error[0] is None


def test_the_simulated_state_is_kept_read_only_until_an_environment_changes(library):
    from hsn_sim.envs.tracking.batch import TrackingBatch

    batch = TrackingBatch(ReferenceBank(library, 30), FIXED.evaluation(), 2)
    batch.reset_env(0, 0, 0)
    batch.reset_env(1, 1, 5)
    batch.step(np.zeros((2, 35)))
    kept = batch.sim_state()
    assert batch.sim_state() is kept  # the observation reads what the reward read
    with pytest.raises(ValueError, match="read-only"):
        kept.joint_pos[0, 0] = 1.0
    row = batch.sim_state(np.array([1]))
    for name, value in vars(kept).items():
        assert np.array_equal(value[1:], getattr(row, name)), name
    before = {name: value.copy() for name, value in vars(kept).items()}
    batch.reset_env(0, 1, 20)
    fresh = batch.sim_state()
    assert fresh is not kept
    assert np.array_equal(fresh.joint_pos[0], batch.qpos[0, 7:])
    assert not np.array_equal(fresh.joint_pos[0], before["joint_pos"][0])
    assert not np.array_equal(fresh.body_vel[0], before["body_vel"][0])  # derived terms recomputed too
    for name, value in before.items():
        assert np.array_equal(getattr(fresh, name)[1], value[1]), name  # the other environment's unchanged


def test_the_controller_steps_a_track_v1_policy_in_its_own_task(library, tmp_path):
    from stable_baselines3 import PPO
    from stable_baselines3.common.vec_env import VecNormalize

    from hsn_sim.controller import Controller, ControllerConfig
    from hsn_sim.controller.setup import controller_policy
    from hsn_sim.envs.tracking import TrackingEnv
    from hsn_sim.generator.hierarchical import HierarchicalGenerator
    from hsn_sim.generator.interp import InterpConfig, InterpModel, Interpolator
    from hsn_sim.generator.search import packaged_bank
    from hsn_sim.rl.policy import export_policy
    from hsn_sim.rl.train import TrackerConfig

    venv = VecNormalize(BatchedTrackingEnv(library, 2), norm_reward=False)
    PPO("MlpPolicy", venv, n_steps=8, batch_size=16, policy_kwargs={"net_arch": [8]}).save(tmp_path / "m.zip")
    venv.save(str(tmp_path / "v.pkl"))
    folder = export_policy(tmp_path / "m.zip", tmp_path / "v.pkl", tmp_path / "p", dataclasses.asdict(TrackerConfig(motions="")))
    policy = controller_policy(str(folder))
    generator = HierarchicalGenerator(packaged_bank(), InterpModel(Interpolator(InterpConfig())))
    c = Controller(generator, policy, goals=[[2.0, 0.0]], duration=5.0, config=ControllerConfig(rewind_seconds=0.0))
    assert isinstance(c.env, TrackingEnv)
    assert c.env.config.physics.physics_hz == policy.task.physics.physics_hz == 240
    assert c.env.config.termination.distance == np.inf and c.env.config.perturbation.push_interval == (0.0, 0.0)
    for _ in range(5):
        c.step()
    # what the environment tracks is the buffer's clip, frame for frame
    assert c.env.batch.bank.qpos is c.buffer.clip.qpos and c.env.frame == c.frame == 5


def test_the_standing_evaluation_names_each_episode_not_held_and_why():
    episodes_ended = load_script("eval_standing").episodes_ended
    out = {
        "terminated": np.array([True, False, True, True]),
        "fell": np.array([True, False, False, False]),
        "drifted": np.array([True, False, False, True]),
        "physics_error": [None, None, None, "qacc is not finite"],
    }
    alive = np.array([True, True, False, True])  # episode 2 ended before this step
    ended = episodes_ended(out, alive, ["a.bvh", "b.bvh", "c.bvh", "d.bvh"], 2.5)
    assert ended == [
        {"episode": 0, "frame_of": "a.bvh", "seconds": 2.5, "ended_by": "fell"},
        {"episode": 3, "frame_of": "d.bvh", "seconds": 2.5, "ended_by": "physics_error"},
    ]


def test_peak_forces_are_recorded_over_every_physics_step_without_changing_the_physics(library):
    """With ``peak_force`` set, each control step is stepped one physics step at a time: the same states bit
    for bit, and each actuator's peak is the largest |force| of the control step's physics steps (a copy of
    the physics stepped by hand gives them)."""
    import copy

    import mujoco

    from hsn_sim.envs.tracking.batch import TrackingBatch

    bank = ReferenceBank(library, FIXED.physics.control_hz)
    config = FIXED.evaluation()
    plain, peaked = TrackingBatch(bank, config, 1), TrackingBatch(bank, config, 1)
    peaked.peak_force = np.zeros((1, plain.models[0].nu))
    for core in (plain, peaked):
        core.reset_env(0, 0, 0)
    rng = np.random.default_rng(3)
    for _ in range(20):
        action = rng.uniform(-0.5, 0.5, (1, 35))
        model, data = peaked.models[0], copy.copy(peaked.datas[0])  # the state before this step
        plain.step(action)
        peaked.step(action)
        assert np.array_equal(plain.qpos, peaked.qpos) and np.array_equal(plain.qvel, peaked.qvel)
        data.ctrl[:] = peaked.datas[0].ctrl  # the step's PD targets, then its physics steps by hand
        forces = []
        for _ in range(peaked.substeps):
            mujoco.mj_step(model, data)
            forces.append(np.abs(data.actuator_force.copy()))
        assert np.array_equal(data.qpos, peaked.datas[0].qpos)
        assert np.array_equal(peaked.peak_force[0], np.max(forces, axis=0))
        assert (peaked.peak_force[0] >= np.abs(peaked.datas[0].actuator_force)).all()


def test_the_tracker_evaluation_reports_the_actuators_torque_saturation():
    from hsn_sim.paths import policies_dir
    from hsn_sim.rl.evaluate import evaluate_tracker
    from hsn_sim.rl.policy import TrackerPolicy
    from hsn_sim.sim.model import load_humanoid

    policy = TrackerPolicy.load(policies_dir() / "tracker")
    library = MotionLibrary(MotionLibrary.packaged().clips[:1])
    report = evaluate_tracker(policy, library, max_seconds=1.0, progress=False)
    model = load_humanoid().model
    saturation = report["actuator_saturation_of_simulation"]
    assert list(saturation["per_actuator"]) == [model.actuator(a).name for a in range(model.nu)]
    assert 0.0 <= saturation["at_limit_fraction"] <= saturation["steps_with_one_at_limit"] <= 1.0
    assert saturation["at_limit_fraction"] == pytest.approx(np.mean(list(saturation["per_actuator"].values())))
