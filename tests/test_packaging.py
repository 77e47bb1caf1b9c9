"""The wheel carries assets/humanoid.xml, and an installed package finds it from any directory."""

from __future__ import annotations

import subprocess
import sys
import venv
import zipfile
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parent.parent


@pytest.fixture(scope="module")
def wheel(tmp_path_factory) -> Path:
    out = tmp_path_factory.mktemp("wheel")
    subprocess.run(
        [sys.executable, "-m", "pip", "wheel", str(ROOT), "--no-deps", "--no-build-isolation", "-q", "-w", str(out)],
        check=True,
    )
    (path,) = out.glob("hsn_sim-*.whl")
    return path


def test_wheel_contains_the_model(wheel):
    names = zipfile.ZipFile(wheel).namelist()
    assert "hsn_sim/assets/humanoid.xml" in names
    assert "hsn_sim/data/joint_maps/bandai.json" in names
    packaged = zipfile.ZipFile(wheel).read("hsn_sim/assets/humanoid.xml")
    assert packaged == (ROOT / "assets" / "humanoid.xml").read_bytes()
    for artifact in (ROOT / "policies").rglob("*"):  # the pretrained models travel with the package
        if artifact.is_file():
            assert f"hsn_sim/policies/{artifact.relative_to(ROOT / 'policies').as_posix()}" in names


def test_installed_package_finds_its_model_from_anywhere(wheel, tmp_path):
    env = tmp_path / "venv"
    venv.EnvBuilder(system_site_packages=True, with_pip=True).create(env)
    python = env / "bin" / "python"
    subprocess.run([str(python), "-m", "pip", "install", "-q", "--no-deps", "--force-reinstall", str(wheel)], check=True)
    elsewhere = tmp_path / "elsewhere"
    elsewhere.mkdir()
    code = (
        "from hsn_sim.skeleton import canonical; from hsn_sim.paths import policies_dir; "
        "s = canonical(); print(s.source); print(s.num_joints); print(policies_dir())"
    )
    out = subprocess.run([str(python), "-c", code], cwd=elsewhere, capture_output=True, text=True, check=True).stdout.split()
    assert out[1] == "21"
    assert str(env) in out[0] and out[0].endswith("hsn_sim/assets/humanoid.xml")
    assert str(env) in out[2] and out[2].endswith("hsn_sim/policies")
