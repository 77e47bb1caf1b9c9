"""The controller package's shape: its set-up importable without the command line, no module importing
the command line, parts and command line within their sizes."""

from __future__ import annotations

import ast
import subprocess
import sys
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
PARTS = ("buffer", "config", "env", "goals", "log", "loop", "planner", "pushes", "recording", "rewinder", "run", "setup", "demo")


def imported_modules(path: Path) -> set[str]:
    names = set()
    for node in ast.walk(ast.parse(path.read_text())):
        if isinstance(node, ast.Import):
            names |= {a.name for a in node.names}
        elif isinstance(node, ast.ImportFrom) and node.module:
            names.add(node.module)
            names |= {f"{node.module}.{a.name}" for a in node.names}
    return names


def test_no_module_imports_the_command_line():
    files = [*(ROOT / "hsn_sim").rglob("*.py"), *(ROOT / "scripts").glob("*.py")]
    assert len(files) > 50
    importers = [str(f.relative_to(ROOT)) for f in files if "hsn_sim.cli" in imported_modules(f)]
    assert importers == []


def test_the_set_up_imports_without_the_command_line():
    code = (
        "import sys\n"
        "from hsn_sim.controller.setup import CONTROLLER_POLICY, controller_generator, demo_bank\n"
        "import hsn_sim.rl.train, hsn_sim.controller.env\n"
        "assert 'hsn_sim.cli' not in sys.modules, 'hsn_sim.cli was imported'\n"
        "print(CONTROLLER_POLICY)\n"
    )
    out = subprocess.run([sys.executable, "-c", code], cwd=ROOT, capture_output=True, text=True, check=False)
    assert out.returncode == 0, out.stderr
    assert out.stdout.strip() == "tracker"


def test_parts_and_command_line_stay_small():
    """Counted as the lines of each file (``wc -l``), docstrings and comments included."""
    sizes = {p: len((ROOT / "hsn_sim/controller" / f"{p}.py").read_text().splitlines()) for p in PARTS}
    assert {p: n for p, n in sizes.items() if n >= 200} == {}
    assert len((ROOT / "hsn_sim/cli.py").read_text().splitlines()) < 500
    assert not (ROOT / "hsn_sim/controller.py").exists() and not (ROOT / "hsn_sim/envs/control.py").exists()


def test_the_training_environment_is_registered_from_the_package():
    import gymnasium as gym

    import hsn_sim.envs  # noqa: F401  (registers)
    from hsn_sim.controller.env import ControllerLoopEnv

    assert gym.spec("hsn_sim/ControlTrack-v0").entry_point == "hsn_sim.controller.env:ControllerLoopEnv"
    assert ControllerLoopEnv.__module__ == "hsn_sim.controller.env"


def test_the_evaluation_script_refuses_a_style_model_without_a_style():
    script = ROOT / "scripts" / "eval_controller.py"
    out = subprocess.run([sys.executable, str(script), "--style-model", "m.pt"], capture_output=True, text=True, check=False)
    assert out.returncode == 2 and "--style-model is the model of --style" in out.stderr
