"""Playback: offscreen video with the ghost, and a clear message without a display."""

from __future__ import annotations

import imageio.v2 as imageio

from hsn_sim.cli import main


def test_video_has_the_motions_frames_size_and_rate(mocap, tmp_path, capsys):
    out = tmp_path / "walk.mp4"
    clip = mocap / "deepmimic/motions/humanoid3d_walk.txt"
    assert main(["play", str(clip), "--video", str(out), "--ghost", "beside", "--size", "320x240"]) == 0
    reader = imageio.get_reader(out)
    meta = reader.get_meta_data()
    frames = sum(1 for _ in reader)
    assert frames == 39 and meta["fps"] == 30.0 and meta["size"] == (320, 240)


def test_no_display_and_no_video_says_what_to_do(mocap, monkeypatch, capsys):
    monkeypatch.delenv("DISPLAY", raising=False)
    monkeypatch.delenv("WAYLAND_DISPLAY", raising=False)
    assert main(["play", str(mocap / "cmu-bvh/02_01.bvh")]) == 2
    err = capsys.readouterr().err
    assert "no display" in err and "--video out.mp4" in err


def test_bad_video_size_is_refused(mocap, tmp_path, capsys):
    assert main(["play", str(mocap / "cmu-bvh/02_01.bvh"), "--video", str(tmp_path / "x.mp4"), "--size", "650x480"]) == 2
    assert "multiples of 16" in capsys.readouterr().err
