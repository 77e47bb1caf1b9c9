"""BVH reading against hand-computed forward kinematics, and every kind of bad input."""

from __future__ import annotations

import numpy as np
import pytest

from hsn_sim.io.bvh import read_bvh
from hsn_sim.io.source import MotionFileError


def bvh_text(
    rows: list[str], b_channels: str = "Zrotation Xrotation Yrotation", frames: int | None = None, frame_time: str = "0.0333333"
) -> str:
    n = len(b_channels.split())
    return (
        "\n".join(
            [
                "HIERARCHY",
                "ROOT A",
                "{",
                "  OFFSET 0 0 0",
                "  CHANNELS 6 Xposition Yposition Zposition Zrotation Xrotation Yrotation",
                "  JOINT B",
                "  {",
                "    OFFSET 0 10 0",
                f"    CHANNELS {n} {b_channels}",
                "    End Site",
                "    {",
                "      OFFSET 0 5 0",
                "    }",
                "  }",
                "}",
                "MOTION",
                f"Frames: {len(rows) if frames is None else frames}",
                f"Frame Time: {frame_time}",
                *rows,
            ]
        )
        + "\n"
    )


def write(tmp_path, text: str, name: str = "m.bvh"):
    path = tmp_path / name
    path.write_bytes(text.encode())
    return path


def test_forward_kinematics_hand_computed(tmp_path):
    # root at (1, 2, 3) turned 90 deg about Z; B turned 90 deg about X.
    m = read_bvh(write(tmp_path, bvh_text(["1 2 3 90 0 0 0 90 0"])))
    assert m.names == ["A", "B", "B_end"]
    np.testing.assert_allclose(m.positions[0, 0], [1, 2, 3], atol=1e-9)
    np.testing.assert_allclose(m.positions[0, 1], [-9, 2, 3], atol=1e-9)  # Rz90 (0, 10, 0) = (-10, 0, 0)
    np.testing.assert_allclose(m.positions[0, 2], [-9, 2, 8], atol=1e-9)  # Rz90 Rx90 (0, 5, 0) = (0, 0, 5)


def test_rotation_order_is_the_channel_order(tmp_path):
    # Xrotation then Zrotation: R = Rx90 Rz90, so the End Site (0, 5, 0) goes to (-5, 0, 0), not (0, 0, 5).
    m = read_bvh(write(tmp_path, bvh_text(["0 0 0 0 0 0 90 90 0"], b_channels="Xrotation Zrotation Yrotation")))
    np.testing.assert_allclose(m.positions[0, 2] - m.positions[0, 1], [-5, 0, 0], atol=1e-9)


def test_six_channel_joint_positions_replace_the_offset(tmp_path):
    text = bvh_text(["0 0 0 0 0 0 0 20 0 0 0 0"], b_channels="Xposition Yposition Zposition Zrotation Xrotation Yrotation")
    m = read_bvh(write(tmp_path, text))
    np.testing.assert_allclose(m.positions[0, 1], [0, 20, 0], atol=1e-9)


def test_crlf_and_tabs_read_the_same(tmp_path):
    text = bvh_text(["1 2 3 90 0 0 0 90 0", "0 0 0 0 0 0 10 20 30"])
    plain = read_bvh(write(tmp_path, text))
    windows = read_bvh(write(tmp_path, text.replace("\n", "\r\n").replace("  ", "\t").replace(" ", "\t"), "w.bvh"))
    np.testing.assert_array_equal(plain.positions, windows.positions)


def test_frame_rate_from_file_and_override(tmp_path):
    path = write(tmp_path, bvh_text(["0 0 0 0 0 0 0 0 0"], frame_time=".0083333"))
    assert read_bvh(path).fps == 120.0
    assert read_bvh(path, fps=60).fps == 60.0


def test_cmu_file_reads(mocap):
    m = read_bvh(mocap / "cmu-bvh" / "02_01.bvh")
    assert m.num_frames == 344 and m.fps == 120.0
    assert "LeftToeBase" in m.names and "Head_end" in m.names


@pytest.mark.parametrize(
    ("text", "expected"),
    [
        ("", "file is empty"),
        ("ROOT A\n{\n}\n", "missing HIERARCHY"),
        (bvh_text([]).split("MOTION")[0] + "MOTION\nFrames: 2\n", "truncated MOTION"),
        (bvh_text(["0 0 0 0 0 0 0 0 0"] * 2, frames=3), "2 frame rows but 'Frames:' says 3"),
        (bvh_text(["0 0 0 0 0 0 0 0 0", "0 0 0 0 abc 0 0 0 0"]), "non-numeric value 'abc'"),
        (bvh_text(["0 0 0 0 0 0 0 0 0"], frame_time="0"), "'Frame Time:' must be positive"),
        (bvh_text(["0 0 0 0 0 0 0 0 0"], b_channels="Zrotation Wrotation Yrotation"), "unknown channel 'Wrotation'"),
        (bvh_text(["0 0 0 0 0 0 0 0 0", "0 0 0 0 0 0 0 nan 0"]), "NaN or infinite value"),
        (bvh_text(["0 0 0 0 0 0 0 0 0", "0 0 0 0 0 0 0 0"]), "row has 8 values, expected 9"),
    ],
    ids=[
        "empty",
        "no-hierarchy",
        "truncated-motion",
        "row-count",
        "non-numeric",
        "frame-time",
        "unknown-channel",
        "nan",
        "short-row",
    ],
)
def test_bad_input_names_file_and_place(tmp_path, text, expected):
    path = write(tmp_path, text)
    with pytest.raises(MotionFileError) as info:
        read_bvh(path)
    message = str(info.value)
    assert str(path) in message
    assert expected in message


def test_errors_name_line_frame_and_joint(tmp_path):
    path = write(tmp_path, bvh_text(["0 0 0 0 0 0 0 0 0", "0 0 0 0 0 0 0 0 0", "0 0 0 0 x 0 0 0 0"]))
    with pytest.raises(MotionFileError) as info:
        read_bvh(path)
    assert info.value.line == 21 and info.value.frame == 2  # 18 header lines, then rows 19, 20, 21
    path = write(tmp_path, bvh_text(["0 0 0 0 0 0 0 0 0", "0 0 0 0 0 0 0 inf 0"]), "inf.bvh")
    with pytest.raises(MotionFileError) as info:
        read_bvh(path)
    assert info.value.frame == 1 and info.value.joint == "B" and info.value.line == 20
    path = write(tmp_path, bvh_text(["0 0 0 0 0 0 0 0 0"], b_channels="Zrotation Qrotation Yrotation"), "ch.bvh")
    with pytest.raises(MotionFileError) as info:
        read_bvh(path)
    assert info.value.line == 9 and info.value.joint == "B"
