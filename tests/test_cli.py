"""The hsn-sim data commands, run as a user would."""

from __future__ import annotations

import subprocess
import sys

from hsn_sim.cli import main


def test_import_info_preview(tmp_path, mocap, capsys):
    cache = tmp_path / "cache"
    assert main(["data", "import", str(mocap / "deepmimic"), "--cache", str(cache), "--workers", "1"]) == 0
    out = capsys.readouterr().out
    assert "20 motion files" in out and "0 skipped" in out
    assert main(["data", "info", "--cache", str(cache)]) == 0
    assert "deepmimic/train" in capsys.readouterr().out
    png = tmp_path / "walk.png"
    assert main(["data", "preview", str(mocap / "deepmimic/motions/humanoid3d_walk.txt"), "-o", str(png)]) == 0
    assert png.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n" and png.stat().st_size > 10_000


def test_errors_are_one_clear_line(tmp_path, capsys):
    assert main(["data", "info", "--cache", str(tmp_path)]) == 1
    assert "No imported data" in capsys.readouterr().out
    bad = tmp_path / "x.bvh"
    bad.write_text("HIERARCHY\nROOT a\n")
    assert main(["data", "preview", str(bad), "-o", str(tmp_path / "x.png")]) == 2
    err = capsys.readouterr().err
    assert err.startswith("hsn-sim: error: ") and "x.bvh" in err


def test_console_script_is_installed():
    out = subprocess.run([sys.executable, "-m", "hsn_sim.cli", "--version"], capture_output=True, text=True, check=True).stdout
    assert out.startswith("hsn_sim ")


def test_generate_style_and_demo_commands(imported, tmp_path, capsys):
    """The generation commands on real data with the shipped models; the demo headless with PD control."""
    import json

    import numpy as np

    from hsn_sim.motion import Motion

    cache = str(imported[0])
    out = tmp_path / "gen.npz"
    assert main(["generate", "--goal", "3,0", "--goal=-1,2", "--seed", "4", "-o", str(out), "--cache", cache]) == 0
    a = Motion.load(out)
    assert main(["generate", "--goal", "3,0", "--goal=-1,2", "--seed", "4", "-o", str(tmp_path / "b.npz"), "--cache", cache]) == 0
    np.testing.assert_array_equal(a.positions, Motion.load(tmp_path / "b.npz").positions)  # same seed, same motion
    assert np.linalg.norm(a.positions[:, 0, :2] - [-1.0, 2.0], axis=1).min() < 0.5  # the motion passes the last goal
    assert main(["generate", "--segments", "0", "-o", str(out), "--cache", cache]) == 2
    assert "segments of at least 1" in capsys.readouterr().err
    window = "mocap/bandai-namco-2.tar.xz/bandai-namco-2/data/dataset-2_walk_elderly_001.bvh@0:120"
    styled = tmp_path / "styled.npz"
    assert main(["style", "--content", str(out), "--style", window, "-o", str(styled), "--cache", cache]) == 0
    assert len(Motion.load(styled)) == len(a)
    summary = tmp_path / "summary.json"
    args = ["demo", "--headless", "--policy", "zero", "--duration", "3", "--json", str(summary), "--cache", cache]
    assert main(args) == 2  # the built-in scenario cannot be walked in 3 s
    assert "out of reach within 3 s" in capsys.readouterr().err
    assert main([*args, "--goal", "1.5,0"]) == 0
    report = json.loads(summary.read_text())
    assert report["simulated_seconds"] <= 3.0 and report["underruns"] == 0 and len(report["goals"]) == 1


def test_eval_tracker_takes_a_folder_of_motion_files(tmp_path, capsys):
    """Motion files in any format the importer reads; one that cannot be read is listed and the others tracked."""
    import json

    from hsn_sim.data.packaged import packaged_motions
    from hsn_sim.io.export import write_motion_bvh

    folder = tmp_path / "clips"
    folder.mkdir()
    for k, motion in enumerate(packaged_motions(("walk",), turns=[0.0, 0.3], seconds=2)):
        write_motion_bvh(motion, folder / f"walk{k}.bvh")
    (folder / "broken.bvh").write_text("HIERARCHY\nROOT")
    report = tmp_path / "eval.json"
    assert (
        main(["eval", "tracker", "tracker_controller", "--motions", str(folder), "--max-seconds", "1", "--json", str(report)])
        == 0
    )
    captured = capsys.readouterr()
    assert "skipped" in captured.err and "broken.bvh" in captured.err
    result = json.loads(report.read_text())
    assert result["episodes"] == 2 and sorted(c["clip"].rsplit("/", 1)[-1] for c in result["per_clip"]) == [
        "walk0.bvh",
        "walk1.bvh",
    ]


def test_train_style_options_reach_the_training_and_network_configs(monkeypatch):
    """The version-5 options of `hsn-sim train style` end up in StyleTrainConfig and StyleNetConfig;
    left out, the network is version 4's (instance-normalised content, no modulation) and no critic trains."""
    from pathlib import Path

    from hsn_sim.cli import build_parser
    from hsn_sim.commands import generator as commands
    from hsn_sim.generator import train_style as module

    seen = {}

    def fake_train(config, resume=None, net_config=None):
        seen["config"], seen["net"] = config, net_config
        return Path("run")

    monkeypatch.setattr(module, "train_style", fake_train)
    args = build_parser().parse_args(
        "train style --init-model v4.pt --content-norm none --style-modulation --content-adversary 0.3"
        " --style-adversary 0.2 --discriminator-weight 0.1 --discriminator-labels style+content".split()
    )
    assert commands.cmd_train_style(args) == 0
    config, net = seen["config"], seen["net"]
    assert (config.init_model, config.content_adversary, config.style_adversary) == ("v4.pt", 0.3, 0.2)
    assert (config.discriminator_weight, config.discriminator_labels) == (0.1, "style+content")
    assert (net.content_norm, net.style_modulation) == ("none", True)
    assert commands.cmd_train_style(build_parser().parse_args(["train", "style"])) == 0
    config, net = seen["config"], seen["net"]
    assert (net.content_norm, net.style_modulation) == ("instance", False)
    assert config.init_model is None and config.content_adversary == config.discriminator_weight == 0
