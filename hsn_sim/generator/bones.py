"""Bone directions and the paper's (gamma, lambda) parameterisation between two of them.

For a bone (child j, parent p) the unit direction is v = (x_j - x_p) / |x_j - x_p| (the paper
writes the squared norm: a typo, the result would not be a unit vector). Between the directions
v_1 at the first frame of a transition and v_N at its last, with Omega = arccos(v_1 . v_N):

    u(gamma)          = sin((1 - gamma) Omega) / sin Omega * v_1 + sin(gamma Omega) / sin Omega * v_N
    v(gamma, lambda)  = sin((1 - lambda) L) / sin L * u + sin(lambda L) / sin L * v_3,   L = pi / 2
    v_3               = (v_1 x v_N) / sin Omega

so (0, 0) gives v_1, (1, 0) gives v_N, gamma moves along the great circle through both and lambda
towards its pole v_3. Written in the orthonormal frame e_1 = v_1, e_2 = the unit part of v_N
orthogonal to v_1, e_3 = e_1 x e_2 (= v_3), the same map is

    u = cos(gamma Omega) e_1 + sin(gamma Omega) e_2,   v = cos(lambda pi/2) u + sin(lambda pi/2) e_3,

which stays finite in the degenerate cases: for v_1 parallel or anti-parallel to v_N the plane is
undetermined and e_2 is a fixed perpendicular of v_1 (the one closest to the world's Z, or X for
vertical bones). Below ``MIN_OMEGA`` the in-plane angle is gamma * MIN_OMEGA instead of
gamma * Omega, so that the parameters keep their reach when the two ends agree; the transition's
own end frames are the given states, so nothing is lost at the ends.

Positions come back by forward kinematics with the canonical bone lengths: bone lengths are exact
in every frame by construction.
"""

from __future__ import annotations

import math

import torch

from hsn_sim.skeleton import canonical

MIN_OMEGA = 0.05  # rad
_SK = canonical()
PARENTS = tuple(int(p) for p in _SK.parents)
BONES = tuple(range(1, _SK.num_joints))  # bone j joins joint j to its parent
NUM_BONES = len(BONES)


def bone_lengths(dtype=torch.float32) -> torch.Tensor:
    return torch.as_tensor(_SK.bone_lengths[1:], dtype=dtype)


def directions(positions: torch.Tensor) -> torch.Tensor:
    """(..., 21, 3) positions -> (..., 20, 3) unit bone directions."""
    child = positions[..., 1:, :]
    parent = positions[..., list(PARENTS[1:]), :]
    d = child - parent
    return d / d.norm(dim=-1, keepdim=True).clamp_min(1e-9)


def forward_kinematics(root: torch.Tensor, dirs: torch.Tensor) -> torch.Tensor:
    """Root positions (..., 3) and unit bone directions (..., 20, 3) -> (..., 21, 3) joint positions."""
    lengths = bone_lengths(dirs.dtype).to(dirs.device)
    joints = [root]
    for j in BONES:
        joints.append(joints[PARENTS[j]] + lengths[j - 1] * dirs[..., j - 1, :])
    return torch.stack(joints, -2)


def plane_frame(v1: torch.Tensor, vn: torch.Tensor) -> tuple[torch.Tensor, torch.Tensor, torch.Tensor, torch.Tensor]:
    """(e_1, e_2, e_3, Omega) of unit vectors (..., 3), finite for parallel and anti-parallel pairs."""
    dot = (v1 * vn).sum(-1).clamp(-1.0, 1.0)
    omega = torch.arccos(dot)
    ortho = vn - dot[..., None] * v1
    norm = ortho.norm(dim=-1, keepdim=True)
    # fixed perpendicular for degenerate pairs: Z (or X for near-vertical bones) without its v1 part
    z = torch.zeros_like(v1)
    z[..., 2] = 1.0
    x = torch.zeros_like(v1)
    x[..., 0] = 1.0
    ref = torch.where((v1[..., 2:].abs() > 0.9), x, z)
    fallback = ref - (ref * v1).sum(-1, keepdim=True) * v1
    fallback = fallback / fallback.norm(dim=-1, keepdim=True)
    degenerate = norm < 1e-6
    e2 = torch.where(degenerate, fallback, ortho / norm.clamp_min(1e-6))
    e3 = torch.linalg.cross(v1, e2)
    return v1, e2, e3, omega


def from_params(v1: torch.Tensor, vn: torch.Tensor, gamma: torch.Tensor, lam: torch.Tensor) -> torch.Tensor:
    """Directions v(gamma, lambda): v1, vn (..., B, 3) broadcast against gamma, lambda (..., T, B) -> (..., T, B, 3)."""
    e1, e2, e3, omega = plane_frame(v1, vn)
    omega = omega.clamp_min(MIN_OMEGA)
    e1, e2, e3, omega = e1.unsqueeze(-3), e2.unsqueeze(-3), e3.unsqueeze(-3), omega.unsqueeze(-2)
    angle = (gamma * omega)[..., None]
    u = torch.cos(angle) * e1 + torch.sin(angle) * e2
    elevation = (lam * (math.pi / 2))[..., None]
    return torch.cos(elevation) * u + torch.sin(elevation) * e3


def to_params(v1: torch.Tensor, vn: torch.Tensor, v: torch.Tensor) -> tuple[torch.Tensor, torch.Tensor]:
    """Inverse of :func:`from_params` (gamma in (-pi, pi] / Omega, lambda in [-1, 1]) for directions v (..., T, B, 3)."""
    e1, e2, e3, omega = plane_frame(v1, vn)
    omega = omega.clamp_min(MIN_OMEGA)
    e1, e2, e3, omega = e1.unsqueeze(-3), e2.unsqueeze(-3), e3.unsqueeze(-3), omega.unsqueeze(-2)
    lam = torch.arcsin((v * e3).sum(-1).clamp(-1.0, 1.0)) / (math.pi / 2)
    gamma = torch.atan2((v * e2).sum(-1), (v * e1).sum(-1)) / omega
    return gamma, lam


def slerp_directions(v1: torch.Tensor, vn: torch.Tensor, steps: int) -> torch.Tensor:
    """Per-bone spherical interpolation from v1 to vn over ``steps`` frames (both ends included): lambda = 0,
    gamma = t / (steps - 1). (..., B, 3) -> (..., steps, B, 3)."""
    t = torch.linspace(0.0, 1.0, steps, dtype=v1.dtype)
    _, _, _, omega = plane_frame(v1, vn)
    scale = omega / omega.clamp_min(MIN_OMEGA)  # so that gamma = 1 reaches vn below MIN_OMEGA too
    gamma = t[:, None] * scale.unsqueeze(-2)
    return from_params(v1, vn, gamma, torch.zeros_like(gamma))
