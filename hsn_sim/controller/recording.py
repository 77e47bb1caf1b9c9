"""Recording what the controller simulated: every step of the motion it kept, with the reference frame
the character tracked there, collected as soon as no rewind can take the step back (the buffer keeps
the frames behind that only for a second), so that a run of any length can be saved."""

from __future__ import annotations

import numpy as np

from hsn_sim.envs.track import CONTROL_HZ
from hsn_sim.sim.recording import Recording


class RunRecorder:
    """Pass as ``on_step`` to :meth:`Controller.run` (or call after each step); :meth:`recording` at the end."""

    def __init__(self):
        self.reference_qpos: list[np.ndarray] = []
        self.reference_positions: list[np.ndarray] = []

    def __call__(self, c, upto: int | None = None) -> None:
        for step in range(len(self.reference_qpos), c.settled_steps if upto is None else upto):
            k = c.buffer.index(int(c.log.reference_frame[step]))
            self.reference_qpos.append(c.buffer.clip.qpos[k].copy())
            self.reference_positions.append(c.buffer.clip.body_pos[k].copy())

    def recording(self, c, provenance: dict | None = None) -> Recording:
        """Everything the controller ``c`` kept, and its goals."""
        self(c, len(c.log.qpos))
        reached = np.array([np.nan if t is None else t for t in c.reached], dtype=float)
        return Recording(
            qpos=c.log.qpos.array(),
            reference_qpos=np.array(self.reference_qpos),
            reference_positions=np.array(self.reference_positions),
            fps=float(CONTROL_HZ),
            goals=np.asarray(c.goals),
            goals_reached_s=reached,
            provenance={"source": "hsn_sim.controller", "seed": c.seed, **(provenance or {})},
        )
