"""Foot locking for generated transitions: planted feet stay where they were planted.

The interpolator predicts poses well but lets planted feet slide (it averages the footfalls of many
training clips). Within the frames a caller marks as editable (the transitions' inner frames), for
each foot:

1. contact intervals are the frames whose lowest sole point is below ``CONTACT_HEIGHT`` (the
   threshold of the skating metric, :mod:`hsn_sim.metrics`) and whose ankle moves slower than
   ``PLANTED_SPEED`` (a foot gliding low through a whole step is swinging: holding it would only
   move the slide to its release);
2. during an interval the ankle's ground position is held where the foot was planted (the frame
   before the interval when the foot was already planted there), its height kept;
   the hold is eased out over the last ``BLEND`` editable frames of an interval that reaches a
   fixed frame, and eased into the free trajectory over ``BLEND`` frames after the foot lifts;
   a hold ends early where the leg, even straight, would miss the held ankle by more than 6 cm;
3. the leg is solved by two-bone IK (hip fixed, knee in the plane of the original hip, knee and
   ankle), and the toe keeps its direction from the ankle, so bone lengths stay exact.
"""

from __future__ import annotations

import numpy as np

from hsn_sim.metrics import CONTACT_HEIGHT
from hsn_sim.motion import FPS, facing_directions, sole_points
from hsn_sim.skeleton import canonical

BLEND = 5  # frames
PLANTED_SPEED = 1.0  # m/s: a low foot moving faster than this is swinging, not slipping

_SK = canonical()
LEGS = {side: tuple(_SK.index(f"{side}_{j}") for j in ("hip", "knee", "ankle", "toe")) for side in ("left", "right")}


def _intervals(mask: np.ndarray) -> list[tuple[int, int]]:
    """[start, stop) runs of True."""
    edges = np.diff(np.concatenate([[0], mask.astype(int), [0]]))
    return list(zip(np.flatnonzero(edges == 1), np.flatnonzero(edges == -1), strict=True))


def _two_bone(
    hip: np.ndarray, knee: np.ndarray, target: np.ndarray, l1: float, l2: float, forward: np.ndarray
) -> tuple[np.ndarray, np.ndarray]:
    """Knee and ankle positions (n, 3) that put each ankle as near ``target`` (n, 3) as the leg reaches, the
    knee bending towards where it was (or forwards, when the leg was nearly straight and that is ill-defined)."""
    axis = target - hip
    norm = np.linalg.norm(axis, axis=1, keepdims=True)
    d = np.clip(norm, 1e-6, l1 + l2 - 1e-6)
    axis = axis / np.maximum(norm, 1e-9)
    a = (l1**2 - l2**2 + d**2) / (2 * d)
    h = np.sqrt(np.maximum(l1**2 - a**2, 0.0))
    normal_part = lambda v: v - np.sum(v * axis, axis=1, keepdims=True) * axis  # noqa: E731
    pole = normal_part(knee - hip)
    straight = np.linalg.norm(pole, axis=1) < 0.03  # m: a straight leg does not say where its knee points
    pole[straight] = normal_part(forward)[straight]
    pole = pole / np.maximum(np.linalg.norm(pole, axis=1, keepdims=True), 1e-9)
    return hip + a * axis + h * pole, hip + d * axis


def lock_feet(positions: np.ndarray, editable: np.ndarray) -> np.ndarray:
    """Positions (T, 21, 3) with the planted feet of the ``editable`` frames (T,) held in place."""
    out = positions.copy()
    lengths = _SK.bone_lengths
    soles = sole_points(positions)  # (T, 4, 3): left heel, left ball, right heel, right ball
    forward = np.concatenate([facing_directions(positions), np.zeros((len(positions), 1))], axis=1)
    for k, (hip, knee, ankle, toe) in enumerate(LEGS.values()):  # left, then right: the order of sole_points
        speed = np.zeros(len(positions))
        speed[1:] = np.linalg.norm(np.diff(positions[:, ankle, :2], axis=0), axis=1) * FPS
        planted = (soles[:, 2 * k : 2 * k + 2, 2].min(axis=1) < CONTACT_HEIGHT) & (speed < PLANTED_SPEED)
        target = positions[:, ankle].copy()
        weight = np.zeros(len(positions))  # 1: held, 0: free
        reach = lengths[knee] + lengths[ankle] + 0.06  # m: a held foot may lift by up to 6 cm
        for a, b in _intervals(planted & editable):
            anchor = positions[a - 1 if a > 0 and planted[a - 1] else a, ankle, :2]  # where the foot was planted
            held = np.append(positions[a:b, ankle, :2] * 0 + anchor, positions[a:b, ankle, 2:], axis=1)
            stretched = np.flatnonzero(np.linalg.norm(held - positions[a:b, hip], axis=1) > reach)
            if len(stretched):  # the body has moved on: the foot lifts where the leg would over-stretch
                b = a + int(stretched[0])
                if b == a:
                    continue
            target[a:b, :2] = anchor
            weight[a:b] = 1.0
            if b < len(positions) and not editable[b]:  # a fixed frame follows: ease out inside the interval
                ease = np.linspace(1.0, 0.0, min(BLEND, b - a) + 1)[1:]
                weight[b - len(ease) : b] = ease
            else:  # ease into the free trajectory after the foot lifts
                for j, w in enumerate(np.linspace(1.0, 0.0, BLEND + 2)[1:-1]):
                    t = b + j
                    if t >= len(positions) or not editable[t] or weight[t] > 0:
                        break
                    target[t, :2] = anchor
                    weight[t] = w
        t = np.flatnonzero(weight > 0)
        w = weight[t, None]
        goal = w * target[t] + (1 - w) * positions[t, ankle]
        new_knee, new_ankle = _two_bone(out[t, hip], positions[t, knee], goal, lengths[knee], lengths[ankle], forward[t])
        foot = positions[t, toe] - positions[t, ankle]
        out[t, knee], out[t, ankle], out[t, toe] = new_knee, new_ankle, new_ankle + foot
    return out
