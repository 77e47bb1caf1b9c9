"""Termination terms over a batch: each returns (n,) bool."""

from __future__ import annotations

import numpy as np

from hsn_sim.envs.tracking.state import RefFrame, SimState


def body_error(sim: SimState, ref: RefFrame) -> np.ndarray:
    """Mean body position error (n,), m."""
    diff = ref.body_pos - sim.body_pos
    return np.sqrt((diff * diff).sum(-1)).mean(-1)


def drifted(error: np.ndarray, distance: float) -> np.ndarray:
    return error > distance


def fell(bad_ground_contact: np.ndarray, enabled: bool) -> np.ndarray:
    """A body other than the feet touches the floor."""
    return bad_ground_contact if enabled else np.zeros_like(bad_ground_contact)
