"""hsn_sim/ControlTrack-v0: the tracking environment inside the controller's loop."""

from __future__ import annotations

import gymnasium as gym
import numpy as np
import pytest

from hsn_sim.controller import Controller
from hsn_sim.controller.env import MIN_SCENARIO_SEED, ControllerLoopEnv
from hsn_sim.envs.track import observation_size
from hsn_sim.generator.hierarchical import HierarchicalGenerator
from hsn_sim.generator.interp import InterpConfig, InterpModel, Interpolator
from hsn_sim.generator.search import MemoryBank


@pytest.fixture(scope="module")
def generator(dataset):
    bank = MemoryBank.from_dataset(dataset, "train", contents=["walk"])
    return HierarchicalGenerator(bank, InterpModel(Interpolator(InterpConfig())))


def test_an_episode_is_the_controllers_scenario(generator):
    env = gym.make("hsn_sim/ControlTrack-v0", generator=generator)
    obs, info = env.reset(seed=0, options={"scenario": 7})
    assert obs.shape == (observation_size(2),) and env.observation_space.contains(obs)
    reference = Controller.scenario(generator, None, 7)
    np.testing.assert_array_equal(env.unwrapped.controller.goals, reference.goals)
    # the same zero actions give the same simulation as the controller driven directly
    for _ in range(20):
        obs, reward, terminated, truncated, info = env.step(np.zeros(35, np.float32))
        expected = reference.step(np.zeros(35))
        assert reward == expected["reward"]
        if terminated or truncated:
            break
    np.testing.assert_array_equal(env.unwrapped.controller.log.qpos[-1], reference.log.qpos[-1])
    assert {"goals_reached", "fell", "body_error"} <= set(info)


def test_random_scenarios_avoid_the_evaluation_seeds(generator):
    env = ControllerLoopEnv(generator)
    seeds = {env.reset(seed=s)[1]["scenario"] for s in range(5)}
    assert len(seeds) == 5 and min(seeds) >= MIN_SCENARIO_SEED


def test_episodes_end_on_drift_and_at_the_time_limit(generator):
    env = ControllerLoopEnv(generator, termination_distance=0.0)  # any error ends it
    env.reset(seed=1)
    _, _, terminated, truncated, info = env.step(np.zeros(35))
    assert terminated and not truncated and info["body_error"] > 0.0
    env = ControllerLoopEnv(generator, termination_distance=np.inf)
    env.reset(seed=1)
    assert env.steps_left == round(env.controller.duration * 30)
    env.steps_left = 1
    _, _, terminated, truncated, _ = env.step(np.zeros(35))
    assert truncated != terminated  # the time limit truncates, unless it fell on that very step
    with pytest.raises(RuntimeError, match="reset"):
        ControllerLoopEnv(generator).step(np.zeros(35))


def test_track_v1_in_the_loop_is_the_controller_in_that_task_with_its_perturbations(generator):
    from hsn_sim.envs.tracking import TrackingConfig
    from hsn_sim.envs.tracking.observations import observation_size as v1_observation_size

    task = TrackingConfig()
    env = gym.make("hsn_sim/ControlTrack-v1", generator=generator)
    obs, _ = env.reset(seed=0, options={"scenario": 7})
    assert obs.shape == (v1_observation_size(task.observation),) and env.observation_space.contains(obs)
    controller = env.unwrapped.controller
    inner = controller.env.config
    assert inner.perturbation == task.perturbation and not inner.sampling.adaptive  # pushes practised; our starts
    assert inner.termination.distance == np.inf  # the loop env ends episodes on the body error itself
    reference = Controller.scenario(generator, None, 7, task=task)
    for _ in range(20):
        obs, reward, terminated, truncated, info = env.step(np.zeros(35, np.float32))
        assert reward == reference.step(np.zeros(35))["reward"]
        if terminated or truncated:
            break
    np.testing.assert_array_equal(controller.log.qpos[-1], reference.log.qpos[-1])
    with pytest.raises(ValueError, match="policy brings its own"):
        Controller(generator, object(), task=task)


def test_the_loop_can_plan_through_the_style_model(dataset, generator):
    from hsn_sim.generator.style import default_style_model

    with pytest.raises(ValueError, match="this generator has none"):
        ControllerLoopEnv(generator, style="random")
    styled = HierarchicalGenerator(generator.bank, generator.interp, default_style_model())
    env = gym.make("hsn_sim/ControlTrack-v1", generator=styled, style="random")
    obs, _ = env.reset(seed=0, options={"scenario": 7})
    assert env.unwrapped.controller.planner.style == "random"
    for _ in range(5):
        obs, _, terminated, truncated, _ = env.step(np.zeros(35, np.float32))
    assert env.observation_space.contains(obs) and not terminated
