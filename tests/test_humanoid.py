"""The MuJoCo humanoid: it compiles, stands, and its gains are the documented ones."""

from __future__ import annotations

import re

import mujoco
import numpy as np
import pytest

from hsn_sim.paths import asset_path
from hsn_sim.sim.model import load_humanoid


def test_compiles_with_named_parts_and_human_mass():
    m = load_humanoid().model
    assert m.opt.timestep == pytest.approx(1 / 240) and m.opt.integrator == mujoco.mjtIntegrator.mjINT_IMPLICITFAST
    for kind, n in (
        ("body", m.nbody),
        ("joint", m.njnt),
        ("actuator", m.nu),
        ("site", m.nsite),
        ("camera", m.ncam),
        ("geom", m.ngeom),
    ):
        names = [getattr(m, kind)(i).name for i in range(n)]
        assert all(names[1 if kind == "body" else 0 :]), f"unnamed {kind}"
    assert 55 < m.body_subtreemass[m.body("pelvis").id] < 80
    assert {m.camera(i).name for i in range(m.ncam)} == {"fixed", "track"}
    assert m.nkey == 1 and m.key(0).name == "stand"


def test_joint_ranges_below_a_full_turn():
    m = load_humanoid().model
    hinges = m.jnt_type == mujoco.mjtJoint.mjJNT_HINGE
    widths = m.jnt_range[hinges, 1] - m.jnt_range[hinges, 0]
    assert np.all(widths > 0) and np.all(widths < 2 * np.pi)


def test_actuators_match_the_documented_table():
    text = asset_path("humanoid.xml").read_text()
    table = {
        row[0]: tuple(float(v) for v in row[1:])
        for row in re.findall(
            r"^\s+(\w+)\s+([\d.]+)\s+([\d.]+)\s+([\d.]+)\s*$", text.split("ACTUATORS:")[1].split("Armature")[0], re.M
        )
    }
    assert set(table) == {"spine", "neck", "clavicle", "shoulder", "elbow", "hip", "knee", "ankle"}
    m = load_humanoid().model
    for a in range(m.nu):
        name = m.actuator(a).name
        cls = next(c for c in table if c in name or (c == "spine" and name.startswith("chest")))
        kp, kv, limit = table[cls]
        assert m.actuator_gainprm[a, 0] == kp and m.actuator_biasprm[a, 1] == -kp and m.actuator_biasprm[a, 2] == -kv, name
        assert tuple(m.actuator_forcerange[a]) == (-limit, limit), name
        joint = m.actuator_trnid[a, 0]
        np.testing.assert_allclose(m.actuator_ctrlrange[a], m.jnt_range[joint], atol=1e-12)


def test_standing_keyframe_stands_for_five_seconds():
    m = load_humanoid().model
    d = mujoco.MjData(m)
    mujoco.mj_resetDataKeyframe(m, d, m.key("stand").id)
    hinge_q = d.qpos[m.jnt_qposadr[m.actuator_trnid[:, 0]]].copy()
    z0 = d.qpos[2]
    heights = []
    for _ in range(int(5.0 / m.opt.timestep)):
        d.ctrl[:] = hinge_q  # PD holds the keyframe pose
        mujoco.mj_step(m, d)
        heights.append(d.qpos[2])
    assert np.max(np.abs(np.array(heights) - z0)) < 0.05
    assert all(w.number == 0 for w in d.warning)
