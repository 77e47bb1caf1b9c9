"""ASF/AMC gives the same joint positions as the equivalent BVH (the local axis C turns a bone's
rotation M into C M C^-1 in its parent's frame)."""

from __future__ import annotations

import numpy as np
import pytest
from scipy.spatial.transform import Rotation

from hsn_sim.io.asfamc import read_amc, read_asf
from hsn_sim.io.bvh import read_bvh
from hsn_sim.io.source import MotionFileError

ASF = """# a two-bone test skeleton
:version 1.10
:name test
:units
  mass 1.0
  length 1.0
  angle deg
:root
   order TX TY TZ RX RY RZ
   axis XYZ
   position 0 0 0
   orientation 0 0 0
:bonedata
  begin
     id 1
     name upper
     direction 0 1 0
     length 10
     axis 0 0 0 XYZ
     dof rx ry rz
  end
  begin
     id 2
     name lower
     direction 1 0 0
     length 5
     axis 0 0 90 XYZ
     dof rx ry rz
  end
:hierarchy
  begin
    root upper
    upper lower
  end
"""

FRAMES = [
    {"root": [1, 2, 3, 10, 20, 30], "upper": [15, -25, 40], "lower": [30, 10, -20]},
    {"root": [0, 0, 0, 0, 0, 0], "upper": [0, 0, 90], "lower": [0, 90, 0]},
]


def amc_text() -> str:
    lines = [":FULLY-SPECIFIED", ":DEGREES"]
    for k, f in enumerate(FRAMES, 1):
        lines.append(str(k))
        lines += [f"{bone} " + " ".join(str(v) for v in values) for bone, values in f.items()]
    return "\n".join(lines) + "\n"


def equivalent_bvh() -> str:
    C = Rotation.from_euler("xyz", [0, 0, 90], degrees=True)
    rows = []
    for f in FRAMES:
        root = Rotation.from_euler("xyz", f["root"][3:], degrees=True).as_euler("ZYX", degrees=True)
        upper = Rotation.from_euler("xyz", f["upper"], degrees=True).as_euler("ZYX", degrees=True)
        lower = (C * Rotation.from_euler("xyz", f["lower"], degrees=True) * C.inv()).as_euler("ZYX", degrees=True)
        rows.append(" ".join(f"{v:.10f}" for v in [*f["root"][:3], *root, *upper, *lower]))
    header = """HIERARCHY
ROOT root
{
  OFFSET 0 0 0
  CHANNELS 6 Xposition Yposition Zposition Zrotation Yrotation Xrotation
  JOINT upper
  {
    OFFSET 0 0 0
    CHANNELS 3 Zrotation Yrotation Xrotation
    JOINT lower
    {
      OFFSET 0 10 0
      CHANNELS 3 Zrotation Yrotation Xrotation
      End Site
      {
        OFFSET 5 0 0
      }
    }
  }
}
MOTION
"""
    return header + f"Frames: {len(rows)}\nFrame Time: 0.0083333\n" + "\n".join(rows) + "\n"


def test_asf_amc_matches_equivalent_bvh(tmp_path):
    (tmp_path / "t.asf").write_text(ASF)
    (tmp_path / "t_01.amc").write_text(amc_text())
    (tmp_path / "t.bvh").write_text(equivalent_bvh())
    amc = read_amc(tmp_path / "t_01.amc", read_asf(tmp_path / "t.asf"))
    bvh = read_bvh(tmp_path / "t.bvh")
    assert amc.names == ["root", "upper", "lower", "lower_end"] == bvh.names
    np.testing.assert_allclose(amc.positions, bvh.positions, atol=1e-6)
    assert amc.fps == 120.0


def test_second_frame_by_hand(tmp_path):
    # upper turned 90 deg about z: the bone (0, 10, 0) points to -x; lower's axis C = Rz90 makes
    # its 90 deg about local y a turn about world y: (5, 0, 0) -> (0, 0, -5), then by upper's Rz90.
    (tmp_path / "t.asf").write_text(ASF)
    (tmp_path / "t_01.amc").write_text(amc_text())
    m = read_amc(tmp_path / "t_01.amc", read_asf(tmp_path / "t.asf"))
    np.testing.assert_allclose(m.positions[1, 2], [-10, 0, 0], atol=1e-9)
    expected_end = np.array([-10, 0, 0]) + Rotation.from_euler("z", 90, degrees=True).apply(
        Rotation.from_euler("z", 90, degrees=True).apply(
            Rotation.from_euler("y", 90, degrees=True).apply(Rotation.from_euler("z", -90, degrees=True).apply([5, 0, 0]))
        )
    )
    np.testing.assert_allclose(m.positions[1, 3], expected_end, atol=1e-9)


def test_amc_errors_name_bone_and_line(tmp_path):
    (tmp_path / "t.asf").write_text(ASF)
    (tmp_path / "bad.amc").write_text(":FULLY-SPECIFIED\n:DEGREES\n1\nroot 0 0 0 0 0 0\nknee 1 2 3\n")
    with pytest.raises(MotionFileError, match=r"bad.amc:5: unknown bone 'knee'"):
        read_amc(tmp_path / "bad.amc", read_asf(tmp_path / "t.asf"))
    (tmp_path / "bad2.amc").write_text(":FULLY-SPECIFIED\n:DEGREES\n1\nroot 0 0 0 0 0 0\nupper 1 x 3\n")
    with pytest.raises(MotionFileError, match=r"bad2.amc:5: non-numeric"):
        read_amc(tmp_path / "bad2.amc", read_asf(tmp_path / "t.asf"))
