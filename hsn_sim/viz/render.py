"""Playback of reference trajectories: MuJoCo's interactive viewer, or offscreen rendering to mp4.

The "ghost" is the motion's own joint positions drawn as spheres and bones, over the humanoid
or beside it, so a viewer can see how faithfully the humanoid follows its source.
"""

from __future__ import annotations

import os
import time
from dataclasses import dataclass
from pathlib import Path

import mujoco
import numpy as np

from hsn_sim.sim.model import Humanoid, load_humanoid
from hsn_sim.sim.reference import ReferenceTrajectory

GHOST_RGBA = np.array([0.15, 0.85, 0.35, 0.55], dtype=np.float32)
GHOST_MODES = ("none", "over", "beside")
BESIDE_OFFSET = np.array([0.0, 1.0, 0.0])  # the ghost walks 1 m to the humanoid's left


def has_display() -> bool:
    return bool(os.environ.get("DISPLAY") or os.environ.get("WAYLAND_DISPLAY"))


class NoDisplayError(RuntimeError):
    pass


def add_ghost(scene: mujoco.MjvScene, joints: np.ndarray, parents: np.ndarray, rgba=GHOST_RGBA, radius: float = 0.03) -> None:
    """Append spheres at the joints (21, 3) and bones between them to a scene's user geoms."""
    for j, p in enumerate(joints):
        if scene.ngeom >= scene.maxgeom:
            return
        g = scene.geoms[scene.ngeom]
        mujoco.mjv_initGeom(g, mujoco.mjtGeom.mjGEOM_SPHERE, np.array([radius, 0, 0]), p, np.eye(3).ravel(), rgba)
        scene.ngeom += 1
        if parents[j] >= 0 and scene.ngeom < scene.maxgeom:
            g = scene.geoms[scene.ngeom]
            mujoco.mjv_initGeom(g, mujoco.mjtGeom.mjGEOM_CAPSULE, np.zeros(3), np.zeros(3), np.eye(3).ravel(), rgba)
            mujoco.mjv_connector(g, mujoco.mjtGeom.mjGEOM_CAPSULE, radius * 0.5, joints[parents[j]], p)
            scene.ngeom += 1


def ghost_positions(ghost: np.ndarray | None, mode: str) -> np.ndarray | None:
    if mode not in GHOST_MODES:
        raise ValueError(f"ghost mode {mode!r}; choose one of {', '.join(GHOST_MODES)}")
    if ghost is None or mode == "none":
        return None
    return ghost + (BESIDE_OFFSET if mode == "beside" else 0.0)


@dataclass
class VideoSettings:
    width: int = 640
    height: int = 480
    camera: str = "track"
    quality: str = "fast"  # "fast": no shadows, reflections or anti-aliasing (software rendering); "high": all on

    def check(self, model: mujoco.MjModel) -> None:
        if self.width % 16 or self.height % 16:
            raise ValueError(f"video size {self.width}x{self.height}: both must be multiples of 16 (codecs need it)")
        if self.width > model.vis.global_.offwidth or self.height > model.vis.global_.offheight:
            raise ValueError(
                f"video size {self.width}x{self.height} exceeds the model's offscreen buffer {model.vis.global_.offwidth}x{model.vis.global_.offheight}"
            )
        if self.quality not in ("fast", "high"):
            raise ValueError(f"quality {self.quality!r}; choose fast or high")
        try:
            model.camera(self.camera)
        except KeyError:
            names = [model.camera(i).name for i in range(model.ncam)]
            raise ValueError(f"no camera {self.camera!r}; cameras: {', '.join(names)}") from None


class OffscreenRenderer:
    """Renders humanoid states, with an optional ghost, to RGB frames."""

    def __init__(self, settings: VideoSettings | None = None, humanoid: Humanoid | None = None):
        self.humanoid = humanoid or load_humanoid()
        self.settings = settings or VideoSettings()
        model = self.humanoid.model
        self.settings.check(model)
        if self.settings.quality == "fast":
            model.vis.quality.offsamples = 0
        self.data = mujoco.MjData(model)
        self.renderer = mujoco.Renderer(model, self.settings.height, self.settings.width)
        flags = self.renderer.scene.flags
        high = self.settings.quality == "high"
        flags[mujoco.mjtRndFlag.mjRND_SHADOW] = high
        flags[mujoco.mjtRndFlag.mjRND_REFLECTION] = high

    def frame(self, qpos: np.ndarray, ghost: np.ndarray | None = None, markers: list[np.ndarray] | None = None) -> np.ndarray:
        model, data = self.humanoid.model, self.data
        data.qpos[:] = qpos
        data.qvel[:] = 0.0
        mujoco.mj_forward(model, data)
        self.renderer.update_scene(data, camera=self.settings.camera)
        scene = self.renderer.scene
        if ghost is not None:
            add_ghost(scene, ghost, self.humanoid.skeleton.parents)
        for point in markers or []:
            if scene.ngeom < scene.maxgeom:
                g = scene.geoms[scene.ngeom]
                size = np.array([0.15, 0.15, 0.01])
                mujoco.mjv_initGeom(
                    g, mujoco.mjtGeom.mjGEOM_CYLINDER, size, point, np.eye(3).ravel(), np.array([0.95, 0.6, 0.1, 0.8], np.float32)
                )
                scene.ngeom += 1
        return self.renderer.render()

    def close(self) -> None:
        self.renderer.close()


class EnvDisplay:
    """What a tracking environment's ``render()`` shows: offscreen frames (``rgb_array``) or MuJoCo's
    passive viewer (``human``, a display needed), the reference joints drawn as a ghost."""

    def __init__(self, mode: str):
        self.mode = mode
        self._renderer: OffscreenRenderer | None = None
        self._viewer = None

    def show(self, model: mujoco.MjModel, data: mujoco.MjData, ghost: np.ndarray, parents: np.ndarray):
        if self.mode == "rgb_array":
            if self._renderer is None:
                self._renderer = OffscreenRenderer()
            return self._renderer.frame(data.qpos, ghost)
        if not has_display():
            raise NoDisplayError("render_mode='human' needs a display; use render_mode='rgb_array' and write a video")
        if self._viewer is None:
            import mujoco.viewer

            self._viewer = mujoco.viewer.launch_passive(model, data)
        with self._viewer.lock():
            self._viewer.user_scn.ngeom = 0
            add_ghost(self._viewer.user_scn, ghost, parents)
        self._viewer.sync()
        return None

    def close(self) -> None:
        if self._renderer is not None:
            self._renderer.close()
            self._renderer = None
        if self._viewer is not None:
            self._viewer.close()
            self._viewer = None


def write_video(
    reference: ReferenceTrajectory,
    path: str | Path,
    ghost: np.ndarray | None = None,
    ghost_mode: str = "over",
    settings: VideoSettings | None = None,
    progress: bool = True,
) -> Path:
    """Render every frame of a reference trajectory to an mp4 at the trajectory's frame rate."""
    import imageio.v2 as imageio
    from tqdm import tqdm

    ghost = ghost_positions(ghost, ghost_mode)
    renderer = OffscreenRenderer(settings)
    path = Path(path)
    try:
        with imageio.get_writer(path, fps=reference.fps, codec="libx264", quality=7, macro_block_size=16) as writer:
            for t in tqdm(range(len(reference)), desc=f"rendering {path.name}", unit=" frames", disable=not progress):
                writer.append_data(renderer.frame(reference.qpos[t], None if ghost is None else ghost[t]))
    finally:
        renderer.close()
    return path


def play_in_viewer(
    reference: ReferenceTrajectory, ghost: np.ndarray | None = None, ghost_mode: str = "over", loop: bool = True
) -> None:
    """Play at the motion's real speed in MuJoCo's viewer. Space pauses, Backspace restarts, G toggles the ghost."""
    if not has_display():
        raise NoDisplayError(
            "no display (DISPLAY is not set), so the interactive viewer cannot open; render a video instead with --video out.mp4"
        )
    import mujoco.viewer

    humanoid = load_humanoid()
    model = humanoid.model
    data = mujoco.MjData(model)
    ghost = ghost_positions(ghost, ghost_mode)
    state = {"paused": False, "t": 0, "ghost": ghost is not None}

    def on_key(key: int) -> None:
        if key == ord(" "):
            state["paused"] = not state["paused"]
        elif key == 259:  # backspace
            state["t"] = 0
        elif key in (ord("G"), ord("g")):
            state["ghost"] = not state["ghost"]

    with mujoco.viewer.launch_passive(model, data, key_callback=on_key) as viewer:
        start, shown = time.perf_counter(), 0
        while viewer.is_running():
            t = state["t"]
            data.qpos[:] = reference.qpos[t]
            mujoco.mj_forward(model, data)
            with viewer.lock():
                viewer.user_scn.ngeom = 0
                if state["ghost"] and ghost is not None:
                    add_ghost(viewer.user_scn, ghost[t], humanoid.skeleton.parents)
            viewer.sync()
            if state["paused"]:
                start = time.perf_counter() - shown / reference.fps
            else:
                shown += 1
                state["t"] = t + 1
                if state["t"] >= len(reference):
                    if not loop:
                        break
                    state["t"] = 0
            time.sleep(max(0.0, start + shown / reference.fps - time.perf_counter()))
