"""The controller on screen: MuJoCo's interactive viewer, or an offscreen mp4 of the same scene.

Scene: the simulated humanoid, the kinematic reference as a ghost (spheres and bones), a disc on
each goal not reached yet. Viewer keys: Space pauses, G toggles the ghost, R puts the character
back onto the reference, N adds a goal 3 m ahead of the character, M moves the next goal 1 m to
the character's left.
"""

from __future__ import annotations

import time
from pathlib import Path

import numpy as np

from hsn_sim.envs.track import CONTROL_HZ
from hsn_sim.viz.render import NoDisplayError, OffscreenRenderer, VideoSettings, add_ghost, has_display


def _markers(controller, step: int) -> list[np.ndarray]:
    return [np.array([g[0], g[1], 0.005]) for g in controller.pending_goals_at(step)]


def record_video(
    controller,
    path: str | Path,
    duration: float,
    settings: VideoSettings | None = None,
    ghost: bool = True,
    hold: float = 0.0,
    on_step=None,
) -> dict:
    """Run the controller until every goal is reached and stood at ``hold`` seconds, or for ``duration``
    seconds, rendering every control step of the motion it kept (falls it rewound are not in it) as soon
    as no rewind can take it back, so that a video of any length holds no more than the rewind history in
    memory; ``on_step`` runs after each step besides; returns the summary."""
    import imageio.v2 as imageio

    renderer = OffscreenRenderer(settings or VideoSettings())
    written = 0
    try:
        with imageio.get_writer(path, fps=CONTROL_HZ, codec="libx264", quality=7, macro_block_size=16) as writer:

            def flush(c, upto: int | None = None) -> None:
                nonlocal written
                for step in range(written, c.settled_steps if upto is None else upto):
                    reference = c.reference_at(step) if ghost else None
                    writer.append_data(renderer.frame(c.log.qpos[step], reference, markers=_markers(c, step)))
                    written += 1

            def step_done(c) -> None:
                flush(c)
                if on_step is not None:
                    on_step(c)

            summary = controller.run(duration, on_step=step_done, show_progress=True, hold=hold)
            flush(controller, len(controller.log.qpos))
    finally:
        renderer.close()
    summary["video"] = str(path)
    return summary


def run_viewer(controller, duration: float) -> dict:
    """The interactive viewer at real time (needs a display). It shows the simulation
    ``history_seconds`` behind its front, so that a fall the controller rewinds is never on screen; a
    key that changes the run (R, N, M) first rewinds the simulation to the step on screen."""
    if not has_display():
        raise NoDisplayError("no display (DISPLAY is not set); render a video instead with --video out.mp4")
    import mujoco
    import mujoco.viewer

    model, log = controller.env.model, controller.log
    delay = int(round(controller.config.history_seconds * CONTROL_HZ)) if controller.rewinding else 0
    total = int(round(duration * CONTROL_HZ))
    shown = mujoco.MjData(model)  # the step on screen, behind the simulation's front
    state = {"paused": False, "ghost": True, "step": 0}
    keys: list[int] = []  # pressed in the viewer's thread, handled in the loop below

    def handle(key: int) -> None:
        if key == ord(" "):
            state["paused"] = not state["paused"]
        elif key == ord("G"):
            state["ghost"] = not state["ghost"]
        elif key in (ord("R"), ord("N"), ord("M")):
            ahead = min(len(log.qpos) - state["step"], len(controller.history))
            if ahead > 0:
                controller.restore(ahead)
            if key == ord("R"):
                controller.reset_onto_reference()
                return
            q = controller.env.data.qpos
            heading = np.arctan2(2 * (q[3] * q[6] + q[4] * q[5]), 1 - 2 * (q[5] ** 2 + q[6] ** 2))
            if key == ord("N"):
                controller.add_goal(q[:2] + 3.0 * np.array([np.cos(heading), np.sin(heading)]))
            else:
                pending = [g for g, t in zip(controller.goals, controller.reached, strict=True) if t is None]
                if pending:
                    left = np.array([-np.sin(heading), np.cos(heading)])
                    controller.set_goals([pending[0] + left, *pending[1:]])

    began = time.perf_counter()
    with mujoco.viewer.launch_passive(model, shown, key_callback=keys.append) as viewer:
        while viewer.is_running() and state["step"] < total:
            tick = time.perf_counter()
            while keys:
                handle(keys.pop(0))
            if not state["paused"]:
                state["step"] += 1
                while len(log.qpos) < min(state["step"] + delay, total):
                    controller.step()
            step = max(min(state["step"], len(log.qpos)) - 1, 0)
            with viewer.lock():
                if log.qpos:
                    shown.qpos[:] = log.qpos[step]
                    mujoco.mj_forward(model, shown)
                scene = viewer.user_scn
                scene.ngeom = 0
                if state["ghost"] and log.qpos:
                    add_ghost(scene, controller.reference_at(step), controller.humanoid.skeleton.parents)
                for p in _markers(controller, step) if log.qpos else []:
                    g = scene.geoms[scene.ngeom]
                    mujoco.mjv_initGeom(
                        g,
                        mujoco.mjtGeom.mjGEOM_CYLINDER,
                        np.array([0.15, 0.15, 0.01]),
                        p,
                        np.eye(3).ravel(),
                        np.array([0.95, 0.6, 0.1, 0.8], np.float32),
                    )
                    scene.ngeom += 1
            viewer.sync()
            time.sleep(max(0.0, 1.0 / CONTROL_HZ - (time.perf_counter() - tick)))
        controller.ended = "time_out" if state["step"] >= total else "viewer_closed"
    return controller.summary(time.perf_counter() - began)
