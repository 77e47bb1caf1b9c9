"""scripts/start_lag.py: how far behind its reference the character is early in an episode."""

from __future__ import annotations

import numpy as np

from hsn_sim.envs.tracking.references import standing_pose
from hsn_sim.sim.recording import Recording
from tests.scripts import load_script


def _recording(reference_x: np.ndarray, sim_x: np.ndarray, yaw: float, success: bool) -> Recording:
    """The standing pose moved along the ground direction ``yaw`` by the given distances."""
    pose = standing_pose()
    direction = np.array([np.cos(yaw), np.sin(yaw)])
    quat = np.array([np.cos(yaw / 2), 0.0, 0.0, np.sin(yaw / 2)])  # the pelvis turned by yaw about z

    def along(x):
        q = np.repeat(pose[None], len(x), axis=0)
        q[:, :2] = x[:, None] * direction
        q[:, 3:7] = quat
        return q

    return Recording(
        qpos=along(sim_x),
        reference_qpos=along(reference_x),
        reference_positions=np.zeros((len(sim_x), 21, 3)),
        fps=30.0,
        provenance={"success": success},
    )


def test_the_lag_is_read_along_the_references_heading(tmp_path, capsys):
    script = load_script("start_lag")
    frames = np.arange(60)
    reference = frames / 30.0  # 1 m/s from frame 0
    standing_still = np.zeros(60)
    rec = _recording(reference, standing_still, yaw=np.pi / 2, success=False)
    lag = script.episode_lag(rec, threshold=0.15, frame=45)
    assert lag["first_frame_past_threshold"] == 5  # 5/30 = 0.167 m > 0.15 m; 4/30 = 0.133 m is not
    np.testing.assert_allclose(lag["along_heading_m"], -45 / 30.0, atol=1e-6)  # 1.5 m behind, facing +y
    ahead = script.episode_lag(_recording(reference, reference + 0.1, yaw=0.3, success=True), 0.15, 45)
    assert ahead["first_frame_past_threshold"] is None
    np.testing.assert_allclose(ahead["along_heading_m"], 0.1, atol=1e-6)
    short = script.episode_lag(_recording(reference[:20], standing_still[:20], 0.0, False), 0.15, 45)
    np.testing.assert_allclose(short["along_heading_m"], -19 / 30.0, atol=1e-6)  # read at its last frame

    rec.save(tmp_path / "a.npz")
    _recording(reference, reference + 0.1, yaw=0.3, success=True).save(tmp_path / "b.npz")
    script.main([str(tmp_path), "--json", str(tmp_path / "lag.json")])
    out = capsys.readouterr().out
    assert "episodes: 2" in out and "past_0.15_m_before_frame_40: 1" in out and "failures_past_it_early: 1" in out
    assert (tmp_path / "lag.json").is_file()
