"""What a new user meets first, with nothing imported: the README's commands and snippets, the packaged
clips as the default data, the command line's exit codes and outputs, exports of a short training run."""

from __future__ import annotations

import json
import re
from pathlib import Path

import numpy as np
import pytest

from hsn_sim.cli import build_parser, main

ROOT = Path(__file__).resolve().parent.parent


@pytest.fixture
def no_data(tmp_path, monkeypatch):
    """An empty cache, no display, and a working directory of its own."""
    cache = tmp_path / "empty_cache"
    monkeypatch.setenv("HSN_SIM_CACHE", str(cache))
    monkeypatch.delenv("DISPLAY", raising=False)
    monkeypatch.delenv("WAYLAND_DISPLAY", raising=False)
    work = tmp_path / "work"
    work.mkdir()
    monkeypatch.chdir(work)
    return work


def readme_block(heading: str) -> str:
    """The first python code block after a README heading."""
    text = (ROOT / "README.md").read_text()
    section = text[text.index(heading) :]
    return re.search(r"```python\n(.*?)```", section, re.DOTALL).group(1)


def test_negative_goals_work_as_typed():
    from hsn_sim.cli import _negative_goals

    argv = _negative_goals(["generate", "--goal", "-2,3", "--goal", "4,-1", "--goal", "-.5,0", "-o", "x.npz"])
    args = build_parser().parse_args(argv)
    assert args.goal == [(-2.0, 3.0), (4.0, -1.0), (-0.5, 0.0)]


def test_demo_without_data_prints_only_json_and_writes_no_video_when_json_is_asked(no_data, capsys):
    assert main(["demo", "--goal", "1.5,0", "--json", "-", "--duration", "3"]) == 0
    out, err = capsys.readouterr()
    summary = json.loads(out)  # nothing but the summary on stdout
    assert summary["ended"] in ("all_goals_reached", "fall_kept", "time_out")
    assert summary["ended"] == "time_out" or summary["simulated_seconds"] < 3
    assert "pybullet" in err and "memory bank" in err
    assert not list(no_data.iterdir())  # no demo.mp4


def test_generate_without_data_uses_the_packaged_bank_and_refuses_style_labels_clearly(no_data, capsys):
    out = no_data / "motion.npz"
    assert main(["generate", "--goal", "-2,3", "-o", str(out)]) == 0
    from hsn_sim.motion import Motion

    motion = Motion.load(out)
    assert np.linalg.norm(motion.root_positions[-1, :2] - [-2, 3]) < 0.6
    capsys.readouterr()
    assert main(["generate", "--goal", "2,0", "--style", "random", "-o", str(out)]) == 2
    err = capsys.readouterr().err
    assert "needs style labels" in err and "give a motion file as the style" in err


def test_track_v0_without_arguments_tracks_the_packaged_clips():
    import gymnasium as gym

    import hsn_sim  # noqa: F401  (registers the environments)

    env = gym.make("hsn_sim/Track-v0")
    obs, _ = env.reset(seed=0)
    assert obs.shape == env.observation_space.shape
    names = [c.name for c in env.unwrapped.library.clips]
    assert names and all(n.startswith("pybullet:humanoid3d_") for n in names)
    env.close()


def test_the_readmes_feasibility_snippet_runs():
    namespace: dict = {}
    exec(readme_block("### Feasibility metrics"), namespace)
    assert namespace["metrics"]["skate_ratio"] >= 0


def test_import_exits_nonzero_when_a_file_is_refused(tmp_path, capsys):
    from hsn_sim.data.packaged import packaged_motions
    from hsn_sim.io.export import write_motion_bvh

    folder = tmp_path / "mocap"
    folder.mkdir()
    write_motion_bvh(packaged_motions(("walk",), turns=[0.0], seconds=2)[0], folder / "good.bvh")
    (folder / "bad.bvh").write_text("HIERARCHY\nROOT a\n")
    assert main(["data", "import", str(folder), "--cache", str(tmp_path / "cache"), "--workers", "1"]) == 1
    out = capsys.readouterr().out
    assert "1 motion files" in out and "1 skipped" in out and "bad.bvh" in out


def test_packaged_policies_are_found_by_name_from_anywhere(tmp_path, monkeypatch):
    from hsn_sim.paths import packaged_or_path, policies_dir

    monkeypatch.chdir(tmp_path)
    assert packaged_or_path("policies/tracker") == policies_dir() / "tracker"
    assert packaged_or_path("tracker_controller") == policies_dir() / "tracker_controller"
    with pytest.raises(FileNotFoundError, match="packaged: .*tracker"):
        packaged_or_path("policies/nothing")


def test_max_clips_draws_across_the_library():
    from hsn_sim.envs.library import MotionLibrary

    library = MotionLibrary.packaged()
    part = library.subset(4, seed=0)
    names = [c.name for c in library.clips]
    picks = [names.index(c.name) for c in part.clips]
    assert len(picks) == 4 and picks == sorted(picks) and picks != list(range(4))
    assert [c.name for c in library.subset(4, seed=0).clips] == [c.name for c in part.clips]


def test_match_keeps_the_clips_whose_names_contain_a_text_and_refuses_one_that_names_none(tmp_path, capsys):
    from hsn_sim.envs.library import MotionLibrary

    library = MotionLibrary.packaged()  # 5 walks, then 5 runs, each turned -30, -15, +0, +15, +30 degrees
    part = library.matching(["_walk", "turn+"])  # the walks, and the runs turned +0, +15, +30 (each clip once)
    assert [c.name for c in part.clips] == [library.clips[i].name for i in (0, 1, 2, 3, 4, 7, 8, 9)]
    assert np.array_equal(part.weights, library.weights[[0, 1, 2, 3, 4, 7, 8, 9]])
    with pytest.raises(ValueError, match="no clip name contains 'moonwalk'"):
        library.matching(["_walk", "moonwalk"])
    library.save(tmp_path / "lib.npz")
    assert main(["eval", "tracker", "tracker", "--motions", str(tmp_path / "lib.npz"), "--match", "moonwalk"]) == 2
    assert "no clip name contains 'moonwalk'" in capsys.readouterr().err


@pytest.fixture(scope="module")
def short_run(tmp_path_factory):
    """A training run too short for an evaluation or a checkpoint: only the final model exists."""
    from hsn_sim.envs.library import MotionLibrary
    from hsn_sim.rl.train import TrackerConfig, train_tracker

    root = tmp_path_factory.mktemp("short")
    MotionLibrary.packaged().subset(2).save(root / "lib.npz")
    config = TrackerConfig(
        motions=str(root / "lib.npz"),
        n_envs=2,
        timesteps=256,
        n_steps=128,
        batch_size=128,
        n_epochs=1,
        net_arch=[16, 16],
        checkpoint_every=10**6,
        eval_every=10**6,
        log_folder=str(root / "runs"),
    )
    return train_tracker(config, progress_bar=False)


def test_a_short_run_exports_its_final_model_and_a_failed_export_leaves_nothing(short_run, tmp_path, capsys):
    assert not (short_run / "best_model.zip").exists()
    out = tmp_path / "policy"
    assert main(["export", "tracker", str(short_run), "-o", str(out), "--onnx"]) == 0
    assert json.loads((out / "policy.json").read_text())["source_model"] == "Track-v1.zip"
    import onnxruntime

    from hsn_sim.rl.policy import TrackerPolicy

    policy = TrackerPolicy.load(out)  # a Track-v1 policy: the ONNX graph acts as it does
    obs = np.random.default_rng(0).normal(size=(10, policy.model.observation_space.shape[0])).astype(np.float32)
    (onnx_actions,) = onnxruntime.InferenceSession(str(out / "policy.onnx")).run(None, {"obs": obs})
    assert np.abs(onnx_actions - policy.act_batch(obs)).max() <= 1e-5
    missing = tmp_path / "never"
    assert main(["export", "tracker", str(short_run), "-o", str(missing), "--checkpoint", "best"]) == 2
    assert "no best model" in capsys.readouterr().err and not missing.exists()


def test_onnx_export_matches_the_torch_policy(tmp_path):
    """The policy with its normalisation as one ONNX graph, against TrackerPolicy.act on 1,000 observations
    recorded while the policy tracks the packaged clips."""
    import shutil

    import gymnasium as gym
    import onnx
    import onnxruntime

    from hsn_sim.paths import policies_dir
    from hsn_sim.rl.policy import ONNX_OPSET, TrackerPolicy, export_onnx

    folder = tmp_path / "tracker"
    shutil.copytree(policies_dir() / "tracker", folder)
    policy = TrackerPolicy.load(folder)
    env = gym.make("hsn_sim/Track-v1", config=policy.task)  # the packaged clips, in the task it was trained for
    obs, _ = env.reset(seed=0)
    recorded = []
    while len(recorded) < 1000:
        recorded.append(obs)
        obs, _, terminated, truncated, _ = env.step(policy.act(obs))
        if terminated or truncated:
            obs, _ = env.reset()
    recorded = np.asarray(recorded, dtype=np.float32)
    path = export_onnx(folder)
    assert onnx.load(str(path)).opset_import[0].version == ONNX_OPSET
    assert json.loads((folder / "policy.json").read_text())["onnx"]["opset"] == ONNX_OPSET
    session = onnxruntime.InferenceSession(str(path), providers=["CPUExecutionProvider"])
    onnx_actions = session.run(["action"], {"obs": recorded})[0]
    torch_actions = np.stack([policy.act(o) for o in recorded])
    assert np.abs(onnx_actions - torch_actions).max() <= 1e-5
    assert np.abs(torch_actions).max() > 0.1  # the policy acts: the comparison is not of zeros
