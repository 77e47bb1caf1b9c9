"""The wheel carries assets/humanoid.xml, and an installed package finds it from any directory."""

from __future__ import annotations

import os
import subprocess
import sys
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
    """The wheel installed into a folder of its own, run by this interpreter (inside a virtual environment or
    not, its dependencies stay importable) from a directory that is not the checkout."""
    target = tmp_path / "site"
    subprocess.run([sys.executable, "-m", "pip", "install", "-q", "--no-deps", "--target", str(target), str(wheel)], check=True)
    elsewhere = tmp_path / "elsewhere"
    elsewhere.mkdir()
    code = (
        "import hsn_sim; from hsn_sim.skeleton import canonical; from hsn_sim.paths import policies_dir; "
        "s = canonical(); print(hsn_sim.__file__); print(s.source); print(s.num_joints); print(policies_dir())"
    )
    env = {**os.environ, "PYTHONPATH": str(target)}  # ahead of site-packages, where a development install may sit
    out = subprocess.run([sys.executable, "-c", code], cwd=elsewhere, env=env, capture_output=True, text=True, check=True)
    module, model, joints, policies = out.stdout.split()
    assert module.startswith(str(target))  # the installed copy, not the checkout
    assert joints == "21"
    assert model.startswith(str(target)) and model.endswith("hsn_sim/assets/humanoid.xml")
    assert policies.startswith(str(target)) and policies.endswith("hsn_sim/policies")
