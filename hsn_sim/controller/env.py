"""``hsn_sim/ControlTrack-v0`` and ``-v1``: Track-v0 or Track-v1 inside the controller's loop.

Each episode is a random scenario of :meth:`hsn_sim.controller.Controller.scenario` (3-5 goals,
2-6 m apart, turns up to 90 degrees, from standing), and the reference the policy tracks is the controller's
live buffer: planned by the hierarchical generator while the character walks, with the
transitions between memory-bank windows, the replanning and the recentring exactly as the
controller makes them. Here a tracker can learn what tracking whole clips never shows it: the
switch from one clip to the next, as the controller really produces it (DReCon, Bergamin et al.
2019, trains its policy on the reference its motion matcher makes live, for the same reason).

Observation, action and reward are Track-v0's, or with ``task`` (a
:class:`~hsn_sim.envs.tracking.TrackingConfig`; ``-v1``) Track-v1's in that task with its perturbations
(the same policy runs in both). ``terminated``: a fall, a physics error, or the mean body error beyond
``termination_distance`` (0.5 m: wider than Track-v0's 0.3 m, so that the policy practises recovering
from the errors transitions cause).
With ``style`` (a style label or ``'random'``, as ``hsn-sim demo --style``) each plan passes through
the generator's style model, as the controller's plans then do. ``truncated``: every goal reached, or
the scenario's time limit. Scenario seeds are drawn from the
environment's random generator at and above ``MIN_SCENARIO_SEED``, so that they never meet the
evaluation's seeds 0-19.
"""

from __future__ import annotations

import gymnasium as gym
import numpy as np

from hsn_sim.controller.loop import Controller
from hsn_sim.envs.track import CONTROL_HZ, check_far_frames, observation_size
from hsn_sim.envs.tracking.config import DEFAULT_CONFIG, TrackingConfig
from hsn_sim.envs.tracking.vec_env import spaces
from hsn_sim.generator.hierarchical import HierarchicalGenerator

MIN_SCENARIO_SEED = 1000


class ControllerLoopEnv(gym.Env):
    metadata = {"render_modes": [], "render_fps": CONTROL_HZ}

    def __init__(
        self,
        generator: HierarchicalGenerator,
        future_frames: int = 2,
        termination_distance: float = 0.5,
        far_frames: tuple[int, ...] = (),
        task: TrackingConfig | None = None,
        style: str | None = None,
    ):
        super().__init__()
        if not isinstance(generator, HierarchicalGenerator):
            raise TypeError(f"generator must be a HierarchicalGenerator, got {type(generator).__name__}")
        if style is not None and generator.style_model is None:
            raise ValueError(f"style {style!r} passes each plan through the style model; this generator has none")
        self.generator, self.task, self.style = generator, task, style
        self.termination_distance = termination_distance
        if task is not None:
            if task.observation.phase:
                raise ValueError("a task with the phase observation tracks one clip; the controller's loop has none")
            self.future_frames, self.far_frames = task.observation.future_frames, task.observation.far_frames
            self.observation_space, self.action_space = spaces(task)
        else:
            self.future_frames, self.far_frames = future_frames, check_far_frames(far_frames, future_frames)
            self.action_space = gym.spaces.Box(-1.0, 1.0, shape=(35,), dtype=np.float32)
            self.observation_space = gym.spaces.Box(
                -np.inf, np.inf, shape=(observation_size(future_frames, far_frames=self.far_frames),), dtype=np.float32
            )
        self.controller: Controller | None = None

    def reset(self, *, seed: int | None = None, options: dict | None = None):
        super().reset(seed=seed)
        options = options or {}
        scenario = int(options.get("scenario", self.np_random.integers(MIN_SCENARIO_SEED, 2**31)))
        self.controller = Controller.scenario(
            self.generator,
            None,
            scenario,
            future_frames=self.future_frames,
            far_frames=self.far_frames,
            task=self.task,
            style=self.style,
        )
        self.steps_left = int(round(self.controller.duration * CONTROL_HZ))
        return self.controller.obs, {"scenario": scenario, "goals": len(self.controller.goals)}

    def step(self, action):
        c = self.controller
        if c is None:
            raise RuntimeError("call reset() before step()")
        result = c.step(np.asarray(action, dtype=np.float64))
        info = dict(result["info"])
        error = info.get("body_error", np.inf)
        terminated = bool(result["fell"] or error > self.termination_distance)
        self.steps_left -= 1
        truncated = not terminated and (c.done or self.steps_left <= 0)
        info["goals_reached"] = sum(t is not None for t in c.reached)
        info["fell"] = bool(result["fell"])
        return c.obs, float(result["reward"]), terminated, truncated, info


def control_track_v1(generator: HierarchicalGenerator, task: TrackingConfig = DEFAULT_CONFIG, **kwargs) -> ControllerLoopEnv:
    """``hsn_sim/ControlTrack-v1``: the loop with Track-v1's task (its default settings unless given)."""
    return ControllerLoopEnv(generator, task=task, **kwargs)
