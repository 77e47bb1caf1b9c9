"""Gymnasium environments: ``hsn_sim/Track-v1`` (:mod:`hsn_sim.envs.tracking`), its predecessor
``hsn_sim/Track-v0`` (:mod:`hsn_sim.envs.track`) and each inside the controller's loop, ``hsn_sim/ControlTrack-v1``
and ``-v0`` (:mod:`hsn_sim.controller.env`)."""

import gymnasium

EPISODE_SECONDS = 10

if "hsn_sim/Track-v1" not in gymnasium.registry:
    gymnasium.register(
        id="hsn_sim/Track-v1", entry_point="hsn_sim.envs.tracking.env:TrackingEnv", max_episode_steps=30 * EPISODE_SECONDS
    )

if "hsn_sim/Track-v0" not in gymnasium.registry:
    gymnasium.register(
        id="hsn_sim/Track-v0", entry_point="hsn_sim.envs.track:TrackingEnv", max_episode_steps=30 * EPISODE_SECONDS
    )

if "hsn_sim/ControlTrack-v0" not in gymnasium.registry:  # episodes end with the scenario's own time limit
    gymnasium.register(id="hsn_sim/ControlTrack-v0", entry_point="hsn_sim.controller.env:ControllerLoopEnv")

if "hsn_sim/ControlTrack-v1" not in gymnasium.registry:
    gymnasium.register(id="hsn_sim/ControlTrack-v1", entry_point="hsn_sim.controller.env:control_track_v1")
