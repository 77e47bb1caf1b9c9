"""A recording: what the simulated humanoid did, frame by frame at the control rate, beside the reference
it tracked and the goals it walked to (``hsn-sim demo --save``, ``hsn-sim eval tracker --save-folder``;
played back by ``hsn-sim play``, the reference as the ghost).

One .npz: ``qpos`` (T, nq) simulated, ``reference_qpos`` (T, nq) and ``reference_positions`` (T, 21, 3)
the reference frame tracked at each step, ``goals`` (K, 2) and ``goals_reached_s`` (K,) (NaN: not
reached), ``fps``, ``provenance`` (JSON), ``model_sha256``, ``kind`` and ``format_version``.
"""

from __future__ import annotations

import json
import zipfile
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from hsn_sim.motion import Motion
from hsn_sim.sim.model import load_humanoid
from hsn_sim.sim.reference import ReferenceTrajectory

KIND = "Recording"
FORMAT_VERSION = 1


@dataclass
class Recording:
    qpos: np.ndarray
    reference_qpos: np.ndarray
    reference_positions: np.ndarray
    fps: float
    goals: np.ndarray = field(default_factory=lambda: np.zeros((0, 2)))
    goals_reached_s: np.ndarray = field(default_factory=lambda: np.zeros(0))
    provenance: dict = field(default_factory=dict)
    model_sha256: str = field(default_factory=lambda: load_humanoid().xml_sha256)

    def __post_init__(self):
        n, nq = len(self.qpos), load_humanoid().nq
        for name, shape in (("qpos", (n, nq)), ("reference_qpos", (n, nq)), ("reference_positions", (n, 21, 3))):
            if np.shape(getattr(self, name)) != shape:
                raise ValueError(f"recording: {name} has shape {np.shape(getattr(self, name))}, expected {shape}")
        if n < 1:
            raise ValueError("recording: no frames")
        self.goals = np.asarray(self.goals, dtype=float).reshape(-1, 2)
        if np.shape(self.goals_reached_s) != (len(self.goals),):
            raise ValueError(f"recording: {len(self.goals)} goals but {np.size(self.goals_reached_s)} times reached")

    def __len__(self) -> int:
        return len(self.qpos)

    def simulated(self) -> ReferenceTrajectory:
        """The simulated motion as a trajectory on the humanoid (for playback and metrics)."""
        n = len(self)
        return ReferenceTrajectory.from_qpos(self.qpos, self.fps, np.zeros((n, 4), bool), np.zeros((n, 21)), self.provenance)

    def simulated_motion(self) -> Motion:
        """The simulated humanoid's joint positions (its bodies' origins) as a Motion (for BVH)."""
        return Motion(self.simulated().body_positions, self.fps, {**self.provenance, "source": "simulation"})

    def save(self, path: str | Path) -> Path:
        path = Path(path)
        np.savez_compressed(
            path,
            qpos=self.qpos,
            reference_qpos=self.reference_qpos,
            reference_positions=self.reference_positions,
            goals=self.goals,
            goals_reached_s=np.asarray(self.goals_reached_s, dtype=float),
            fps=np.float64(self.fps),
            provenance=np.array(json.dumps(self.provenance)),
            model_sha256=np.array(self.model_sha256),
            kind=np.array(KIND),
            format_version=np.int64(FORMAT_VERSION),
        )
        return path if path.suffix == ".npz" else path.with_name(path.name + ".npz")

    @classmethod
    def load(cls, path: str | Path) -> Recording:
        try:
            with np.load(path, allow_pickle=False) as f:
                if str(f.get("kind", "")) != KIND:
                    raise ValueError("not a recording of a simulation")
                if int(f["format_version"]) != FORMAT_VERSION:
                    raise ValueError(f"format version {int(f['format_version'])}, this hsn_sim reads {FORMAT_VERSION}")
                fields = {k: f[k] for k in ("qpos", "reference_qpos", "reference_positions", "goals", "goals_reached_s")}
                rec = cls(
                    **fields,
                    fps=float(f["fps"]),
                    provenance=json.loads(str(f["provenance"])),
                    model_sha256=str(f["model_sha256"]),
                )
        except (OSError, KeyError, ValueError, EOFError, zipfile.BadZipFile) as exc:
            raise ValueError(f"{path}: cannot load a recording ({exc})") from None
        if rec.model_sha256 != load_humanoid().xml_sha256:
            raise ValueError(f"{path}: recorded with another version of humanoid.xml; record it again")
        return rec


def is_recording_file(path: str | Path) -> bool:
    """Whether ``path`` is a :class:`Recording` saved by hsn_sim."""
    try:
        with np.load(path, allow_pickle=False) as f:
            return str(f.get("kind", "")) == KIND
    except (OSError, ValueError, EOFError, zipfile.BadZipFile):
        return False
