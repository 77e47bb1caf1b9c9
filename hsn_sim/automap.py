"""Joint maps found from a skeleton's joint names and its topology, for conventionally named skeletons.

Names are read the way the common conventions write them: CMU's BVH and ASF namings, MotionBuilder /
HumanIK and Mixamo (``mixamorig:LeftUpLeg``), 3ds Max Biped (``Bip01 L Thigh``), SMPL (``L_Hip``),
Blender / Rigify and Rokoko (``thigh.L``, ``upper_arm.L``), Unreal (``thigh_l``, ``calf_l``), with the
side as ``Left``/``Right``, ``L``/``R``, ``l``/``r`` before or after the name. A name gives a joint its
candidate roles (``LeftUpLeg``: hip; ``LeftLeg``: knee); the tree then decides:

- each limb is a chain from the root: hip above knee above ankle above toe, clavicle above shoulder
  above elbow above wrist. The knee and the elbow anchor it (one candidate per side, or the map is
  ambiguous); the hip and the shoulder are their nearest candidate ancestors, the clavicle the nearest
  above the shoulder, the ankle and the wrist their nearest candidate descendants, the toe the nearest
  below the ankle (or the ankle's End Site). So ``LHipJoint -> LeftUpLeg -> LeftLeg`` maps the hip to
  LeftUpLeg, ``LeftShoulder -> LeftArm`` is clavicle then shoulder, ``L_Collar -> L_Shoulder`` is too,
  and twist bones (``LeftUpLegRoll``), fingers and extra spine joints are passed over;
- the pelvis is the joint named hips/pelvis above both hips (else their common ancestor), the chest the
  common ancestor of the shoulders, the head the joint named head below it; spine and neck are the
  middle joints between pelvis and chest and between chest and head (or the midpoint, without one).

A skeleton that leaves a role unfilled or ambiguous is refused with each problem listed.
"""

from __future__ import annotations

import re

from hsn_sim.io.source import MotionFileError, SourceMotion
from hsn_sim.retarget import JointMap

# Role -> the names that can play it, with side, separators, digits and case removed.
LIMB_NAMES = {
    "hip": {"upleg", "upperleg", "thigh", "hip", "hipjoint", "femur", "legupper"},
    "knee": {"leg", "lowerleg", "knee", "shin", "calf", "tibia", "loleg", "leglower"},
    "ankle": {"foot", "ankle"},
    "toe": {"toe", "toes", "toebase", "ball", "foot", "footend", "toeend", "toebaseend"},
    "clavicle": {"clavicle", "collar", "shoulder"},
    "shoulder": {"arm", "upperarm", "uparm", "shldr", "shoulder", "humerus", "armupper"},
    "elbow": {"forearm", "lowerarm", "loarm", "elbow", "radius", "armlower"},
    "wrist": {"hand", "wrist"},
}
ALL_LIMB_NAMES = set().union(*LIMB_NAMES.values())
PELVIS_NAMES = {"hips", "hip", "pelvis", "root"}
HEAD_NAMES = {"head"}
TWIST = re.compile(r"twist|roll|bend|helper|nub|_end$", re.IGNORECASE)  # passed over in chains (End Sites only as toes)
NAMESPACE = re.compile(r"^(.*[:|])|^(bip0*1|bip|character\d*|mixamorig\d*|def|drv)[ _\-.]", re.IGNORECASE)
SIDE = (  # where conventions write the side; the first that matches
    re.compile(r"^(left|right)", re.IGNORECASE),  # LeftUpLeg, left_hip
    re.compile(r"(?<=[a-z0-9_ .\-])(left|right)$", re.IGNORECASE),  # hand_left
    re.compile(r"^([LRlr])(?=[A-Z_ .\-])"),  # LHipJoint, lThigh, L_Hip, L Thigh
    re.compile(r"(?<=[a-z0-9])[_ .\-]?([LR])$|[_ .\-]([lr])$"),  # thigh.L, thigh_l, UpperLeg_L
)
CANONICAL_SIDES = ("left", "right")


def parse_name(name: str) -> tuple[str | None, str]:
    """``(side, stem)`` of a joint name: side 'left', 'right' or None; stem lowercase without side,
    namespace, separators or digits ('mixamorig:LeftUpLeg' -> ('left', 'upleg'))."""
    base = name
    while True:
        stripped = NAMESPACE.sub("", base, count=1)
        if stripped == base or not stripped:
            break
        base = stripped
    side = None
    for pattern in SIDE:
        m = pattern.search(base)
        if m:
            letter = next(g for g in m.groups() if g)
            side = "left" if letter[0].lower() == "l" else "right"
            base = base[: m.start()] + base[m.end() :]
            break
    if side is None:  # a side in the middle: 'Bip01 L Thigh' after a namespace that did not strip, 'Hand_L_Twist'
        m = re.search(r"(?<=[ _.\-])([LR])(?=[ _.\-])", base)
        if m:
            side = "left" if m.group(1) == "L" else "right"
            base = base[: m.start()] + base[m.end() :]
    stem = re.sub(r"[^a-z]", "", base.lower())
    if side is None and stem[:1] in ("l", "r") and stem[1:] in ALL_LIMB_NAMES:  # CMU ASF: lfemur, rhumerus
        side, stem = ("left" if stem[0] == "l" else "right"), stem[1:]
    return side, stem


def _ancestors(parents, j: int) -> list[int]:
    out = []
    while parents[j] >= 0:
        j = int(parents[j])
        out.append(j)
    return out  # nearest first


def _descendants(parents, j: int) -> list[int]:
    """Below ``j``, nearest first (breadth first)."""
    children: dict[int, list[int]] = {}
    for k, p in enumerate(parents):
        children.setdefault(int(p), []).append(k)
    out, frontier = [], [j]
    while frontier:
        frontier = [c for f in frontier for c in children.get(f, [])]
        out.extend(frontier)
    return out


def _middle(chain: list[int]) -> int | None:
    return chain[len(chain) // 2] if chain else None


def auto_joint_map(source: SourceMotion) -> tuple[JointMap, list[tuple[str, str]]]:
    """A joint map for a conventionally named skeleton, with the table of what was chosen
    (canonical joint, source point); a :class:`MotionFileError` listing what is missing or ambiguous otherwise."""
    names, parents = source.names, source.parents
    parsed = [parse_name(n) for n in names]
    end_site = [n.endswith("_end") for n in names]
    problems: list[str] = []

    def candidates(role: str, side: str) -> list[int]:
        return [
            j
            for j, (s, stem) in enumerate(parsed)
            if s == side and stem in LIMB_NAMES[role] and not end_site[j] and not TWIST.search(names[j])
        ]

    def one(role: str, side: str) -> int | None:
        found = candidates(role, side)
        if len(found) == 1:
            return found[0]
        if not found:
            problems.append(f"no {side} {role}: no joint named like {' / '.join(sorted(LIMB_NAMES[role]))}")
        else:
            problems.append(f"{side} {role} is ambiguous: {', '.join(names[j] for j in found)}")
        return None

    def nearest(role: str, side: str, among: list[int], below_name: str, relation: str) -> int | None:
        allowed = set(candidates(role, side))
        for j in among:
            if j in allowed:
                return j
        problems.append(f"no {side} {role} {relation} {below_name} (joints named like {' / '.join(sorted(LIMB_NAMES[role]))})")
        return None

    chosen: dict[str, object] = {}
    for side in CANONICAL_SIDES:
        knee, elbow = one("knee", side), one("elbow", side)
        if knee is not None:
            hip = nearest("hip", side, _ancestors(parents, knee), names[knee], "above")
            ankle = nearest("ankle", side, _descendants(parents, knee), names[knee], "below")
            if ankle is not None:
                below = _descendants(parents, ankle)
                toes = [j for j in below if j in set(candidates("toe", side))]
                ends = [j for j in below if end_site[j] and parents[j] == ankle]
                toe = toes[0] if toes else ends[0] if ends else None
                if toe is None:
                    problems.append(f"no {side} toe below {names[ankle]} (neither a toe joint nor an End Site)")
                chosen[f"{side}_ankle"], chosen[f"{side}_toe"] = ankle, toe
            chosen[f"{side}_hip"], chosen[f"{side}_knee"] = hip, knee
        if elbow is not None:
            shoulder = nearest("shoulder", side, _ancestors(parents, elbow), names[elbow], "above")
            wrist = nearest("wrist", side, _descendants(parents, elbow), names[elbow], "below")
            clavicle = None
            if shoulder is not None:
                clavicle = nearest("clavicle", side, _ancestors(parents, shoulder), names[shoulder], "above")
            chosen.update({f"{side}_clavicle": clavicle, f"{side}_shoulder": shoulder, f"{side}_elbow": elbow})
            chosen[f"{side}_wrist"] = wrist
    if problems:
        _refuse(source, problems)

    lh, rh, ls, rs = (chosen[k] for k in ("left_hip", "right_hip", "left_shoulder", "right_shoulder"))
    above_hips = [j for j in _ancestors(parents, lh) if j in set(_ancestors(parents, rh))]  # nearest first
    pelvis = next((j for j in above_hips if parsed[j][0] is None and parsed[j][1] in PELVIS_NAMES), None)
    pelvis = pelvis if pelvis is not None else (above_hips[0] if above_hips else None)
    above_shoulders = [j for j in _ancestors(parents, ls) if j in set(_ancestors(parents, rs))]
    chest = above_shoulders[0] if above_shoulders else None
    if pelvis is None or chest is None:
        _refuse(source, ["the legs and the arms do not meet in one tree (no common ancestor of the hips or of the shoulders)"])
    heads = [j for j in _descendants(parents, chest) if parsed[j][0] is None and parsed[j][1] in HEAD_NAMES]
    if not heads:
        _refuse(source, [f"no head: no joint named head below {names[chest]}"])
    head = heads[0]
    spine_chain = list(reversed(_between(parents, pelvis, chest)))
    neck_chain = list(reversed(_between(parents, chest, head)))
    chosen["pelvis"], chosen["chest"], chosen["head"] = pelvis, chest, head
    joints = {k: names[v] for k, v in chosen.items()}
    spine, neck = _middle(spine_chain), _middle(neck_chain)
    joints["spine"] = names[spine] if spine is not None else {"lerp": [names[pelvis], names[chest], 0.5]}
    joints["neck"] = names[neck] if neck is not None else {"lerp": [names[chest], names[head], 0.5]}
    order = ["pelvis", "spine", "chest", "neck", "head"] + [
        f"{s}_{r}" for s in CANONICAL_SIDES for r in ("clavicle", "shoulder", "elbow", "wrist", "hip", "knee", "ankle", "toe")
    ]
    table = [
        (k, joints[k] if isinstance(joints[k], str) else f"{joints[k]['lerp'][2]:g} of {' -> '.join(joints[k]['lerp'][:2])}")
        for k in order
    ]
    return JointMap(name="auto", joints={k: joints[k] for k in order}, description="found from the joint names and tree"), table


def _between(parents, top: int, bottom: int) -> list[int]:
    """Joints strictly between ``top`` and its descendant ``bottom``, nearest to ``bottom`` first."""
    out = []
    for j in _ancestors(parents, bottom):
        if j == top:
            return out
        out.append(j)
    return []


def _refuse(source: SourceMotion, problems: list[str]) -> None:
    raise MotionFileError(
        source.path,
        "no built-in joint map fits this skeleton and its joint names do not map automatically: "
        + "; ".join(problems)
        + f". Give a joint map with --joint-map FILE. Source joints found: {', '.join(source.names)}",
    )


def format_table(table: list[tuple[str, str]]) -> str:
    width = max(len(k) for k, _ in table)
    return "\n".join(f"  {k:<{width}}  <- {v}" for k, v in table)
