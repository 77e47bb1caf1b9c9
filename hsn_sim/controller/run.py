"""A run of the controller: stepping until the duration is simulated, a fall is kept, or every goal
has been reached and stood at for ``hold`` seconds; the wall time it took, without the callers' own."""

from __future__ import annotations

import time
from collections.abc import Callable
from typing import TYPE_CHECKING

import numpy as np

from hsn_sim.envs.track import CONTROL_HZ

if TYPE_CHECKING:
    from hsn_sim.controller.loop import Controller


def run(
    c: Controller,
    duration: float | None = None,
    stop_when_done: bool = True,
    stop_on_fall: bool = True,
    on_step: Callable[[Controller], None] | None = None,
    show_progress: bool = False,
    hold: float = 0.0,
) -> dict:
    """Step until the log holds the duration, or a fall is kept without reset, or (``stop_when_done``) every
    goal has been reached ``hold`` seconds ago, standing (this may go past the duration); returns the
    summary, whose ``ended`` says which. ``on_step`` runs after each step (a video writer); its time is not
    the controller's."""
    from hsn_sim.progress import progress

    duration = duration or c.duration or 60.0
    if not (np.isfinite(duration) and duration > 0 and np.isfinite(hold) and hold >= 0):
        raise ValueError(f"duration {duration} s, hold {hold} s: give a positive duration and a hold of 0 or more")
    total, began, outside = int(round(duration * CONTROL_HZ)), time.perf_counter(), 0.0
    c.ended = "time_out"
    with progress(total=total, desc="simulating", unit=" steps", disable=not show_progress, leave=False) as bar:
        while True:
            n = len(c.log.qpos)  # rewinds take steps back
            if stop_when_done and c.done and n >= round((c.queue.last_reached + hold) * CONTROL_HZ):
                c.ended = "all_goals_reached"
                break
            if n >= total and not (stop_when_done and c.done):
                break
            result = c.step()
            bar.update(min(len(c.log.qpos), total) - bar.n)
            if on_step is not None:
                tick = time.perf_counter()
                on_step(c)
                outside += time.perf_counter() - tick
            if result["fell"] and stop_on_fall and not c.config.reset_on_fall:
                c.ended = "fall_kept"
                break
    return c.summary(time.perf_counter() - began - outside)
