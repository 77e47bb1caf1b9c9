"""What a run keeps: one row per step in arrays (:class:`Rows`): the simulated qpos (35 float64), the
reference frame and the body error, 296 bytes a step, 0.53 MB a simulated minute; and the summary
made from it."""

from __future__ import annotations

import contextlib
import ctypes
import gc
import sys
from dataclasses import dataclass, field

import numpy as np

from hsn_sim.envs.track import CONTROL_HZ


def fixed_mmap_threshold() -> None:
    """Have glibc give arrays of 1 MB and more their own mappings, returned whole when freed. Its default
    threshold rises as such arrays are freed, after which the reference arrays the controller rebuilds
    at every plan land on the heap and fragment it: resident memory then grew 1.5 MB a simulated minute."""
    if sys.platform.startswith("linux"):
        with contextlib.suppress(OSError, AttributeError):
            ctypes.CDLL(None).mallopt(-3, 1 << 20)  # M_MMAP_THRESHOLD


def loaded_objects_frozen() -> None:
    """Once per process: collect the garbage, then leave every object the process holds (the generator, the
    memory bank, the policy: some 370,000) out of the garbage collector's later passes (``gc.freeze``). A
    full pass over them took 0.1-1.6 s, a stall at a random step of the 30 Hz loop: the longest plans
    over 500 scenarios (234-319 ms, against a 99th percentile of 82 ms) were such passes. Objects made
    later are collected as before; only reference cycles among the frozen ones would never be freed."""
    global _frozen
    if not _frozen:
        gc.collect()
        gc.freeze()
        _frozen = True


_frozen = False


class Rows:
    """A log column: equal rows appended one at a time, stored in chunks of fixed size, so that a long
    run costs its data and no per-row Python object. Reads like a sequence or an array."""

    CHUNK = 1800  # one simulated minute at 30 Hz

    def __init__(self, dtype=np.float64):
        self.dtype = dtype
        self._chunks: list[np.ndarray] = []
        self._n = 0

    def append(self, row) -> None:
        row = np.asarray(row, dtype=self.dtype)
        k, i = divmod(self._n, self.CHUNK)
        if k == len(self._chunks):
            self._chunks.append(np.empty((self.CHUNK, *row.shape), self.dtype))
        self._chunks[k][i] = row
        self._n += 1

    def __len__(self) -> int:
        return self._n

    def __getitem__(self, key):
        if isinstance(key, (int, np.integer)):
            if not -self._n <= key < self._n:
                raise IndexError(f"row {key} of {self._n}")
            k, i = divmod(int(key) % self._n, self.CHUNK)
            return self._chunks[k][i].copy()
        return self.array()[key]

    def __delitem__(self, key) -> None:
        """Only ``del rows[n:]`` (a rewind drops the newest rows)."""
        if not (isinstance(key, slice) and key.stop is None and key.step is None):
            raise TypeError("only the newest rows can be deleted: del rows[n:]")
        n = key.start or 0
        self._n = max(0, min(n + self._n if n < 0 else n, self._n))
        del self._chunks[-(-self._n // self.CHUNK) :]  # the chunks past the last row kept

    def __iter__(self):
        return (self[k] for k in range(self._n))

    def array(self) -> np.ndarray:
        if not self._n:
            return np.empty((0,), self.dtype)
        return np.concatenate(self._chunks)[: self._n]

    def __array__(self, dtype=None, copy=None):
        out = self.array()
        return out.astype(dtype) if dtype is not None else out


@dataclass
class ControllerLog:
    qpos: Rows = field(default_factory=Rows)
    reference_frame: Rows = field(default_factory=lambda: Rows(np.int64))  # counted from the run's first frame
    body_error: Rows = field(default_factory=Rows)
    plan_seconds: list = field(default_factory=list)
    falls: int = 0  # falls kept
    rewinds: int = 0  # rewinds made: a fall that comes back within a second is rewound again, and each counts
    underruns: int = 0
    missed_goal_replans: int = 0  # plans made again towards a goal the character passed (a rewind keeps them)
    physics_errors: list = field(default_factory=list)

    def record(self, qpos: np.ndarray, reference_frame: int, info: dict) -> None:
        self.qpos.append(qpos)
        self.reference_frame.append(reference_frame)
        if "physics_error" in info:
            self.physics_errors.append(info["physics_error"])
        else:
            self.body_error.append(info["body_error"])

    def lengths(self) -> tuple[int, int, int, int, int]:
        """What :meth:`cut` takes back to: the rows of qpos (and reference_frame), body_error, physics_errors, the falls and underruns."""
        return len(self.qpos), len(self.body_error), len(self.physics_errors), self.falls, self.underruns

    def cut(self, lengths: tuple[int, int, int, int, int]) -> None:
        """Drop what was logged after :meth:`lengths` was taken (a rewind; the planning latencies and rewinds stay)."""
        n_qpos, n_error, n_physics, self.falls, self.underruns = lengths
        del self.qpos[n_qpos:], self.reference_frame[n_qpos:]
        del self.body_error[n_error:], self.physics_errors[n_physics:]

    def summary(self, goals: list[dict], all_reached: bool, ended: str, wall_seconds: float) -> dict:
        from hsn_sim.metrics import feasibility
        from hsn_sim.sim.reference import ReferenceTrajectory

        n = len(self.qpos)
        sim_seconds = n / CONTROL_HZ
        feas = {}
        if n >= 4:
            simulated = ReferenceTrajectory.from_qpos(self.qpos.array(), CONTROL_HZ, np.zeros((n, 4), bool), np.zeros((n, 21)))
            feas = feasibility(simulated)
        plans = self.plan_seconds
        return {
            "goals": goals,
            "all_goals_reached": all_reached,
            "ended": ended,  # all_goals_reached, fall_kept (a fall neither rewound nor reset), time_out, or viewer_closed
            "falls": self.falls,
            "rewinds": self.rewinds,
            "physics_errors": self.physics_errors,
            "simulated_seconds": sim_seconds,
            "wall_seconds": wall_seconds,
            "real_time_factor": sim_seconds / wall_seconds if wall_seconds > 0 else None,
            "mean_body_error_m": float(np.mean(self.body_error.array())) if len(self.body_error) else None,
            "planning_ms": {
                "count": len(plans),
                "mean": 1000 * float(np.mean(plans)) if plans else None,
                "max": 1000 * float(np.max(plans)) if plans else None,
            },
            "underruns": self.underruns,
            "missed_goal_replans": self.missed_goal_replans,
            "feasibility": {k: feas[k] for k in ("skate_speed", "skate_ratio", "penetration", "floating", "jerk") if k in feas},
        }
