"""Gymnasium environments: ``hsn_sim/Track-v0`` (see :mod:`hsn_sim.envs.track`)."""

import gymnasium

EPISODE_SECONDS = 10

if "hsn_sim/Track-v0" not in gymnasium.registry:
    gymnasium.register(
        id="hsn_sim/Track-v0", entry_point="hsn_sim.envs.track:TrackingEnv", max_episode_steps=30 * EPISODE_SECONDS
    )
