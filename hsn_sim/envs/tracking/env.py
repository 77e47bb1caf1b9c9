"""``hsn_sim/Track-v1``: the tracking task as a gymnasium environment (one humanoid)."""

from __future__ import annotations

import warnings
from dataclasses import replace

import gymnasium as gym
import numpy as np

from hsn_sim.envs.library import Clip, MotionLibrary
from hsn_sim.envs.tracking.batch import TrackingBatch
from hsn_sim.envs.tracking.config import DEFAULT_CONFIG, TrackingConfig
from hsn_sim.envs.tracking.motions import ReferenceBank
from hsn_sim.envs.tracking.state import EnvState
from hsn_sim.envs.tracking.vec_env import spaces


class TrackingEnv(gym.Env):
    """DeepMimic-style motion tracking with the hsn_sim humanoid (``assets/humanoid.xml``) in MuJoCo.

    The policy acts at 30 Hz; the physics runs at 240 Hz (8 steps per action, the implicitfast
    integrator). Every actuator is a PD position servo whose target is an offset around the
    reference pose, so that a zero action means "follow the reference"::

        target_j = q_ref,j(t + 1) + lead * dq_ref,j(t + 1) + scale_j * a_j,   a in [-1, 1]^35

    with ``scale_j = range_j / 4`` in [0.15, 0.6] rad and ``lead = 0`` s by default
    (:class:`~hsn_sim.envs.tracking.config.ActionConfig`: a lead of kv / kp - 1 / 30 = 0.067 s spares the
    policy the lead the servos' damping needs).

    **Action space**: ``Box(-1, 1, (35,), float32)``, one entry per hinge actuator in the model's
    actuator order (``model.actuator(a).name``); values outside [-1, 1] are clipped, NaN, inf or a
    wrong shape are refused with an error.

    **Observation space**: ``Box(-inf, inf, (313 + 315 * (K + F) [+ 1],), float32)`` in the character's
    heading frame (pelvis yaw removed, origin at the pelvis). K = ``future_frames`` reference frames
    t+1 .. t+K, then one per offset of ``far_frames`` (F of them); past the clip's end, its last frame.

    ==========  ===========================  ==============================================================
    index       part                          content
    ==========  ===========================  ==============================================================
    0           root height                   pelvis z (m)
    1-60        body positions                the 20 non-root bodies relative to the pelvis (m)
    61-186      body orientations             21 rotation matrices, first two columns (row-major 3x2)
    187-249     body linear velocities        (m/s)
    250-312     body angular velocities       (rad/s)
    +315 each   per reference frame           reference body positions relative to the pelvis (63),
                                              reference minus simulated body positions (63),
                                              reference orientations (126), reference minus simulated
                                              body velocities (63)
    last        phase (``phase=True``)        frame / clip length, for one-clip training
    ==========  ===========================  ==============================================================

    **Reward**: ``sum_k weight_k * exp(-scale_k * error_k)``, each term in ``info["reward_terms"]``
    (registry: :mod:`hsn_sim.envs.tracking.rewards`; defaults of :class:`RewardConfig`):

    ============  ======  =====  ===========================================================
    term          weight  scale  error
    ============  ======  =====  ===========================================================
    pose          0.5     2      sum over hinges of (q_ref - q)^2 (rad^2)
    velocity      0.05    0.1    sum over hinges of (dq_ref - dq)^2 ((rad/s)^2)
    end_effector  0.15    40     sum over wrists and ankles of |p_ref - p|^2 (m^2)
    root          0.2     5      pelvis |p_ref - p|^2 + 0.1 angle^2 + 0.01 |v_ref - v|^2 + 0.001 |w_ref - w|^2
    com           0.1     10     |v_com,ref - v_com|^2 ((m/s)^2)
    foot_slip     0.1     5      sum over feet touching the floor of their horizontal speed^2 ((m/s)^2)
    ============  ======  =====  ===========================================================

    **Starting state**: a reference frame (reference state initialisation) at a bin of 1 s of a clip,
    30 % of the starts by the clips' weights and 70 % by the bins' failure rates (``weight_failures``: by
    failure rate x weight; a clip of weight 0 never starts;
    :class:`~hsn_sim.envs.tracking.motions.StartSampler`), or
    ``reset(options={"clip": k, "frame": f})``; hinges get uniform noise of +-0.05 rad and velocities
    +-0.1, the floor's friction is drawn from [0.5, 1.25] and every body's mass and inertia are
    scaled by one factor from [0.9, 1.1]. Pushes: every 1-3 s the pelvis velocity changes by up to
    (0.5, 0.5, 0.2) m/s and (0.5, 0.5, 0.8) rad/s. All of it is :class:`PerturbationConfig`;
    ``config.evaluation()`` turns it off.

    **Episode end**: ``terminated`` when a body other than the feet touches the floor, the mean body
    position error exceeds 0.5 m, or the physics diverges (``info["physics_error"]``, reward 0, a
    zero observation). ``truncated`` when the reference ends or after 10 s (the registration's
    ``max_episode_steps``, gymnasium's ``TimeLimit``). A step after either is refused (at the
    reference's end) or warned about once.

    **Arguments**

    ============  ==========================================================================
    motions       a :class:`MotionLibrary`, the path of a saved one, or None: the packaged
                  DeepMimic walk and run of the ``pybullet`` package and a standing clip
    config        :class:`~hsn_sim.envs.tracking.config.TrackingConfig`, every setting (physics
                  rate, action scales, observation, reward terms, terminations, sampling,
                  perturbations)
    render_mode   None, "rgb_array" or "human" (a display is needed)
    ============  ==========================================================================

    **info** (each step): ``reward_terms`` (name -> value), ``body_error`` (m), ``fell``, ``drifted``,
    ``clip`` (name), ``frame``, ``reference_ended``; ``physics_error`` when the physics diverged.
    ``reset`` returns ``clip`` and ``frame``.

    **Version history**: v1, a batched core (one source for this env and
    :class:`~hsn_sim.envs.tracking.vec_env.BatchedTrackingEnv`), a 0.5 m termination, time-bin
    failure sampling, perturbations, the foot-slip term, settings in ``TrackingConfig``; its default
    physics rate is 240 Hz since December 2026 (120 Hz before: there a running character's ankles and
    spine chatter, ``scripts/physics_rate.py --policy``); a policy keeps the rate it was saved with
    (``policy.json``). v0 (:mod:`hsn_sim.envs.track`): 240 Hz, 0.3 m,
    clip-level sampling.
    """

    metadata = {"render_modes": ["human", "rgb_array"], "render_fps": 30}
    steps_after_termination = False  # True: a caller that keeps a fallen character going says so (no warning)

    def __init__(
        self,
        motions: MotionLibrary | str | None = None,
        config: TrackingConfig = DEFAULT_CONFIG,
        render_mode: str | None = None,
    ):
        super().__init__()
        if motions is None:
            from hsn_sim.envs.tracking.references import packaged_library

            motions = packaged_library()
        elif isinstance(motions, str):
            motions = MotionLibrary.load(motions)
        if not isinstance(motions, MotionLibrary):
            raise TypeError(f"motions must be a MotionLibrary, the path of a saved one or None, got {type(motions).__name__}")
        if not isinstance(config, TrackingConfig):
            raise TypeError(f"config must be a TrackingConfig, got {type(config).__name__}")
        if render_mode not in (None, *self.metadata["render_modes"]):
            raise ValueError(f"render_mode {render_mode!r}; choose one of {self.metadata['render_modes']}")
        self.library, self.config, self.render_mode = motions, config, render_mode
        self.batch = TrackingBatch(ReferenceBank(motions, config.physics.control_hz), config, 1)
        self.observation_space, self.action_space = spaces(config, len(self.batch.action_scale))
        self._done: str | None = "reset() has not been called"
        self._warned = False
        self._display = None

    @property
    def data(self):
        return self.batch.datas[0]

    @property
    def model(self):
        return self.batch.models[0]

    def reset(self, *, seed: int | None = None, options: dict | None = None):
        super().reset(seed=seed)
        self.batch.rngs[0] = self.np_random
        options = options or {}
        if "clip" in options:
            self.batch.reset_env(0, options["clip"], options.get("frame", 0))
        else:
            self.batch.reset_env(0)
        self._done, self._warned = None, False
        b = self.batch
        return b.observe()[0], {"clip": b.bank.names[b.clip[0]], "frame": int(b.frame[0])}

    def step(self, action):
        action = np.asarray(action, dtype=np.float64)
        if action.shape != self.action_space.shape:
            raise ValueError(f"action has shape {action.shape}, expected {self.action_space.shape}")
        if self._done == "the reference ended":
            raise RuntimeError("step() after the reference ended: call reset()")
        if self._done is not None and not self._warned and not self.steps_after_termination:
            warnings.warn(f"step() after the episode ended ({self._done}); call reset()", stacklevel=2)
            self._warned = True
        out = self.batch.step(action[None])
        b = self.batch
        terminated, truncated = bool(out["terminated"][0]), bool(out["reference_ended"][0])
        info = {
            "reward_terms": dict(zip(self.config.reward.names, out["reward_terms"][0].tolist(), strict=True)),
            "body_error": float(out["body_error"][0]),
            "fell": bool(out["fell"][0]),
            "drifted": bool(out["drifted"][0]),
            "clip": b.bank.names[b.clip[0]],
            "frame": int(b.frame[0]),
            "reference_ended": truncated,
        }
        if out["physics_error"][0] is not None:
            info["physics_error"] = out["physics_error"][0]
        if terminated or truncated:
            self._done = "terminated" if terminated else "the reference ended"
            b.sampler.record([(int(b.clip[0]), int(b.start_frame[0]), int(b.frame[0]), terminated)])
        if self.render_mode == "human":
            self.render()
        return b.observe()[0], float(out["reward"][0]), terminated, truncated, info

    @property
    def frame(self) -> int:
        """The reference frame tracked (of the episode's clip)."""
        return int(self.batch.frame[0])

    def set_reference(self, clip: Clip, dropped: int = 0) -> None:
        """Track ``clip`` from now on in place of the episode's one: a reference that changes while it is
        tracked (the controller's grows ahead, is cut for new goals, drops old frames and is moved towards
        the character). ``dropped``: frames cut from its front since the last call (the frame tracked moves
        back by as many). The environment reads the clip's arrays from then on, without a copy."""
        if len(self.batch.bank) != 1:
            raise ValueError(f"set_reference replaces a one-clip library; this one has {len(self.batch.bank)} clips")
        if not 0 <= dropped <= self.frame:
            raise ValueError(f"dropped {dropped} frames: give 0 to the frame tracked ({self.frame})")
        self.batch.set_bank(ReferenceBank.of_clip(clip, self.config.physics.control_hz), dropped)

    def save_state(self) -> EnvState:
        """Everything the next step depends on besides the reference (the controller rewinds with it)."""
        return replace(self.batch.save_state(0), ended=self._done)

    def restore_state(self, state: EnvState) -> None:
        """Back to a saved state, MuJoCo's warning counters included (else every later step would report the
        warning of the step undone again)."""
        self.batch.restore_state(0, state)
        self._done, self._warned = state.ended, False

    def render(self):
        if self.render_mode is None:
            return None
        b = self.batch
        ghost = b.bank.body_pos[b.bank.start[b.clip[0]] + b.frame[0]]
        if self._display is None:
            from hsn_sim.viz.render import EnvDisplay

            self._display = EnvDisplay(self.render_mode)
        return self._display.show(self.model, self.data, ghost, b.humanoid.skeleton.parents)

    def close(self):
        if self._display is not None:
            self._display.close()
            self._display = None
        self.batch.close()
