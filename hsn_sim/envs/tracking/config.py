"""Every setting of the tracking task in one frozen dataclass tree.

A policy is trained for one :class:`TrackingConfig`: it is saved whole in ``policy.json``
(:meth:`TrackingConfig.to_dict`) and compared on load (:meth:`TrackingConfig.differences`),
so no setting is copied by hand into several places.
"""

from __future__ import annotations

import dataclasses
from dataclasses import dataclass, field

import numpy as np


@dataclass(frozen=True)
class PhysicsConfig:
    control_hz: int = 30  # policy rate; the reference clips' frame rate
    physics_hz: int = 240  # MuJoCo steps per second (8 per action; at 120 a running character's ankles chatter)

    @property
    def substeps(self) -> int:
        return self.physics_hz // self.control_hz

    def __post_init__(self):
        if self.control_hz <= 0 or self.physics_hz % self.control_hz:
            raise ValueError(f"physics_hz ({self.physics_hz}) must be a positive multiple of control_hz ({self.control_hz})")


@dataclass(frozen=True)
class ActionConfig:
    """How far an action moves the PD targets from the reference pose: ``target_j = q_ref,j(t + 1) +
    velocity_lead * dq_ref,j(t + 1) + scale_j * a_j`` with ``scale_j = fraction * range_j`` bounded to
    [low, high] rad. A position servo damps the joint's whole speed (kv dq), so a joint following a
    reference at speed w lags it unless its target leads by about (kv / kp - 1 / control_hz) w: 0.9 rad
    at the 14 rad/s of a running knee. ``velocity_lead`` gives that lead from the reference itself
    (kv / kp = 0.1 s on the packaged humanoid, so 0.067 s at 30 Hz); at 0 the policy must supply it."""

    fraction: float = 0.25  # of each actuator's target range
    low: float = 0.15  # rad
    high: float = 0.6  # rad
    velocity_lead: float = 0.0  # s

    def __post_init__(self):
        if not (self.fraction > 0 and 0 < self.low <= self.high):
            raise ValueError(f"action: need fraction > 0 and 0 < low <= high, got {self}")
        if not 0 <= self.velocity_lead <= 0.2:
            raise ValueError(f"action: velocity_lead is in seconds, 0 to 0.2; got {self.velocity_lead}")

    def scales(self, ctrl_ranges: np.ndarray) -> np.ndarray:
        """(nu,) rad per unit of action for actuators with target ranges ``ctrl_ranges`` (nu, 2)."""
        return np.clip(self.fraction * (ctrl_ranges[:, 1] - ctrl_ranges[:, 0]), self.low, self.high)


@dataclass(frozen=True)
class ObservationConfig:
    future_frames: int = 2  # reference frames t+1 .. t+K
    far_frames: tuple[int, ...] = ()  # further offsets beyond future_frames, e.g. (10, 20)
    phase: bool = False  # frame / clip length, for one-clip training (DeepMimic)

    def __post_init__(self):
        if self.future_frames < 1:
            raise ValueError(f"future_frames must be at least 1, got {self.future_frames}")
        far = tuple(int(k) for k in self.far_frames)
        if any(b <= a for a, b in zip((self.future_frames, *far), far, strict=False)):
            raise ValueError(f"far_frames must increase and lie beyond future_frames={self.future_frames}, got {list(far)}")
        object.__setattr__(self, "far_frames", far)

    @property
    def offsets(self) -> tuple[int, ...]:
        return (*range(1, self.future_frames + 1), *self.far_frames)


@dataclass(frozen=True)
class Term:
    name: str  # a key of hsn_sim.envs.tracking.rewards.REWARDS
    weight: float
    scale: float  # k in exp(-k * error)


DEEPMIMIC_TERMS = (
    Term("pose", 0.5, 2.0),
    Term("velocity", 0.05, 0.1),
    Term("end_effector", 0.15, 40.0),
    Term("root", 0.2, 5.0),
    Term("com", 0.1, 10.0),
)


@dataclass(frozen=True)
class RewardConfig:
    terms: tuple[Term, ...] = (*DEEPMIMIC_TERMS, Term("foot_slip", 0.1, 5.0))

    def __post_init__(self):
        from hsn_sim.envs.tracking.rewards import check_names

        check_names([t.name for t in self.terms])

    @property
    def names(self) -> tuple[str, ...]:
        return tuple(t.name for t in self.terms)


@dataclass(frozen=True)
class TerminationConfig:
    distance: float = 0.5  # m of mean body position error (ProtoMotions' 0.5: room to practise recovering)
    ground_contact: bool = True  # a body other than the feet touching the floor


@dataclass(frozen=True)
class SamplingConfig:
    """Where episodes start: failure-weighted over 1 s bins of every clip, with a uniform floor
    (BeyondMimic's adaptive sampling). ``adaptive=False`` samples bins by clip weight only."""

    adaptive: bool = True
    bin_seconds: float = 1.0
    uniform_share: float = 0.3  # of the start probability spread evenly over all bins
    preceding_weight: float = 0.5  # a failure also raises the bin before it: the cause often comes earlier
    memory_episodes: int = 20_000  # failure statistics decay over about this many episode ends
    # the failure share by failure rate x clip weight, so that a library's weights steer all the starts
    # (False: by failure rate alone, whatever the weight, as BeyondMimic)
    weight_failures: bool = False

    def __post_init__(self):
        if not 0.0 < self.uniform_share <= 1.0:
            raise ValueError(f"uniform_share must be in (0, 1], got {self.uniform_share}")


@dataclass(frozen=True)
class PerturbationConfig:
    """Perturbations so that recovery is practised (mjlab's tracking task). All off: ``NO_PERTURBATIONS``."""

    push_interval: tuple[float, float] = (1.0, 3.0)  # s between pushes; (0, 0) disables them
    push_linear: tuple[float, float, float] = (0.5, 0.5, 0.2)  # m/s, max pelvis velocity change per axis
    push_angular: tuple[float, float, float] = (0.5, 0.5, 0.8)  # rad/s, roll pitch yaw
    joint_noise: float = 0.05  # rad, uniform noise on the hinges of the initial state
    velocity_noise: float = 0.1  # rad/s and m/s, uniform noise on the initial velocities
    friction: tuple[float, float] = (0.5, 1.25)  # floor sliding friction range (the model's is 1.0)
    mass_scale: tuple[float, float] = (0.9, 1.1)  # all bodies' masses and inertias scaled by one factor

    @property
    def pushes(self) -> bool:
        return self.push_interval[1] > 0


NO_PERTURBATIONS = PerturbationConfig(
    push_interval=(0.0, 0.0), joint_noise=0.0, velocity_noise=0.0, friction=(1.0, 1.0), mass_scale=(1.0, 1.0)
)


@dataclass(frozen=True)
class TrackingConfig:
    physics: PhysicsConfig = field(default_factory=PhysicsConfig)
    action: ActionConfig = field(default_factory=ActionConfig)
    observation: ObservationConfig = field(default_factory=ObservationConfig)
    reward: RewardConfig = field(default_factory=RewardConfig)
    termination: TerminationConfig = field(default_factory=TerminationConfig)
    sampling: SamplingConfig = field(default_factory=SamplingConfig)
    perturbation: PerturbationConfig = field(default_factory=PerturbationConfig)
    episode_seconds: float = 10.0

    @property
    def max_episode_steps(self) -> int:
        return int(round(self.episode_seconds * self.physics.control_hz))

    def to_dict(self) -> dict:
        return dataclasses.asdict(self)

    @classmethod
    def from_dict(cls, data: dict) -> TrackingConfig:
        """The inverse of :meth:`to_dict`; unknown keys are refused, naming them."""
        return _build(cls, data, "config")

    def replace(self, **parts) -> TrackingConfig:
        return dataclasses.replace(self, **parts)

    def merged(self, overrides: dict, where: str = "task") -> TrackingConfig:
        """This config with the settings ``overrides`` names changed: a partial :meth:`to_dict`, in which a
        list (the reward terms) replaces the whole list; unknown keys are refused, naming them."""
        return TrackingConfig.from_dict(_merge(self.to_dict(), overrides, where))

    def differences(self, other: TrackingConfig) -> list[str]:
        """``section.key: mine != other's`` for every setting that differs."""
        return _diff(self.to_dict(), other.to_dict(), "")

    def evaluation(self) -> TrackingConfig:
        """The same task as measured: no perturbations, starts at the clips' first frames (the caller's)."""
        return self.replace(perturbation=NO_PERTURBATIONS, sampling=dataclasses.replace(self.sampling, adaptive=False))


def _build(cls, data, where: str):
    if not isinstance(data, dict):
        raise ValueError(f"{where}: expected a mapping, got {data!r}")
    fields = {f.name: f for f in dataclasses.fields(cls)}
    unknown = sorted(set(data) - set(fields))
    if unknown:
        raise ValueError(f"{where}: unknown setting(s) {unknown}; known: {sorted(fields)}")
    kwargs = {}
    for name, value in data.items():
        kind = _field_type(cls, name)
        if kind is Term:
            kwargs[name] = tuple(_build(Term, t, f"{where}.{name}") for t in value)
        else:
            kwargs[name] = _build(kind, value, f"{where}.{name}") if kind else _tupled(value)
    return cls(**kwargs)


def _merge(base: dict, overrides, where: str) -> dict:
    if not isinstance(overrides, dict):
        raise ValueError(f"{where}: expected a mapping of settings, got {overrides!r}")
    unknown = sorted(set(overrides) - set(base))
    if unknown:
        raise ValueError(f"{where}: unknown setting(s) {unknown}; known: {sorted(base)}")
    out = dict(base)
    for key, value in overrides.items():
        out[key] = _merge(base[key], value, f"{where}.{key}") if isinstance(base[key], dict) else value
    return out


def _tupled(value):
    return tuple(_tupled(v) for v in value) if isinstance(value, list) else value


_NESTED = {
    TrackingConfig: {
        "physics": PhysicsConfig,
        "action": ActionConfig,
        "observation": ObservationConfig,
        "reward": RewardConfig,
        "termination": TerminationConfig,
        "sampling": SamplingConfig,
        "perturbation": PerturbationConfig,
    },
    RewardConfig: {"terms": Term},
}


def _field_type(cls, name: str):
    return _NESTED.get(cls, {}).get(name)


def _diff(a, b, where: str) -> list[str]:
    if isinstance(a, dict) and isinstance(b, dict):
        out = []
        for key in sorted(set(a) | set(b)):
            out += _diff(a.get(key), b.get(key), f"{where}.{key}" if where else key)
        return out
    return [] if _tupled(a) == _tupled(b) else [f"{where}: {a!r} != {b!r}"]


DEFAULT_CONFIG = TrackingConfig()
