"""The tracking environment the controller steps: the one its policy was trained in.

A Track-v1 policy (:class:`hsn_sim.envs.tracking.TrackingEnv`) runs in its own task's settings
as measured (no perturbations: the controller's pushes are its own); training a Track-v1 policy in the
controller's loop (``task`` given, no policy) keeps the task's perturbations, so that recovery is
practised there too. A Track-v0 policy, the zero policy and Track-v0 training in the loop run Track-v0
(:class:`hsn_sim.envs.track.TrackingEnv`, 240 Hz). None ends an episode on drift: the controller moves its
reference towards the character instead. All take the reference through ``set_reference``
(:class:`~hsn_sim.controller.buffer.ReferenceTarget`).
"""

from __future__ import annotations

import dataclasses

import numpy as np

from hsn_sim.envs.library import Clip, MotionLibrary


def observed_frames(policy, task, future_frames: int | None, far_frames) -> tuple[int, tuple[int, ...]]:
    """The next reference frames and the farther offsets the tracker observes: the policy's, the training
    task's, or (Track-v0 training) those given."""
    if policy is not None and task is not None:
        raise ValueError("task is for training in the loop; a policy brings its own")
    if policy is not None:
        return policy.future_frames, tuple(policy.far_frames)
    if task is not None:
        return task.observation.future_frames, tuple(task.observation.far_frames)
    return future_frames or 2, tuple(far_frames)


def tracking_env(policy, clip: Clip, future_frames: int, far_frames: tuple[int, ...], task=None):
    """The environment for ``policy`` tracking ``clip``; with no policy (training in the loop), Track-v1 in
    ``task`` (a :class:`~hsn_sim.envs.tracking.TrackingConfig`) or, without one, Track-v0."""
    config = getattr(policy, "task", None)
    if config is not None:
        config = config.evaluation()
    elif task is not None:  # training: the task's perturbations stay; the start is the controller's, not the sampler's
        config = task.replace(sampling=dataclasses.replace(task.sampling, adaptive=False))
    if config is not None:
        from hsn_sim.envs.tracking import TrackingEnv

        config = config.replace(termination=dataclasses.replace(config.termination, distance=np.inf))
        env = TrackingEnv(MotionLibrary([clip]), config)
    else:
        from hsn_sim.envs.track import TrackingEnv

        env = TrackingEnv(
            MotionLibrary([clip]),
            future_frames=future_frames,
            far_frames=far_frames,
            termination_distance=np.inf,
            failure_weighted=False,
        )
    env.steps_after_termination = True  # a fall kept stays on screen, or is reset onto the reference
    return env
