"""The tracking environment hsn_sim/Track-v0."""

from __future__ import annotations

import warnings

import gymnasium as gym
import mujoco
import numpy as np
import pytest

import hsn_sim  # noqa: F401  (registers the environment)
from hsn_sim.envs.library import MotionLibrary
from hsn_sim.io.load import load_motion
from hsn_sim.motion import Motion
from hsn_sim.skeleton import canonical


@pytest.fixture(scope="module")
def library(mocap):
    walk = load_motion(mocap / "bandai-namco-1/data/dataset-1_walk_normal_001.bvh")
    standing = Motion(np.broadcast_to(canonical().rest_positions, (60, 21, 3)), provenance={"source": "standing"})
    return MotionLibrary.from_motions([walk, standing])


def make(library, **kwargs):
    return gym.make("hsn_sim/Track-v0", motions=library, **kwargs)


def test_gymnasium_and_sb3_env_checkers_pass(library):
    from gymnasium.utils.env_checker import check_env
    from stable_baselines3.common.env_checker import check_env as sb3_check_env

    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always")
        check_env(make(library).unwrapped, skip_render_check=True)
        sb3_check_env(make(library), warn=True)
    # Whitelist: gymnasium warns that the observation bounds are infinite (positions and velocities have no
    # natural bound, and VecNormalize scales them) and that Track-v0 has a successor (Track-v1).
    allowed = ("maximum value is infinity", "minimum value is -infinity", "Track-v0 is out of date")
    unexpected = [str(w.message) for w in caught if not any(a in str(w.message) for a in allowed)]
    assert unexpected == []


def test_same_seed_same_rollout(library):
    def rollout(seed):
        env = make(library)
        obs, _ = env.reset(seed=seed)
        env.action_space.seed(seed)
        out = [obs]
        for _ in range(20):
            obs, r, term, trunc, _ = env.step(env.action_space.sample())
            out.append(np.append(obs, r))
            if term or trunc:
                out.append(env.reset()[0])
        return np.concatenate(out)

    np.testing.assert_array_equal(rollout(3), rollout(3))
    assert not np.array_equal(rollout(3), rollout(4))


def test_a_restored_state_steps_exactly_as_before(library):
    env = make(library).unwrapped
    env.reset(seed=0, options={"clip": 0, "frame": 0})
    rng = np.random.default_rng(0)
    actions = rng.uniform(-0.3, 0.3, size=(20, 35))
    for a in actions[:5]:
        env.step(a)
    saved = env.save_state()
    first = [env.step(a)[:2] for a in actions[5:]]
    env.restore_state(saved)
    assert env.frame == 5
    again = [env.step(a)[:2] for a in actions[5:]]
    for (obs, reward), (obs2, reward2) in zip(first, again, strict=True):
        np.testing.assert_array_equal(obs, obs2)
        assert reward == reward2


def test_reward_is_the_weighted_sum_of_its_terms(library):
    env = make(library)
    env.reset(seed=0)
    weights = dict(zip(env.unwrapped.reward_config.names, env.unwrapped.reward_config.weights, strict=True))
    for _ in range(5):
        _, reward, term, trunc, info = env.step(np.zeros(35, np.float32))
        assert reward == pytest.approx(sum(weights[k] * v for k, v in info["reward_terms"].items()))
        assert set(info["reward_terms"]) == {"pose", "velocity", "end_effector", "root", "com"}
        if term or trunc:
            break


def test_every_term_is_one_on_the_reference(library):
    env = make(library).unwrapped
    env.reset(seed=0, options={"clip": 0, "frame": 40})
    clip = library.clips[0]
    env.data.qpos[:], env.data.qvel[:] = clip.qpos[40], clip.qvel[40]
    mujoco.mj_forward(env.model, env.data)
    env._update_state()
    np.testing.assert_allclose(env._reward_terms(clip), 1.0, atol=1e-9)


def test_zero_action_follows_standing_and_the_time_limit_truncates(library):
    env = make(library, max_episode_steps=20)
    env.reset(seed=0, options={"clip": 1, "frame": 0})
    for _ in range(20):
        _, reward, term, trunc, info = env.step(np.zeros(35, np.float32))
        assert not term and reward > 0.8
    assert trunc and not info["reference_ended"]  # cut by gymnasium's TimeLimit


def test_end_of_reference_truncates(library):
    env = make(library)
    env.reset(seed=0, options={"clip": 1, "frame": 55})
    for _ in range(4):
        _, _, term, trunc, info = env.step(np.zeros(35, np.float32))
    assert trunc and not term and info["reference_ended"]


def test_a_fall_terminates(library):
    env = make(library, termination_distance=100.0).unwrapped  # only a ground contact can end it
    env.reset(seed=0, options={"clip": 1, "frame": 0})
    env.data.qpos[2] = 0.1  # lying on its side
    env.data.qpos[3:7] = [np.cos(np.pi / 4), np.sin(np.pi / 4), 0, 0]
    _, _, term, _, info = env.step(np.zeros(35, np.float32))
    assert term and info["fell"]


def test_bad_actions_raise(library):
    env = make(library)
    env.reset(seed=0)
    with pytest.raises(ValueError, match="NaN or inf at indices \\[3\\]"):
        a = np.zeros(35, np.float32)
        a[3] = np.nan
        env.step(a)
    with pytest.raises(ValueError, match="shape"):
        env.step(np.zeros(34, np.float32))


def test_diverging_physics_ends_the_episode_with_a_flag(library):
    env = make(library).unwrapped
    env.reset(seed=0, options={"clip": 1, "frame": 0})
    env.data.qvel[:] = 1e12
    obs, reward, term, trunc, info = env.step(np.zeros(35, np.float32))
    assert term and reward == 0.0 and "physics_error" in info
    assert np.all(np.isfinite(obs))


def test_random_actions_raise_no_warning(library):
    env = make(library)
    env.reset(seed=1)
    env.action_space.seed(1)
    for _ in range(1000):
        _, _, term, trunc, info = env.step(env.action_space.sample())
        assert "physics_error" not in info
        if term or trunc:
            env.reset()
    assert env.unwrapped.data.warning.number.sum() == 0


def test_observation_layout(library):
    env = make(library, future_frames=3, phase_obs=True)
    obs, _ = env.reset(seed=0)
    assert obs.dtype == np.float32 and obs.shape == (1 + 60 + 126 + 63 + 63 + 3 * 315 + 1,)
    assert obs[0] == pytest.approx(env.unwrapped.data.qpos[2])


def test_far_frames_observe_the_reference_that_many_frames_ahead(library):
    """The block of far frame k starts with the reference's body positions at t + k relative to the
    pelvis, in the heading frame; near the clip's end, with its last frame's."""
    env = make(library, far_frames=(5, 30)).unwrapped
    assert env.observation_space.shape == (1 + 60 + 126 + 63 + 63 + 4 * 315,)
    clip = env.library.clips[0]
    for start, ahead in ((10, (15, 40)), (len(clip) - 12, (len(clip) - 7, len(clip) - 1))):
        obs, _ = env.reset(options={"clip": 0, "frame": start})
        root = env.body_pos[0]
        fx, fy = env.body_rot[0][0, 0], env.body_rot[0][1, 0]
        c, s = np.array([fx, fy]) / np.hypot(fx, fy)
        to_heading = np.array([[c, s, 0.0], [-s, c, 0.0], [0.0, 0.0, 1.0]])
        base = 1 + 60 + 126 + 63 + 63 + 2 * 315
        for j, t in enumerate(ahead):
            expected = (clip.body_pos[t] - root) @ to_heading.T
            assert np.allclose(obs[base + 315 * j : base + 315 * j + 63], expected.ravel(), atol=1e-5)


@pytest.mark.parametrize("far", [(2,), (10, 5), (3, 3)])
def test_far_frames_must_increase_beyond_the_near_ones(library, far):
    with pytest.raises(ValueError, match="far_frames must increase and lie beyond future_frames=2"):
        make(library, far_frames=far)


def test_rgb_render_draws(library):
    env = make(library, render_mode="rgb_array")
    env.reset(seed=0)
    frame = env.render()
    assert frame.shape == (480, 640, 3) and frame.std() > 5
    env.close()
