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
