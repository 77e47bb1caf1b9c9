"""The tracking environment the controller steps: the one its policy was trained in.

A Track-v1 policy (:class:`hsn_sim.envs.tracking.TrackingEnv`, 120 Hz) runs in its own task's settings
as measured (no perturbations: the controller's pushes are its own); a Track-v0 policy, the zero policy
and training in the controller's loop run Track-v0 (:class:`hsn_sim.envs.track.TrackingEnv`, 240 Hz).
Neither ends an episode on drift: the controller moves its reference towards the character instead.
Both take the reference through ``set_reference`` (:class:`~hsn_sim.controller.buffer.ReferenceTarget`).
"""

from __future__ import annotations

import dataclasses

import numpy as np

from hsn_sim.envs.library import Clip, MotionLibrary


def tracking_env(policy, clip: Clip, future_frames: int, far_frames: tuple[int, ...]):
    """The environment for ``policy`` (None: training in the loop, Track-v0) tracking ``clip``."""
    task = getattr(policy, "task", None)
    if task is not None:
        from hsn_sim.envs.tracking import TrackingEnv

        config = task.evaluation()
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
