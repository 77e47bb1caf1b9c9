"""The references a batch of environments tracks, as flat arrays over all frames of all clips, and
where episodes start: failure-weighted over time bins of every clip (BeyondMimic's adaptive
sampling, with a uniform floor)."""

from __future__ import annotations

import numpy as np

from hsn_sim.envs.library import CLIP_FIELDS, Clip, MotionLibrary
from hsn_sim.envs.tracking.config import SamplingConfig
from hsn_sim.envs.tracking.state import RefFrame

MIN_FRAMES_LEFT = 2  # an episode starts at least this many frames before its clip's end


def _rows_of_one_array(arrays: list[np.ndarray], start: np.ndarray) -> np.ndarray | None:
    """The array whose rows ``start[k]`` on ``arrays[k]`` views, all of it and in order, or None: a loaded
    library's clips view one array per field (:meth:`MotionLibrary.load`), which a bank takes uncopied."""
    base = arrays[0].base
    if base is None or not base.flags.c_contiguous or len(base) != start[-1] + len(arrays[-1]):
        return None
    at = base.__array_interface__["data"][0]
    in_place = (
        a.base is base and a.__array_interface__["data"][0] == at + first * base.strides[0]
        for a, first in zip(arrays, start, strict=True)
    )
    return base if all(in_place) else None


class ReferenceBank:
    """Every clip of a :class:`MotionLibrary` concatenated (one clip: its own arrays; a loaded library:
    the array its clips view, no copy); frame ``g`` of the bank is frame ``g - start[k]`` of clip ``k``.
    Read only."""

    def __init__(self, library: MotionLibrary, control_hz: int):
        self._fill(library.clips, library.weights.copy(), control_hz)

    @classmethod
    def of_clip(cls, clip: Clip, control_hz: int) -> ReferenceBank:
        """A bank of one clip that reads the clip's own arrays (no copy): the controller hands its growing
        reference over at every change."""
        bank = cls.__new__(cls)
        bank._fill([clip], np.ones(1), control_hz)
        return bank

    def _fill(self, clips: list[Clip], weights: np.ndarray, control_hz: int) -> None:
        for clip in clips:
            if abs(clip.fps - control_hz) > 1e-6:
                raise ValueError(f"clip {clip.name!r} runs at {clip.fps} fps; the environment acts at {control_hz} Hz")
        self.names = [c.name for c in clips]
        self.weights = weights
        lengths = np.array([len(c) for c in clips])
        if np.any(lengths < 2):
            raise ValueError(f"clip {self.names[int(np.argmin(lengths))]!r} has fewer than 2 frames")
        self.start = np.concatenate([[0], np.cumsum(lengths)[:-1]])
        self.last = self.start + lengths - 1

        def joined(field: str) -> np.ndarray:
            arrays = [getattr(c, field) for c in clips]
            if len(arrays) == 1:
                return arrays[0]
            whole = _rows_of_one_array(arrays, self.start)
            return whole if whole is not None else np.concatenate(arrays)

        for field in CLIP_FIELDS:
            setattr(self, field, joined(field))

    def __len__(self) -> int:
        return len(self.names)

    def length(self, clip: int) -> int:
        return int(self.last[clip] - self.start[clip] + 1)

    def frame(self, g: np.ndarray) -> RefFrame:
        return RefFrame(
            joint_pos=self.qpos[g, 7:],
            joint_vel=self.qvel[g, 6:],
            root_lin_vel=self.qvel[g, 0:3],
            root_ang_vel=self.qvel[g, 3:6],
            body_pos=self.body_pos[g],
            body_rot=self.body_rot[g],
            body_vel=self.body_vel[g],
            com_vel=self.com_vel[g],
        )


class StartSampler:
    """Episode starts over 1 s bins of every clip. A bin's base probability is its clip's weight shared
    by the clip's bins; with ``adaptive``, ``1 - uniform_share`` of the probability follows each bin's
    failure rate (a failure counts in its bin and, by ``preceding_weight``, the bin before), whatever
    its clip's weight (with ``weight_failures``: failure rate x base probability), except that a clip of
    weight 0 never starts an episode (its statistics, taken over from an earlier library, stay)."""

    def __init__(self, bank: ReferenceBank, config: SamplingConfig, control_hz: int):
        self.config = config
        bin_frames = max(int(round(config.bin_seconds * control_hz)), 1)
        clip, first, count = [], [], []
        for k in range(len(bank)):
            starts = max(bank.length(k) - MIN_FRAMES_LEFT, 1)  # start frames 0 .. starts-1
            for b0 in range(0, starts, bin_frames):
                clip.append(k)
                first.append(b0)
                count.append(min(bin_frames, starts - b0))
        self.bin_frames = bin_frames
        self.bin_clip = np.array(clip)
        self.bin_first = np.array(first)
        self.bin_count = np.array(count)
        self.clip_first_bin = np.searchsorted(self.bin_clip, np.arange(len(bank)))
        self.clip_bins = np.bincount(self.bin_clip, minlength=len(bank))
        self.clip_last_bin = self.clip_first_bin + self.clip_bins - 1
        self.clip_names = list(bank.names)
        base = bank.weights[self.bin_clip] / self.clip_bins[self.bin_clip]
        if base.sum() <= 0:
            raise ValueError("every clip has weight 0")
        self.base = base / base.sum()
        self.attempts = np.zeros(len(base))
        self.failures = np.zeros(len(base))
        self._decay = 1.0 - 1.0 / config.memory_episodes
        self._update()

    def __len__(self) -> int:
        return len(self.base)

    def bin_of(self, clip: int, frame: int) -> int:
        return int(min(self.clip_first_bin[clip] + frame // self.bin_frames, self.clip_last_bin[clip]))

    def probabilities(self) -> np.ndarray:
        return self._p

    def _update(self) -> None:
        p = self.base
        if self.config.adaptive and self.failures.any():
            rate = np.where(self.base > 0, self.failures / (self.attempts + 1.0), 0.0)  # a prior of one success
            if self.config.weight_failures:
                rate = rate * self.base
            if rate.any():
                u = self.config.uniform_share
                p = u * self.base + (1.0 - u) * rate / rate.sum()
        self._p = p
        self._cumulative = np.cumsum(p)

    def sample(self, rng: np.random.Generator) -> tuple[int, int]:
        """(clip, start frame)."""
        b = int(np.searchsorted(self._cumulative, rng.random() * self._cumulative[-1], side="right"))
        b = min(b, len(self.base) - 1)
        return int(self.bin_clip[b]), int(self.bin_first[b] + rng.integers(self.bin_count[b]))

    def record(self, episodes: list[tuple[int, int, int, bool]]) -> None:
        """Episode ends ``(clip, start frame, end frame, failed)``; statistics decay per episode."""
        if not self.config.adaptive or not episodes:
            return
        decay = self._decay ** len(episodes)
        self.attempts *= decay
        self.failures *= decay
        for clip, start, end, failed in episodes:
            b0, b1 = self.bin_of(clip, start), self.bin_of(clip, end)
            self.attempts[b0 : b1 + 1] += 1.0
            if failed:
                self.failures[b1] += 1.0
                if b1 > self.clip_first_bin[clip]:
                    self.failures[b1 - 1] += self.config.preceding_weight
        self._update()

    def state(self, named: bool = False) -> dict:
        """The failure statistics per bin; ``named``: with each clip's name and number of bins, so that a
        sampler of another library can take over the statistics of the clips both hold (:meth:`load_state`)."""
        state = {"attempts": self.attempts.copy(), "failures": self.failures.copy()}
        if named:
            state["names"] = np.array(self.clip_names)
            state["clip_bins"] = self.clip_bins.copy()
        return state

    def load_state(self, state: dict) -> int:
        """Take over the statistics of :meth:`state`; returns how many clips' statistics were taken. Named
        statistics of another library are taken clip by clip, for the clips of the same name and number of
        bins (the others start afresh); unnamed ones only whole, from a library of as many bins."""
        if "names" not in state or np.array_equal(state["names"], self.clip_names):
            if state["attempts"].shape != self.attempts.shape:
                raise ValueError(f"sampling statistics of {len(state['attempts'])} bins, this library has {len(self.attempts)}")
            self.attempts[:] = state["attempts"]
            self.failures[:] = state["failures"]
            self._update()
            return len(self.clip_names)
        saved_first = np.concatenate([[0], np.cumsum(state["clip_bins"])])
        saved = {str(name): k for k, name in enumerate(state["names"])}
        self.attempts[:] = 0.0
        self.failures[:] = 0.0
        taken = 0
        for k, name in enumerate(self.clip_names):
            j = saved.get(name)
            first, bins = self.clip_first_bin[k], self.clip_bins[k]
            if j is None or state["clip_bins"][j] != bins:
                continue
            self.attempts[first : first + bins] = state["attempts"][saved_first[j] : saved_first[j] + bins]
            self.failures[first : first + bins] = state["failures"][saved_first[j] : saved_first[j] + bins]
            taken += 1
        self._update()
        return taken
