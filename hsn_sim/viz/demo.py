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


def _pending_goals(controller) -> list[np.ndarray]:
    return [np.array([g[0], g[1], 0.005]) for g, t in zip(controller.goals, controller.reached, strict=True) if t is None]


def _reference_joints(controller) -> np.ndarray:
    return controller.clip.body_pos[min(controller.frame, len(controller.clip) - 1)]


def record_video(
    controller, path: str | Path, duration: float, settings: VideoSettings | None = None, ghost: bool = True
) -> dict:
    """Run the controller for ``duration`` seconds, rendering every control step; returns the summary."""
    import imageio.v2 as imageio

    renderer = OffscreenRenderer(settings or VideoSettings())
    frames = []

    def capture(c):
        frames.append(renderer.frame(c.env.data.qpos, _reference_joints(c) if ghost else None, markers=_pending_goals(c)))

    try:
        summary = controller.run(duration, stop_when_done=False, on_step=capture)
        with imageio.get_writer(path, fps=CONTROL_HZ, codec="libx264", quality=7, macro_block_size=16) as writer:
            for f in frames:
                writer.append_data(f)
    finally:
        renderer.close()
    summary["video"] = str(path)
    return summary


def run_viewer(controller, duration: float) -> dict:
    """The interactive viewer at real time (needs a display)."""
    if not has_display():
        raise NoDisplayError("no display (DISPLAY is not set); render a video instead with --video out.mp4")
    import mujoco
    import mujoco.viewer

    state = {"paused": False, "ghost": True}

    def on_key(key: int) -> None:
        if key == ord(" "):
            state["paused"] = not state["paused"]
        elif key == ord("G"):
            state["ghost"] = not state["ghost"]
        elif key == ord("R"):
            controller.obs, _ = controller.env.reset(
                options={"clip": 0, "frame": min(controller.frame, len(controller.clip) - 2)}
            )
        elif key in (ord("N"), ord("M")):
            q = controller.env.data.qpos
            heading = np.arctan2(2 * (q[3] * q[6] + q[4] * q[5]), 1 - 2 * (q[5] ** 2 + q[6] ** 2))
            ahead = q[:2] + 3.0 * np.array([np.cos(heading), np.sin(heading)])
            if key == ord("N"):
                controller.add_goal(ahead)
            else:
                pending = [g for g, t in zip(controller.goals, controller.reached, strict=True) if t is None]
                if pending:
                    left = np.array([-np.sin(heading), np.cos(heading)])
                    controller.set_goals([pending[0] + left, *pending[1:]])

    began = time.perf_counter()
    with mujoco.viewer.launch_passive(controller.env.model, controller.env.data, key_callback=on_key) as viewer:
        steps = 0
        while viewer.is_running() and steps < duration * CONTROL_HZ:
            tick = time.perf_counter()
            if not state["paused"]:
                controller.step()
                steps += 1
            with viewer.lock():
                scene = viewer.user_scn
                scene.ngeom = 0
                if state["ghost"]:
                    add_ghost(scene, _reference_joints(controller), controller.humanoid.skeleton.parents)
                for p in _pending_goals(controller):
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
    return controller.summary(time.perf_counter() - began)
