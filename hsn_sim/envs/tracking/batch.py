"""N humanoids tracking references at once: the core that both the gymnasium env (N = 1) and the
SB3 ``VecEnv`` (N = 16-256) run.

Each environment has its own ``MjModel`` copy (friction and mass are randomised per episode) and
``MjData``; ``mj_step`` releases the GIL, so a small thread pool steps them in parallel. Everything
else (reference lookup, reward, observation, termination) is numpy over the N at once. Each
environment draws every random number from its own generator (``rngs[i]``), so environment i of a
batch behaves exactly as a single environment with the same seed.
"""

from __future__ import annotations

import copy
from concurrent.futures import ThreadPoolExecutor

import mujoco
import numpy as np

from hsn_sim.envs.library import _cross, origin_velocities
from hsn_sim.envs.tracking import observations, rewards, terminations
from hsn_sim.envs.tracking.config import TrackingConfig
from hsn_sim.envs.tracking.motions import ReferenceBank, StartSampler
from hsn_sim.envs.tracking.state import PHYSICS_STATE, EnvState, SimState
from hsn_sim.sim.model import load_humanoid


def _is_index(value) -> bool:
    return isinstance(value, (int, np.integer)) and not isinstance(value, bool)


class TrackingBatch:
    """n environments over one ReferenceBank; reset, step, observe and save/restore by index."""

    def __init__(self, bank: ReferenceBank, config: TrackingConfig, n: int, threads: int = 1):
        if n < 1:
            raise ValueError(f"a batch needs at least one environment, got n={n}")
        self.bank, self.config, self.n = bank, config, n
        self.sampler = StartSampler(bank, config.sampling, config.physics.control_hz)
        h = load_humanoid()
        self.humanoid = h
        base = copy.deepcopy(h.model)  # never the shared cached model: settings below are per environment
        base.opt.timestep = 1.0 / config.physics.physics_hz
        self.models = [copy.deepcopy(base) for _ in range(n)]
        self.datas = [mujoco.MjData(m) for m in self.models]
        self.substeps = config.physics.substeps
        self.body_ids = h.body_ids
        if not np.array_equal(self.body_ids, np.arange(1, len(self.body_ids) + 1)):
            raise ValueError("the humanoid's canonical bodies must be bodies 1..21 in order")
        self.root_body = int(h.body_ids[0])
        self.actuator_qpos = np.array([base.jnt_qposadr[base.actuator_trnid[a, 0]] for a in range(base.nu)])
        self.actuator_dof = np.array([base.jnt_dofadr[base.actuator_trnid[a, 0]] for a in range(base.nu)])
        ranges = base.actuator_ctrlrange.copy()
        self.ctrl_low, self.ctrl_high = ranges[:, 0], ranges[:, 1]
        self.action_scale = config.action.scales(ranges)
        self.joint_low, self.joint_high = base.jnt_range[1:, 0], base.jnt_range[1:, 1]  # hinges, qpos order
        self.floor = base.geom("floor").id
        self.foot_geoms = np.array([base.geom(f"{s}_foot").id for s in ("left", "right")])
        self.foot_body = np.array([base.geom_bodyid[g] for g in self.foot_geoms])
        self.allowed_ground = np.zeros(base.ngeom, bool)
        self.allowed_ground[self.foot_geoms] = True
        self.is_foot = np.zeros((2, base.ngeom), bool)  # [side, geom]: left and right foot boxes
        self.is_foot[[0, 1], self.foot_geoms] = True
        self.base_mass = base.body_mass.copy()
        self.base_inertia = base.body_inertia.copy()
        self.base_friction = base.geom_friction[self.floor].copy()
        self.mass = self.base_mass[self.body_ids]
        self.rngs = [np.random.default_rng() for _ in range(n)]
        self.threads = max(1, min(threads, n))
        self._pool = ThreadPoolExecutor(self.threads) if self.threads > 1 else None
        self._chunks = [list(range(k, n, self.threads)) for k in range(self.threads)]
        nb = len(self.body_ids) + 1
        self.qpos = np.zeros((n, base.nq))
        self.qvel = np.zeros((n, base.nv))
        self.xpos = np.zeros((n, nb, 3))
        self.xmat = np.zeros((n, nb, 9))
        self.xipos = np.zeros((n, nb, 3))
        self.cvel = np.zeros((n, nb, 6))
        self.centre = np.zeros((n, 3))
        self.foot_pos = np.zeros((n, 2, 3))
        self.foot_contact = np.zeros((n, 2), bool)
        self.bad_contact = np.zeros(n, bool)
        self.clip = np.zeros(n, int)
        self.start_frame = np.zeros(n, int)
        self.frame = np.zeros(n, int)  # frame within the clip
        self.steps = np.zeros(n, int)  # steps since reset
        self.next_push = np.zeros(n, int)
        self.warnings = np.zeros(n, int)
        self.warning_numbers = np.zeros((n, self.datas[0].warning.number.shape[0]), int)
        self.physics_error: list[str | None] = [None] * n
        self._sim: SimState | None = None  # sim_state()'s, until the next gather
        # None, or (n, nu): each actuator's largest |force| over the physics steps of the last control step
        # (evaluation sets it to an array, and the physics then steps one physics step at a time)
        self.peak_force: np.ndarray | None = None

    def set_bank(self, bank: ReferenceBank, frames_dropped: int = 0) -> None:
        """Track ``bank`` from now on, each environment on the same clip index, its frame moved back by
        ``frames_dropped`` (cut from the clips' fronts); the start sampler begins afresh."""
        if len(bank) != len(self.bank):
            raise ValueError(f"the new bank has {len(bank)} clips, the old one {len(self.bank)}: the clip indices must stay")
        frame = self.frame - frames_dropped
        last = bank.last[self.clip] - bank.start[self.clip]
        bad = np.flatnonzero((frame < 0) | (frame > last))
        if len(bad):
            i = int(bad[0])
            raise ValueError(f"environment {i}: frame {int(frame[i])} lies outside its new clip of {int(last[i]) + 1} frames")
        self.bank = bank
        self.sampler = StartSampler(bank, self.config.sampling, self.config.physics.control_hz)
        self.frame = frame
        self.start_frame = np.maximum(self.start_frame - frames_dropped, 0)

    # --- episodes ---
    def reset_env(self, i: int, clip: int | None = None, frame: int | None = None) -> None:
        """Start environment i at (clip, frame), or where the sampler says; draws from ``rngs[i]``."""
        rng, cfg = self.rngs[i], self.config.perturbation
        if clip is None:
            clip, frame = self.sampler.sample(rng)
        else:
            n = len(self.bank)
            if not _is_index(clip) or not 0 <= clip < n:
                raise ValueError(f"options['clip'] = {clip!r}: give a clip index 0 to {n - 1} (the library has {n} clips)")
            last = self.bank.length(clip) - 2
            if not _is_index(frame) or not 0 <= frame <= last:
                raise ValueError(f"options['frame'] = {frame!r}: clip {self.bank.names[clip]!r} starts at frames 0 to {last}")
            clip, frame = int(clip), int(frame)
        m, d = self.models[i], self.datas[i]
        m.geom_friction[self.floor, 0] = self.base_friction[0] * rng.uniform(*cfg.friction)
        scale = rng.uniform(*cfg.mass_scale)
        m.body_mass[:] = self.base_mass * scale
        m.body_inertia[:] = self.base_inertia * scale
        g = int(self.bank.start[clip] + frame)
        mujoco.mj_resetData(m, d)
        qpos = self.bank.qpos[g].copy()
        qpos[7:] = np.clip(
            qpos[7:] + rng.uniform(-cfg.joint_noise, cfg.joint_noise, len(qpos) - 7), self.joint_low, self.joint_high
        )
        d.qpos[:] = qpos
        d.qvel[:] = self.bank.qvel[g] + rng.uniform(-cfg.velocity_noise, cfg.velocity_noise, m.nv)
        d.ctrl[:] = self.bank.qpos[g, self.actuator_qpos]
        mujoco.mj_forward(m, d)
        self.clip[i], self.start_frame[i], self.frame[i], self.steps[i] = clip, frame, frame, 0
        self.next_push[i] = self._push_interval(i)
        self.warnings[i] = int(d.warning.number.sum())
        self.physics_error[i] = None
        self._gather(i)

    def _push_interval(self, i: int) -> int:
        lo, hi = self.config.perturbation.push_interval
        steps = self.rngs[i].uniform(lo, hi) * self.config.physics.control_hz
        return int(round(steps)) if hi > 0 else -1

    def _push(self, i: int) -> None:
        cfg = self.config.perturbation
        rng, d = self.rngs[i], self.datas[i]
        d.qvel[0:3] += rng.uniform(-1.0, 1.0, 3) * cfg.push_linear
        d.qvel[3:6] += rng.uniform(-1.0, 1.0, 3) * cfg.push_angular
        self.next_push[i] = self.steps[i] + self._push_interval(i)

    # --- stepping ---
    def step(self, actions: np.ndarray) -> dict:
        """Apply actions (n, nu) in [-1, 1] for one control period; returns the step's arrays:
        ``reward``, ``reward_terms`` (n, terms), ``body_error``, ``fell``, ``drifted``,
        ``terminated``, ``reference_ended`` and ``physics_error`` (list)."""
        actions = np.asarray(actions, dtype=np.float64)
        if actions.shape != (self.n, len(self.action_scale)):
            raise ValueError(f"actions have shape {actions.shape}, expected {(self.n, len(self.action_scale))}")
        if not np.all(np.isfinite(actions)):
            bad = np.argwhere(~np.isfinite(actions))
            raise ValueError(f"actions contain NaN or inf at (env, actuator) {bad[:5].tolist()}")
        ended = self.frame >= self.bank.last[self.clip] - self.bank.start[self.clip]
        if np.any(ended):
            raise RuntimeError(f"environment(s) {np.flatnonzero(ended).tolist()} reached their reference's end: reset them first")
        g_next = self.bank.start[self.clip] + self.frame + 1
        target = self.bank.qpos[g_next][:, self.actuator_qpos] + self.action_scale * np.clip(actions, -1.0, 1.0)
        if self.config.action.velocity_lead:
            target += self.config.action.velocity_lead * self.bank.qvel[g_next][:, self.actuator_dof]
        target = np.clip(target, self.ctrl_low, self.ctrl_high)
        for i in range(self.n):
            self.datas[i].ctrl[:] = target[i]
            if self.steps[i] == self.next_push[i]:
                self._push(i)
        self.run_physics()
        self.frame += 1
        self.steps += 1
        for i in range(self.n):
            self._gather(i)
        self._check_physics()
        return self._evaluate()

    def run_physics(self) -> None:
        """One control period of every environment, in the thread pool."""
        if self._pool is None:
            self._physics(range(self.n))
        else:
            list(self._pool.map(self._physics, self._chunks))

    def _physics(self, envs) -> None:
        for i in envs:
            m, d = self.models[i], self.datas[i]
            if self.peak_force is None:
                mujoco.mj_step(m, d, nstep=self.substeps)
            else:  # the same steps, one at a time, to see each one's forces
                peak = self.peak_force[i]
                peak[:] = 0.0
                for _ in range(self.substeps):
                    mujoco.mj_step(m, d)
                    np.maximum(peak, np.abs(d.actuator_force), out=peak)
            mujoco.mj_kinematics(m, d)
            mujoco.mj_comPos(m, d)
            mujoco.mj_comVel(m, d)

    def _gather(self, i: int) -> None:
        d = self.datas[i]
        self._sim = None
        self.qpos[i] = d.qpos
        self.qvel[i] = d.qvel
        self.xpos[i] = d.xpos[: self.xpos.shape[1]]
        self.xmat[i] = d.xmat[: self.xmat.shape[1]]
        self.xipos[i] = d.xipos[: self.xipos.shape[1]]
        self.cvel[i] = d.cvel[: self.cvel.shape[1]]
        self.centre[i] = d.subtree_com[self.root_body]
        self.foot_pos[i] = d.geom_xpos[self.foot_geoms]
        self.warning_numbers[i] = d.warning.number
        if d.ncon:
            geom = d.contact.geom
            first, second = geom[:, 0], geom[:, 1]
            on_floor = (first == self.floor) | (second == self.floor)
            other = np.where(first == self.floor, second, first)[on_floor]
            self.bad_contact[i] = not self.allowed_ground[other].all()
            self.foot_contact[i] = self.is_foot[:, other].any(1)
        else:
            self.bad_contact[i] = False
            self.foot_contact[i] = False

    def _check_physics(self) -> None:
        """A MuJoCo warning since the last step, or a non-finite state, marks an environment's physics broken."""
        counts = self.warning_numbers.sum(1)
        for i in np.flatnonzero(counts != self.warnings):
            names = [mujoco.mjtWarning(k).name for k, c in enumerate(self.warning_numbers[i]) if c]
            self.physics_error[i] = f"MuJoCo warning(s) {', '.join(names)}"
        self.warnings[:] = counts
        finite = np.isfinite(self.qpos).all(1) & np.isfinite(self.qvel).all(1)
        for i in np.flatnonzero(~finite):
            if self.physics_error[i] is None:
                self.physics_error[i] = "non-finite state"

    def sim_state(self, rows: np.ndarray | None = None) -> SimState:
        """The simulated state of all environments, or of ``rows``. All environments' is kept until the
        next gather (a step reads it twice, for its reward and its observation); its arrays are read-only."""
        if rows is not None:
            return self._compute_sim_state(np.asarray(rows))
        if self._sim is None:
            self._sim = self._compute_sim_state(slice(None))
            for value in vars(self._sim).values():
                value.flags.writeable = False
        return self._sim

    def _compute_sim_state(self, r) -> SimState:
        b = slice(1, len(self.body_ids) + 1)
        qpos, qvel, cvel, foot_pos = self.qpos[r], self.qvel[r], self.cvel[r], self.foot_pos[r]
        n = len(qpos)
        centre, pos = self.centre[r], self.xpos[r][:, b]
        linear, w, com_vel = origin_velocities(cvel[:, b], pos, self.xipos[r][:, b], centre, self.mass)
        centre = centre[:, None]
        wf, vf = cvel[:, self.foot_body, :3], cvel[:, self.foot_body, 3:]
        foot_vel = vf + _cross(wf.reshape(-1, 3), (foot_pos - centre).reshape(-1, 3)).reshape(n, 2, 3)
        return SimState(
            joint_pos=qpos[:, 7:],
            joint_vel=qvel[:, 6:],
            root_lin_vel=qvel[:, 0:3],
            root_ang_vel=qvel[:, 3:6],
            body_pos=pos,
            body_rot=self.xmat[r][:, b].reshape(n, -1, 3, 3),
            body_vel=linear,
            body_angvel=w,
            com_vel=com_vel,
            foot_vel=foot_vel,
            foot_contact=self.foot_contact[r].copy(),
        )

    def _evaluate(self) -> dict:
        cfg = self.config
        with np.errstate(invalid="ignore", over="ignore"):  # rows of a diverged simulation are replaced below
            sim = self.sim_state()
            ref = self.bank.frame(self.bank.start[self.clip] + self.frame)
            terms = rewards.reward_terms(cfg.reward.terms, sim, ref)
            reward = rewards.total_reward(cfg.reward.terms, terms)
            error = terminations.body_error(sim, ref)
        fell = terminations.fell(self.bad_contact.copy(), cfg.termination.ground_contact)
        drifted = terminations.drifted(error, cfg.termination.distance)
        broken = np.array([e is not None for e in self.physics_error])
        reward[broken], terms[broken], error[broken] = 0.0, 0.0, np.nan
        fell[broken] = drifted[broken] = False
        terminated = fell | drifted | broken
        ended = self.frame >= self.bank.last[self.clip] - self.bank.start[self.clip]
        return {
            "reward": reward,
            "reward_terms": terms,
            "body_error": error,
            "fell": fell,
            "drifted": drifted,
            "terminated": terminated,
            "reference_ended": ended & ~terminated,
            "physics_error": list(self.physics_error),
        }

    def observe(self, rows: np.ndarray | None = None) -> np.ndarray:
        """Observations of all environments, or of ``rows``; zeros where the physics broke."""
        cfg = self.config.observation
        r = slice(None) if rows is None else np.asarray(rows)
        sim = self.sim_state(rows)
        clip, frame = self.clip[r], self.frame[r]
        g = self.bank.start[clip] + frame
        last = self.bank.last[clip]
        refs = []
        for k in cfg.offsets:
            t = np.minimum(g + k, last)
            refs.append((self.bank.body_pos[t], self.bank.body_rot[t], self.bank.body_vel[t]))
        phase = frame / np.maximum(last - self.bank.start[clip], 1) if cfg.phase else None
        with np.errstate(invalid="ignore", over="ignore"):
            obs = observations.observe(cfg, sim, refs, phase)
        broken = np.array([e is not None for e in self.physics_error])[r]
        obs[broken] = 0.0
        return obs

    # --- state (rewinding) ---
    def save_state(self, i: int) -> EnvState:
        physics = np.empty(mujoco.mj_stateSize(self.models[i], PHYSICS_STATE))
        mujoco.mj_getState(self.models[i], self.datas[i], physics, PHYSICS_STATE)
        return EnvState(physics, int(self.clip[i]), int(self.frame[i]), self.datas[i].warning.number.copy())

    def restore_state(self, i: int, state: EnvState) -> None:
        m, d = self.models[i], self.datas[i]
        mujoco.mj_setState(m, d, state.physics, PHYSICS_STATE)
        d.warning.number[:] = state.warnings  # MuJoCo's own counters too, or an old warning reads as new
        mujoco.mj_forward(m, d)
        self.clip[i], self.frame[i] = state.clip, state.frame
        self.warnings[i] = int(state.warnings.sum())
        self.physics_error[i] = None
        self._gather(i)

    def close(self) -> None:
        if self._pool is not None:
            self._pool.shutdown()
            self._pool = None
