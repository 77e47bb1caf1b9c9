"""``hsn_sim/Track-v0``: DeepMimic-style motion tracking with the hsn_sim humanoid in MuJoCo.

The policy acts at 30 Hz, the physics runs at 240 Hz (8 steps per action; the model's timestep
and the implicitfast integrator keep the stiff PD loops and contacts stable). Every actuator is a
PD position servo; the action sets its target as an offset around the reference pose,

    target_j = q_ref,j(t + 1) + scale_j * a_j,   a in [-1, 1]^35,

so a zero action means "follow the reference". ``scale_j`` = a quarter of the joint's range,
between 0.15 and 0.6 rad.

Observation (float32, all in the character's heading frame: pelvis yaw removed, origin at the
pelvis; K = ``future_frames`` reference frames t+1 ... t+K, then one more for each offset of
``far_frames``, e.g. (10, 20): frames t+10 and t+20, so that a policy sees a change of gait or
heading coming a fraction of a second ahead; past the clip's end, its last frame)

    ===========================  =====  ==================================================
    part                          size  content
    ===========================  =====  ==================================================
    root height                       1  pelvis z (m)
    body positions                   60  the 20 non-root bodies relative to the pelvis (m)
    body orientations               126  21 rotation matrices, first two columns
    body linear velocities           63  (m/s)
    body angular velocities          63  (rad/s)
    per future frame k (x K + F)    315  reference body positions relative to the pelvis (63),
                                         reference minus simulated body positions (63),
                                         reference orientations (126), reference minus
                                         simulated linear velocities (63)
    phase (``phase_obs=True``)        1  frame / clip length, for one-clip training
    ===========================  =====  ==================================================

Reward: DeepMimic's terms (Peng et al. 2018, and its code's weights), each exp(-k * error), all
in ``info["reward_terms"]``; reward = sum of weight * term:

    ===========  ======  =====  ===========================================================
    term         weight  k      error
    ===========  ======  =====  ===========================================================
    pose         0.5     2      sum over hinges of (q_ref - q)^2 (rad^2)
    velocity     0.05    0.1    sum over hinges of (dq_ref - dq)^2 ((rad/s)^2)
    end_effector 0.15    40     sum over wrists and ankles of |p_ref - p|^2 (m^2)
    root         0.2     5      |p_ref - p|^2 + 0.1 angle^2 + 0.01 |v_ref - v|^2 + 0.001 |w_ref - w|^2 of the pelvis
    com          0.1     10     |v_com,ref - v_com|^2 ((m/s)^2)
    ===========  ======  =====  ===========================================================

Episodes start at a random frame of a random clip of the library (reference state
initialisation). ``terminated``: a body other than the feet touches the ground, the mean body
position error exceeds ``termination_distance`` (0.3 m), or the physics diverges
(``info["physics_error"]``, reward 0). ``truncated``: the reference ran out, or the time limit
(``max_episode_steps`` of the registration, through gymnasium's ``TimeLimit``).

``motions``: a MotionLibrary or the path of a saved one; by default (``gym.make("hsn_sim/Track-v0")``)
the packaged clips, the pybullet package's DeepMimic walk and run (``MotionLibrary.packaged``).

Version history: v0, first release.
"""

from __future__ import annotations

import copy
import warnings
from dataclasses import dataclass

import gymnasium as gym
import mujoco
import numpy as np

from hsn_sim.envs.library import Clip, MotionLibrary, body_velocities
from hsn_sim.envs.tracking.config import ActionConfig
from hsn_sim.envs.tracking.state import PHYSICS_STATE, EnvState
from hsn_sim.sim.model import load_humanoid

OBS_LAYOUT_VERSION = 1
CONTROL_HZ = 30


@dataclass(frozen=True)
class RewardConfig:
    weights: tuple[float, ...] = (0.5, 0.05, 0.15, 0.2, 0.1)
    scales: tuple[float, ...] = (2.0, 0.1, 40.0, 5.0, 10.0)
    names: tuple[str, ...] = ("pose", "velocity", "end_effector", "root", "com")


FRAME_BLOCK = 315  # observation inputs per future frame


def observation_size(future_frames: int, phase_obs: bool = False, far_frames: tuple[int, ...] = ()) -> int:
    """The observation's length (the table in this module's docstring)."""
    return 1 + 60 + 126 + 63 + 63 + FRAME_BLOCK * (future_frames + len(far_frames)) + (1 if phase_obs else 0)


def check_far_frames(far_frames, future_frames: int) -> tuple[int, ...]:
    """``far_frames`` as a tuple of increasing offsets beyond ``future_frames``."""
    far = tuple(int(k) for k in far_frames)
    if any(b <= a for a, b in zip((future_frames, *far), far, strict=False)):
        raise ValueError(f"far_frames must increase and lie beyond future_frames={future_frames}, got {list(far)}")
    return far


def _squared(x: np.ndarray) -> float:
    """Sum of squares (a dot product: np.sum's overhead dominates on arrays this small)."""
    flat = x.ravel()
    return float(flat @ flat)


def _heading(rot: np.ndarray) -> np.ndarray:
    """3x3 rotation about z by the yaw of a body whose forward axis is the first column of ``rot``."""
    fx, fy = rot[0, 0], rot[1, 0]
    n = np.hypot(fx, fy)
    c, s = (fx / n, fy / n) if n > 1e-9 else (1.0, 0.0)
    return np.array([[c, -s, 0.0], [s, c, 0.0], [0.0, 0.0, 1.0]])


class TrackingEnv(gym.Env):
    metadata = {"render_modes": ["human", "rgb_array"], "render_fps": CONTROL_HZ}
    steps_after_termination = False  # True: a caller that keeps a fallen character going says so (no warning)

    def __init__(
        self,
        motions: MotionLibrary | str | None = None,
        future_frames: int = 2,
        termination_distance: float = 0.3,
        phase_obs: bool = False,
        render_mode: str | None = None,
        far_frames: tuple[int, ...] = (),
        reward: RewardConfig = RewardConfig(),
        failure_weighted: bool = True,
    ):
        super().__init__()
        if motions is None:
            motions = MotionLibrary.packaged()
        elif isinstance(motions, str):
            motions = MotionLibrary.load(motions)
        if not isinstance(motions, MotionLibrary):
            raise TypeError(f"motions must be a MotionLibrary or the path of a saved one, got {type(motions).__name__}")
        if future_frames < 1:
            raise ValueError(f"future_frames must be at least 1, got {future_frames}")
        if render_mode not in (None, *self.metadata["render_modes"]):
            raise ValueError(f"render_mode {render_mode!r}; choose one of {self.metadata['render_modes']}")
        for clip in motions.clips:
            if abs(clip.fps - CONTROL_HZ) > 1e-6:
                raise ValueError(f"clip {clip.name!r} runs at {clip.fps} fps; the environment acts at {CONTROL_HZ} Hz")
        self.library = motions
        self.future_frames = future_frames
        self.far_frames = check_far_frames(far_frames, future_frames)
        self.termination_distance = termination_distance
        self.phase_obs = phase_obs
        self.render_mode = render_mode
        self.reward_config = reward
        self.failure_weighted = failure_weighted

        self.humanoid = load_humanoid()
        h = self.humanoid
        self.model = copy.copy(h.model)  # this env's own: a change to model.opt here must not reach other envs
        self.data = mujoco.MjData(self.model)
        self.substeps = int(round(1.0 / (CONTROL_HZ * self.model.opt.timestep)))
        self.body_ids = h.body_ids
        self.hinge_qpos = np.array([h.hinges[k].qpos for k in h.actuator_hinges])
        self.hinge_dof = np.array([h.hinges[k].dof for k in h.actuator_hinges])
        ranges = self.model.actuator_ctrlrange.copy()
        self.ctrl_low, self.ctrl_high = ranges[:, 0], ranges[:, 1]
        self.action_scale = ActionConfig().scales(ranges)  # v0's scales are Track-v1's defaults
        sk = h.skeleton
        self.end_effectors = sk.indices(["left_wrist", "right_wrist", "left_ankle", "right_ankle"])
        foot_geoms = [self.model.geom(f"{s}_foot").id for s in ("left", "right")]
        self.floor = self.model.geom("floor").id
        self.allowed_ground = np.zeros(self.model.ngeom, bool)
        self.allowed_ground[foot_geoms] = True

        nu = self.model.nu
        self.action_space = gym.spaces.Box(-1.0, 1.0, shape=(nu,), dtype=np.float32)
        self.observation_space = gym.spaces.Box(
            -np.inf, np.inf, shape=(observation_size(future_frames, phase_obs, self.far_frames),), dtype=np.float32
        )
        self.clip_index, self.frame = 0, 0
        self._ended: str | None = None  # how the episode ended: "terminated", "truncated" or None
        self._warned_after_end = False
        self._display = None

    # --- gymnasium API ---
    def reset(self, *, seed: int | None = None, options: dict | None = None):
        super().reset(seed=seed)
        options = options or {}
        self._ended = None
        if "clip" in options:
            n = len(self.library.clips)
            clip = options["clip"]
            if isinstance(clip, bool) or not isinstance(clip, (int, np.integer)) or not 0 <= clip < n:
                raise ValueError(f"options['clip'] = {clip!r}: give a clip index 0 to {n - 1} (the library has {n} clips)")
            self.clip_index = int(clip)
            self.frame = int(options.get("frame", 0))
        else:
            self.clip_index, self.frame = self.library.sample(self.np_random, min_frames_left=2)
        clip = self.library.clips[self.clip_index]
        if not 0 <= self.frame < len(clip) - 1:
            raise ValueError(f"start frame {self.frame} outside clip {clip.name!r} of {len(clip)} frames")
        mujoco.mj_resetData(self.model, self.data)
        self.data.qpos[:] = clip.qpos[self.frame]
        self.data.qvel[:] = clip.qvel[self.frame]
        self.data.ctrl[:] = clip.qpos[self.frame, self.hinge_qpos]
        mujoco.mj_forward(self.model, self.data)
        self._warnings = self._warning_count()
        self._update_state()
        return self._observation(), {"clip": clip.name, "frame": self.frame}

    def step(self, action):
        action = np.asarray(action, dtype=np.float64)
        if action.shape != self.action_space.shape:
            raise ValueError(f"action has shape {action.shape}, expected {self.action_space.shape}")
        if not np.all(np.isfinite(action)):
            raise ValueError(f"action contains NaN or inf at indices {np.flatnonzero(~np.isfinite(action)).tolist()}")
        if self.frame + 1 >= len(self.library.clips[self.clip_index]):
            raise RuntimeError(
                f"the episode was truncated at the end of clip {self.library.clips[self.clip_index].name!r} "
                f"(frame {self.frame}); call reset()"
            )
        if self._ended == "terminated" and not self._warned_after_end and not self.steps_after_termination:
            warnings.warn(
                "step() after the episode terminated (the character fell or lost the reference); call reset()", stacklevel=2
            )
            self._warned_after_end = True
        clip = self.library.clips[self.clip_index]
        target = clip.qpos[self.frame + 1, self.hinge_qpos] + self.action_scale * np.clip(action, -1.0, 1.0)
        self.data.ctrl[:] = np.clip(target, self.ctrl_low, self.ctrl_high)
        mujoco.mj_step(self.model, self.data, nstep=self.substeps)
        self.frame += 1
        error = self._physics_error()
        if error is not None:
            info = {"physics_error": error, "clip": clip.name, "frame": self.frame, "reward_terms": {}}
            if self.failure_weighted:
                self.library.record(self.clip_index, True)
            obs = np.zeros(self.observation_space.shape, np.float32)
            self._ended = "terminated"
            return obs, 0.0, True, False, info
        mujoco.mj_kinematics(self.model, self.data)
        mujoco.mj_comPos(self.model, self.data)
        mujoco.mj_comVel(self.model, self.data)
        self._update_state()
        terms = self._reward_terms(clip)
        reward = float(np.dot(self.reward_config.weights, terms))
        body_error = float(np.linalg.norm(self.body_pos - clip.body_pos[self.frame], axis=1).mean())
        fell = self._ground_contact()
        terminated = fell or body_error > self.termination_distance
        truncated = (not terminated) and self.frame >= len(clip) - 1
        info = {
            "reward_terms": dict(zip(self.reward_config.names, terms.tolist(), strict=True)),
            "body_error": body_error,
            "fell": fell,
            "clip": clip.name,
            "frame": self.frame,
            "reference_ended": truncated,
        }
        if (terminated or truncated) and self.failure_weighted:
            self.library.record(self.clip_index, terminated)
        if terminated or truncated:
            self._ended = "terminated" if terminated else "truncated"
        if self.render_mode == "human":
            self.render()
        return self._observation(), reward, terminated, truncated, info

    def set_reference(self, clip: Clip, dropped: int = 0) -> None:
        """Track ``clip`` from now on in place of the episode's clip: a reference that changes while it is
        tracked (the controller's, which grows ahead, is cut for new goals and drops old frames). ``dropped``:
        frames cut from its front since the last call; the frame tracked moves back by as many."""
        if abs(clip.fps - CONTROL_HZ) > 1e-6:
            raise ValueError(f"clip {clip.name!r} runs at {clip.fps} fps; the environment acts at {CONTROL_HZ} Hz")
        if not 0 <= dropped <= self.frame:
            raise ValueError(f"dropped {dropped} frames: give 0 to the frame tracked ({self.frame})")
        self.library.clips[self.clip_index] = clip
        self.frame -= dropped

    # --- state ---
    def save_state(self) -> EnvState:
        """Everything the next step depends on besides the library (the controller rewinds with it)."""
        physics = np.empty(mujoco.mj_stateSize(self.model, PHYSICS_STATE))
        mujoco.mj_getState(self.model, self.data, physics, PHYSICS_STATE)
        return EnvState(physics, self.clip_index, self.frame, self.data.warning.number.copy(), self._ended)

    def restore_state(self, state: EnvState) -> None:
        """Back to a saved state, MuJoCo's warning counters included: else every later step would report the
        warning of the step undone again."""
        mujoco.mj_setState(self.model, self.data, state.physics, PHYSICS_STATE)
        mujoco.mj_forward(self.model, self.data)
        self.data.warning.number[:] = state.warnings
        self.clip_index, self.frame, self._ended = state.clip, state.frame, state.ended
        self._warnings = self._warning_count()
        self._update_state()

    def _warning_count(self) -> int:
        return int(self.data.warning.number.sum())

    def _physics_error(self) -> str | None:
        count = self._warning_count()
        if count != self._warnings:
            names = [mujoco.mjtWarning(i).name for i, n in enumerate(self.data.warning.number) if n]
            self._warnings = count
            return f"MuJoCo warning(s) {', '.join(names)}"
        if not (np.all(np.isfinite(self.data.qpos)) and np.all(np.isfinite(self.data.qvel))):
            return "non-finite state"
        return None

    def _update_state(self) -> None:
        d = self.data
        self.body_pos = d.xpos[self.body_ids].copy()
        self.body_rot = d.xmat[self.body_ids].reshape(-1, 3, 3).copy()
        self.body_vel, self.body_angvel, self.com_vel = body_velocities(self.model, d, self.body_ids)

    def _ground_contact(self) -> bool:
        n = self.data.ncon
        if n == 0:
            return False
        geoms = self.data.contact.geom[:n]
        other = np.where(geoms[:, 0] == self.floor, geoms[:, 1], np.where(geoms[:, 1] == self.floor, geoms[:, 0], -1))
        other = other[other >= 0]
        return bool(np.any(~self.allowed_ground[other]))

    def _reward_terms(self, clip) -> np.ndarray:
        t = self.frame
        d = self.data
        pose = _squared(clip.qpos[t, self.hinge_qpos] - d.qpos[self.hinge_qpos])
        vel = _squared(clip.qvel[t, self.hinge_dof] - d.qvel[self.hinge_dof])
        ee = _squared(clip.body_pos[t, self.end_effectors] - self.body_pos[self.end_effectors])
        rel = clip.body_rot[t, 0] @ self.body_rot[0].T
        angle = np.arccos(np.clip((np.trace(rel) - 1.0) / 2.0, -1.0, 1.0))
        root = (
            _squared(clip.body_pos[t, 0] - self.body_pos[0])
            + 0.1 * angle**2
            + 0.01 * _squared(clip.qvel[t, 0:3] - d.qvel[0:3])
            + 0.001 * _squared(clip.qvel[t, 3:6] - d.qvel[3:6])
        )
        com = _squared(clip.com_vel[t] - self.com_vel)
        errors = np.array([pose, vel, ee, root, com])
        return np.exp(-np.asarray(self.reward_config.scales) * errors)

    def _observation(self) -> np.ndarray:
        clip = self.library.clips[self.clip_index]
        root = self.body_pos[0]
        inv = _heading(self.body_rot[0]).T  # world -> heading frame
        rel = (self.body_pos - root) @ inv.T
        rot = np.einsum("ij,bjk->bik", inv, self.body_rot)[:, :, :2]
        parts = [
            [root[2]],
            rel[1:].ravel(),
            rot.ravel(),
            (self.body_vel @ inv.T).ravel(),
            (self.body_angvel @ inv.T).ravel(),
        ]
        last = len(clip) - 1
        for k in (*range(1, self.future_frames + 1), *self.far_frames):
            t = min(self.frame + k, last)
            ref_pos = clip.body_pos[t]
            parts += [
                ((ref_pos - root) @ inv.T).ravel(),
                ((ref_pos - self.body_pos) @ inv.T).ravel(),
                np.einsum("ij,bjk->bik", inv, clip.body_rot[t])[:, :, :2].ravel(),
                ((clip.body_vel[t] - self.body_vel) @ inv.T).ravel(),
            ]
        if self.phase_obs:
            parts.append([self.frame / max(last, 1)])
        return np.concatenate(parts).astype(np.float32)

    # --- rendering ---
    def render(self):
        if self.render_mode is None:
            return None
        clip = self.library.clips[self.clip_index]
        ghost = clip.body_pos[min(self.frame, len(clip) - 1)]
        if self._display is None:
            from hsn_sim.viz.render import EnvDisplay

            self._display = EnvDisplay(self.render_mode)
        return self._display.show(self.model, self.data, ghost, self.humanoid.skeleton.parents)

    def close(self):
        if self._display is not None:
            self._display.close()
            self._display = None
