"""Random pushes during a run: a horizontal force on the pelvis, in a random direction, for a moment,
every few seconds; and whether the character absorbed each (no fall within ``ABSORB_SECONDS``).

A push is a force held in MuJoCo's ``xfrc_applied`` for ``seconds``: ``force`` N for 0.2 s is an
impulse of ``force`` x 0.2 N s (150 N: 30 N s, 0.44 m/s on the humanoid's 68 kg). Pushes start
``interval`` seconds apart, drawn uniformly between its bounds, the first after the first
interval. The schedule is a function of simulated time (the log's length), so a rewind that goes
back before a push gives it again. A fall undone by a rewind counts as a fall.
"""

from __future__ import annotations

import numpy as np

from hsn_sim.envs.track import CONTROL_HZ

ABSORB_SECONDS = 2.0


class Pushes:
    """Pass as ``on_step`` to :meth:`Controller.run` (it sets the force for the next step); :meth:`report` at the end."""

    def __init__(
        self,
        seed: int,
        force: float = 150.0,
        seconds: float = 0.2,
        interval: tuple[float, float] = (2.0, 4.0),
        until: float = 600.0,
    ):
        if not (force > 0 and seconds > 0 and 0 < interval[0] <= interval[1]):
            raise ValueError(
                f"pushes of {force} N for {seconds} s every {interval} s: give positive numbers, the interval (low, high)"
            )
        rng = np.random.default_rng([seed, 2])
        starts, t = [], 0.0
        while True:
            t += rng.uniform(*interval)
            if t >= until:
                break
            starts.append(int(round(t * CONTROL_HZ)))
        self.starts = np.array(starts, dtype=int)  # the step each push begins at
        angles = rng.uniform(-np.pi, np.pi, len(starts))
        self.forces = force * np.stack([np.cos(angles), np.sin(angles), np.zeros(len(starts))], axis=1)
        self.steps = max(int(round(seconds * CONTROL_HZ)), 1)
        self.force, self.seconds, self.interval = force, seconds, interval
        self.falls: list[int] = []  # the steps at which a fall happened (kept or rewound)
        self._seen = (0, 0, 0)  # log length, falls, rewinds after the last step

    def __call__(self, c) -> None:
        n = len(c.log.qpos)
        if c.log.falls > self._seen[1] or c.log.rewinds > self._seen[2]:
            self.falls.append(self._seen[0] + 1)  # the step just made fell (a rewind has taken the log back since)
        self._seen = (n, c.log.falls, c.log.rewinds)
        pelvis = c.env.model.body("pelvis").id
        active = np.flatnonzero((self.starts <= n) & (n < self.starts + self.steps))
        c.env.data.xfrc_applied[pelvis, :3] = self.forces[active[0]] if len(active) else 0.0

    def report(self, c) -> dict:
        """Pushes given (begun before the run's end), judged (their 2 s over, or a fall in them) and absorbed."""
        end, window = len(c.log.qpos), int(round(ABSORB_SECONDS * CONTROL_HZ))
        falls = np.array(self.falls, dtype=int)
        given = self.starts[self.starts < end]
        fell = np.array([bool(np.any((falls >= s) & (falls < s + window))) for s in given], dtype=bool)
        judged = fell | (given + window <= end)
        return {
            "force_n": self.force,
            "seconds": self.seconds,
            "interval_s": list(self.interval),
            "given": int(len(given)),
            "judged": int(judged.sum()),
            "absorbed": int((judged & ~fell).sum()),
        }
