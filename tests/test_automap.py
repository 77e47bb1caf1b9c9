"""Joint maps found automatically: a real motion's skeleton renamed to each common convention, with joints
added (extra spine and neck joints, hip offsets, twist bones, fingers, a root above the pelvis) and
removed, must map to the same points as the original; what cannot be mapped is refused by name."""

from __future__ import annotations

import dataclasses
import re

import numpy as np
import pytest

from hsn_sim.automap import auto_joint_map, parse_name
from hsn_sim.io.bvh import read_bvh
from hsn_sim.io.export import write_motion_bvh
from hsn_sim.io.load import load_motion
from hsn_sim.io.source import MotionFileError, SourceMotion
from hsn_sim.retarget import load_joint_map, retarget, source_points
from hsn_sim.skeleton import canonical

SIDES = {"left": "Left", "right": "Right"}


@pytest.fixture(scope="module")
def walk_bvh(tmp_path_factory):
    """The packaged DeepMimic walk written as BVH on the canonical skeleton: a real motion with joint names to replace."""
    from hsn_sim.data.packaged import packaged_motions

    path = tmp_path_factory.mktemp("bvh") / "walk.bvh"
    write_motion_bvh(packaged_motions(("walk",), turns=[0.0], seconds=2)[0], path)
    return path


@pytest.fixture(scope="module")
def base(walk_bvh) -> SourceMotion:
    return read_bvh(walk_bvh)


@pytest.fixture(scope="module")
def reference(base):
    return source_points(base, load_joint_map("hsn_sim"))


def insert(src: SourceMotion, name: str, parent: str | None, child: str | None = None, t: float = 0.5) -> SourceMotion:
    """A joint between ``parent`` and ``child`` (``t`` of the way), a leaf under ``parent`` (finger, twist bone) when
    ``child`` is None, or a new root above ``child`` when ``parent`` is None."""
    names, parents = list(src.names), src.parents.copy()
    j = len(names)
    if parent is None:
        pos, rot, new_parent = src.positions[:, names.index(child)], src.rotations[:, names.index(child)], -1
    else:
        p = names.index(parent)
        end = src.positions[:, names.index(child)] if child else src.positions[:, p] + 0.02
        pos, rot, new_parent = (1 - t) * src.positions[:, p] + t * end, src.rotations[:, p], p
    if child is not None:
        parents[names.index(child)] = j
    return dataclasses.replace(
        src,
        names=names + [name],
        parents=np.append(parents, new_parent),
        positions=np.concatenate([src.positions, pos[:, None]], axis=1),
        rotations=np.concatenate([src.rotations, rot[:, None]], axis=1),
    )


def drop(src: SourceMotion, name: str) -> SourceMotion:
    """Remove a joint; its children hang from its parent."""
    j = src.names.index(name)
    parents = np.where(src.parents == j, src.parents[j], src.parents)
    keep = [k for k in range(len(src.names)) if k != j]
    remap = {old: new for new, old in enumerate(keep)} | {-1: -1}
    return dataclasses.replace(
        src,
        names=[src.names[k] for k in keep],
        parents=np.array([remap[int(parents[k])] for k in keep]),
        positions=src.positions[:, keep],
        rotations=src.rotations[:, keep],
    )


def rename(src: SourceMotion, names: dict[str, str]) -> SourceMotion:
    return dataclasses.replace(src, names=[names.get(n, n) for n in src.names])


def mixamo(src):
    s = insert(src, "extra_spine", "pelvis", "spine", 0.3)
    for side in SIDES:
        s = insert(s, f"{side}_index", f"{side}_wrist")
        s = insert(s, f"{side}_thumb", f"{side}_wrist")
    names = {"pelvis": "Hips", "extra_spine": "Spine", "spine": "Spine1", "chest": "Spine2", "neck": "Neck", "head": "Head"}
    for side, word in SIDES.items():
        for role, n in (("clavicle", "Shoulder"), ("shoulder", "Arm"), ("elbow", "ForeArm"), ("wrist", "Hand"), ("hip", "UpLeg"),
                        ("knee", "Leg"), ("ankle", "Foot"), ("toe", "ToeBase"), ("index", "HandIndex1"), ("thumb", "HandThumb1")):  # fmt: skip
            names[f"{side}_{role}"] = f"{word}{n}"
        names[f"{side}_toe_end"] = f"{word}Toe_End"
    return rename(s, {k: f"mixamorig:{v}" for k, v in names.items()})


def cmu_lowercase(src):
    """CMU's other BVH naming: Hips, LHipJoint, LeftHip, LeftKnee, lowerback, Chest, Chest2, lowerneck, LeftCollar ..."""
    s = insert(src, "lowerback", "pelvis", "spine", 0.3)
    s = insert(s, "lowerneck", "chest", "neck", 0.5)
    names = {"pelvis": "Hips", "spine": "Chest", "chest": "Chest2", "neck": "Neck", "head": "Head"}
    for side, word in SIDES.items():
        s = insert(s, f"{word[0]}HipJoint", "pelvis", f"{side}_hip", 0.5)
        s = insert(s, f"{side}_fingers", f"{side}_wrist")
        for role, n in (("clavicle", "Collar"), ("shoulder", "Shoulder"), ("elbow", "Elbow"), ("wrist", "Wrist"), ("hip", "Hip"),
                        ("knee", "Knee"), ("ankle", "Ankle"), ("toe", "Toe"), ("fingers", "Fingers")):  # fmt: skip
            names[f"{side}_{role}"] = f"{word}{n}"
    return rename(s, names)


def humanik_twists(src):
    """MotionBuilder / HumanIK with a namespace and twist bones inside the limbs and beside them."""
    names = {"pelvis": "Hips", "spine": "Spine", "chest": "Spine1", "neck": "Neck", "head": "Head"}
    s = src
    for side, word in SIDES.items():
        s = insert(s, f"{side}_uplegroll", f"{side}_hip", f"{side}_knee", 0.5)
        s = insert(s, f"{side}_forearmroll", f"{side}_elbow")
        for role, n in (("clavicle", "Shoulder"), ("shoulder", "Arm"), ("elbow", "ForeArm"), ("wrist", "Hand"), ("hip", "UpLeg"),
                        ("knee", "Leg"), ("ankle", "Foot"), ("toe", "ToeBase"), ("uplegroll", "UpLegRoll"), ("forearmroll", "ForeArmRoll")):  # fmt: skip
            names[f"{side}_{role}"] = f"{word}{n}"
    return rename(s, {k: f"Character1_{v}" for k, v in names.items()})


def biped(src):
    """3ds Max Biped: a Bip01 root above the pelvis, 'Bip01 L Thigh'."""
    s = insert(src, "Bip01", None, "pelvis")
    names = {
        "pelvis": "Bip01 Pelvis",
        "spine": "Bip01 Spine",
        "chest": "Bip01 Spine1",
        "neck": "Bip01 Neck",
        "head": "Bip01 Head",
    }
    for side, word in SIDES.items():
        s = insert(s, f"{side}_finger", f"{side}_wrist")
        for role, n in (("clavicle", "Clavicle"), ("shoulder", "UpperArm"), ("elbow", "Forearm"), ("wrist", "Hand"), ("hip", "Thigh"),
                        ("knee", "Calf"), ("ankle", "Foot"), ("toe", "Toe0"), ("finger", "Finger0")):  # fmt: skip
            names[f"{side}_{role}"] = f"Bip01 {word[0]} {n}"
    return rename(s, names)


def smpl(src):
    """SMPL: L_Foot is the toe, L_Hand hangs below L_Wrist, three spine joints."""
    s = insert(src, "Spine1", "pelvis", "spine", 0.3)
    names = {"pelvis": "Pelvis", "spine": "Spine2", "chest": "Spine3", "neck": "Neck", "head": "Head"}
    for side, word in SIDES.items():
        s = insert(s, f"{side}_hand", f"{side}_wrist")
        for role, n in (("clavicle", "Collar"), ("shoulder", "Shoulder"), ("elbow", "Elbow"), ("wrist", "Wrist"), ("hip", "Hip"),
                        ("knee", "Knee"), ("ankle", "Ankle"), ("toe", "Foot"), ("hand", "Hand")):  # fmt: skip
            names[f"{side}_{role}"] = f"{word[0]}_{n}"
    return rename(s, names)


def blender(src):
    """Blender / Rokoko style with '.L' suffixes."""
    names = {"pelvis": "pelvis", "spine": "spine", "chest": "chest", "neck": "neck", "head": "head"}
    for side, word in SIDES.items():
        for role, n in (("clavicle", "shoulder"), ("shoulder", "upper_arm"), ("elbow", "forearm"), ("wrist", "hand"), ("hip", "thigh"),
                        ("knee", "shin"), ("ankle", "foot"), ("toe", "toe")):  # fmt: skip
            names[f"{side}_{role}"] = f"{n}.{word[0]}"
    return rename(src, names)


def unreal(src):
    """Unreal: '_l' suffixes, numbered spine, ball for the toe, twist bones beside the thigh."""
    s = insert(src, "spine_01", "pelvis", "spine", 0.3)
    names = {"pelvis": "pelvis", "spine": "spine_02", "chest": "spine_03", "neck": "neck_01", "head": "head"}
    for side, word in SIDES.items():
        s = insert(s, f"thigh_twist_01_{word[0].lower()}", f"{side}_hip")
        for role, n in (("clavicle", "clavicle"), ("shoulder", "upperarm"), ("elbow", "lowerarm"), ("wrist", "hand"), ("hip", "thigh"),
                        ("knee", "calf"), ("ankle", "foot"), ("toe", "ball")):  # fmt: skip
            names[f"{side}_{role}"] = f"{n}_{word[0].lower()}"
    return rename(s, names)


def daz(src):
    """CMU's 3ds Max / Daz naming: lThigh, lShin; no toe joint, the toe is the foot's End Site."""
    names = {"pelvis": "hip", "spine": "abdomen", "chest": "chest", "neck": "neck", "head": "head"}
    s = src
    for side in SIDES:
        s = drop(s, f"{side}_toe_end")
        p = side[0]
        for role, n in (("clavicle", "Collar"), ("shoulder", "Shldr"), ("elbow", "ForeArm"), ("wrist", "Hand"), ("hip", "Thigh"),
                        ("knee", "Shin"), ("ankle", "Foot"), ("toe", "Foot_end")):  # fmt: skip
            names[f"{side}_{role}"] = f"{p}{n}"
    return rename(s, names)


CONVENTIONS = [mixamo, cmu_lowercase, humanik_twists, biped, smpl, blender, unreal, daz]


@pytest.mark.parametrize("convention", CONVENTIONS, ids=lambda f: f.__name__)
def test_each_convention_maps_onto_the_same_points(base, reference, convention):
    src = convention(base)
    joint_map, table = auto_joint_map(src)
    assert [k for k, _ in table] == list(joint_map.joints) and set(joint_map.joints) == set(canonical().names)
    np.testing.assert_allclose(source_points(src, joint_map), reference, atol=1e-12)


def test_missing_spine_and_neck_joints_are_midpoints(base, reference):
    src = drop(drop(base, "spine"), "neck")
    joint_map, _ = auto_joint_map(src)
    assert joint_map.joints["spine"] == {"lerp": ["pelvis", "chest", 0.5]}
    assert joint_map.joints["neck"] == {"lerp": ["chest", "head", 0.5]}
    points = source_points(src, joint_map)
    sk = canonical()
    keep = [j for j, n in enumerate(sk.names) if n not in ("spine", "neck")]
    np.testing.assert_allclose(points[:, keep], reference[:, keep], atol=1e-12)
    pelvis, chest = sk.names.index("pelvis"), sk.names.index("chest")
    np.testing.assert_allclose(points[:, sk.names.index("spine")], (reference[:, pelvis] + reference[:, chest]) / 2)


def test_a_renamed_bvh_file_loads_without_a_map(walk_bvh, base, tmp_path):
    text = walk_bvh.read_text()
    mixamo_names = {n: new for n, new in zip(base.names, mixamo(base).names, strict=False)}  # the same order up to the insertions
    renamed = re.sub(
        r"\b(ROOT|JOINT) (\w+)", lambda m: f"{m.group(1)} {mixamo_names[m.group(2)].replace('mixamorig:', '')}", text
    )
    path = tmp_path / "mixamo.bvh"
    path.write_text(renamed)
    motion = load_motion(path)
    expected = retarget(base, dataclasses.replace(load_joint_map("hsn_sim"), canonical_source=False))
    np.testing.assert_allclose(motion.positions, expected.positions, atol=1e-9)
    assert motion.provenance["joint_map"] == "auto"


def test_unmappable_skeletons_are_refused_with_what_is_missing_or_ambiguous(base):
    nameless = rename(base, {"left_knee": "Joint7"})
    with pytest.raises(MotionFileError, match=r"no left knee: no joint named like .*knee"):
        auto_joint_map(nameless)
    twice = insert(base, "LeftKnee", "left_knee", "left_ankle")
    with pytest.raises(MotionFileError, match=r"left knee is ambiguous: left_knee, LeftKnee"):
        auto_joint_map(twice)
    headless = rename(base, {"head": "skull"})
    with pytest.raises(MotionFileError, match=r"no head.*Source joints found: pelvis"):
        auto_joint_map(headless)


@pytest.mark.parametrize(
    ("name", "side", "stem"),
    [
        ("mixamorig:LeftUpLeg", "left", "upleg"),
        ("Bip01 R Calf", "right", "calf"),
        ("L_Hip", "left", "hip"),
        ("thigh.L", "left", "thigh"),
        ("calf_r", "right", "calf"),
        ("lShldr", "left", "shldr"),
        ("LHipJoint", "left", "hipjoint"),
        ("rhumerus", "right", "humerus"),
        ("Character1_RightForeArm", "right", "forearm"),
        ("DEF-upper_arm.R", "right", "upperarm"),
        ("lowerback", None, "lowerback"),
        ("Root", None, "root"),
        ("LowerLeg_L", "left", "lowerleg"),
    ],
)
def test_names_are_read_as_the_conventions_write_them(name, side, stem):
    assert parse_name(name) == (side, stem)


def test_cmu_bvh_in_its_other_naming_maps_as_the_built_in_map(mocap):
    """A real CMU BVH (MotionBuilder naming, fingers and thumbs) renamed to CMU's other naming."""
    src = read_bvh(mocap / "cmu-bvh" / "02_01.bvh")
    other = {"LeftUpLeg": "LeftHip", "LeftLeg": "LeftKnee", "LeftFoot": "LeftAnkle", "LeftToeBase": "LeftToe", "LowerBack": "lowerback",
             "Spine": "Chest", "Spine1": "Chest2", "Neck": "lowerneck", "Neck1": "Neck", "LeftShoulder": "LeftCollar",
             "LeftArm": "LeftShoulder", "LeftForeArm": "LeftElbow", "LeftHand": "LeftWrist"}  # fmt: skip
    other |= {k.replace("Left", "Right"): v.replace("Left", "Right") for k, v in other.items()}
    joint_map, _ = auto_joint_map(rename(src, other))
    builtin = load_joint_map("cmu")
    for joint, spec in builtin.joints.items():
        if isinstance(spec, str):
            assert joint_map.joints[joint] == other.get(spec, spec), joint


def test_import_prints_the_mapping_it_chose(walk_bvh, base, tmp_path, capsys):
    from hsn_sim.cli import main

    mixamo_names = {n: new for n, new in zip(base.names, mixamo(base).names, strict=False)}
    renamed = re.sub(
        r"\b(ROOT|JOINT) (\w+)",
        lambda m: f"{m.group(1)} {mixamo_names[m.group(2)].replace('mixamorig:', '')}",
        walk_bvh.read_text(),
    )
    (tmp_path / "data").mkdir()
    (tmp_path / "data" / "mixamo.bvh").write_text(renamed)
    assert main(["data", "import", str(tmp_path / "data"), "--cache", str(tmp_path / "cache")]) == 0
    out = capsys.readouterr().out
    assert "1 files mapped from their joint names" in out
    assert re.search(r"left_hip\s.*LeftUpLeg", out) and re.search(r"right_knee\s.*RightLeg", out)
