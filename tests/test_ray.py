"""Rollouts on a real two-node Ray cluster on this machine (ray.cluster_utils.Cluster, one CPU and a
small object store per node): the transitions of W workers of N environments equal a local batched
env of W x N, also when a worker's process is killed mid-rollout; PPO trains across both nodes and
goes on through a killed worker; without Ray the option is refused with the install command."""

from __future__ import annotations

import dataclasses
import os
import signal

import numpy as np
import pytest
import ray
import yaml
from ray.cluster_utils import Cluster

from hsn_sim.envs.tracking import BatchedTrackingEnv, TrackingConfig
from hsn_sim.envs.tracking.motions import ReferenceBank, StartSampler
from hsn_sim.envs.tracking.references import packaged_library
from hsn_sim.rl import ray_env
from hsn_sim.rl.ray_env import RayVecEnv, freeze_sampling

STORE = 200 * 2**20  # object store per node
CONFIG = dataclasses.replace(TrackingConfig(), episode_seconds=12 / 30)  # adaptive sampling on; episodes end often
W, N, SEED, ROLLOUT = 2, 3, 5, 8


@pytest.fixture(scope="module")
def cluster():
    nodes = Cluster(initialize_head=True, head_node_args={"num_cpus": 1, "object_store_memory": STORE})
    try:
        nodes.add_node(num_cpus=1, object_store_memory=STORE)
        nodes.wait_for_nodes()
        ray_env.connect(nodes.address)
        yield nodes
    finally:
        ray.shutdown()
        nodes.shutdown()


@pytest.fixture(scope="module")
def bank():
    return ReferenceBank(packaged_library(), CONFIG.physics.control_hz)


def same_step(local, remote):
    for a, b in zip(local[:3], remote[:3], strict=True):
        assert a.dtype == b.dtype and np.array_equal(a, b)
    for i, (a, b) in enumerate(zip(local[3], remote[3], strict=True)):
        assert a.keys() == b.keys(), i
        for key in a:
            assert np.array_equal(a[key], b[key]), (i, key)


def compare_with_local(bank, kill_at: int | None):
    """Steps a RayVecEnv and a local BatchedTrackingEnv side by side with the same random actions, the
    local env's start statistics kept and handed out the driver's way; kills worker 1 after
    step ``kill_at``. Returns the Ray env and the number of episode ends compared."""
    local = BatchedTrackingEnv(bank, W * N, CONFIG, threads=1)
    frozen, merged = freeze_sampling(local), StartSampler(bank, CONFIG.sampling, CONFIG.physics.control_hz)

    def merge():  # the driver's way: the statistics of every step, handed out before each rollout
        frozen.load_state(merged.state())

    remote = RayVecEnv(bank, CONFIG, W, N, rollout_steps=ROLLOUT)
    try:
        nodes = {node for _, node in remote.where()}
        assert len(nodes) == 2  # one worker on each node
        local.seed(SEED)
        remote.seed(SEED)
        merge()
        assert np.array_equal(local.reset(), remote.reset())
        rng, ends = np.random.default_rng(1), 0
        for t in range(3 * ROLLOUT):
            if t % ROLLOUT == 0:
                merge()
            if t == kill_at:
                pid = remote.where()[1][0]
                os.kill(pid, signal.SIGKILL)
            actions = rng.uniform(-1.0, 1.0, (W * N, 35)).astype(np.float32)
            out = remote.step(actions)
            same_step(local.step(actions), out)
            merged.record(frozen.take())
            ends += int(out[2].sum())
        assert np.array_equal(merged.failures, remote.sampler.failures) and merged.failures.sum() > 0
        assert not np.array_equal(merged.probabilities(), merged.base)  # the statistics steered the starts
        if kill_at is not None:
            assert remote.where()[1][0] != pid  # a new process
        return remote, ends
    finally:
        remote.close()
        local.close()


def test_transitions_equal_the_local_batched_env(cluster, bank):
    remote, ends = compare_with_local(bank, kill_at=None)
    assert ends >= 6 and remote.restarts == 0


def test_worker_killed_mid_rollout_is_restarted_and_its_part_collected_again(cluster, bank, capsys):
    remote, ends = compare_with_local(bank, kill_at=ROLLOUT + 3)
    assert ends >= 6 and remote.restarts == 1
    assert "Ray worker 1 failed" in capsys.readouterr().err


def test_training_across_both_nodes_goes_on_through_a_killed_worker(cluster, bank, tmp_path):
    from stable_baselines3.common.callbacks import BaseCallback
    from stable_baselines3.common.vec_env import VecMonitor, VecNormalize

    from hsn_sim.rl.train import TrackerConfig, new_model

    config = TrackerConfig(motions="", n_envs=N, ray=cluster.address, ray_workers=W, n_steps=ROLLOUT, batch_size=24)
    config.net_arch = [16]
    envs = RayVecEnv(bank, CONFIG, W, N, rollout_steps=ROLLOUT)
    envs.seed(0)

    class KillOnce(BaseCallback):
        killed = None

        def _on_step(self) -> bool:
            if self.n_calls == ROLLOUT + 3:
                KillOnce.killed = envs.where()[0][0]
                os.kill(KillOnce.killed, signal.SIGKILL)
            return True

    try:
        model = new_model(VecNormalize(VecMonitor(envs), norm_reward=False), config, tmp_path)
        before = [p.detach().clone() for p in model.policy.parameters()]
        model.learn(3 * ROLLOUT * W * N, callback=KillOnce())
        assert model.num_timesteps == 3 * ROLLOUT * W * N
        assert envs.restarts == 1 and envs.where()[0][0] != KillOnce.killed
        assert any(not np.array_equal(a, b.detach()) for a, b in zip(before, model.policy.parameters(), strict=True))
    finally:
        envs.close()


def test_train_tracker_runs_on_the_cluster_and_resumes(cluster, tmp_path):
    """The CLI's library function with ``ray``: the run folder and checkpoints as a local run's, and
    ``--resume`` continuing it."""
    from hsn_sim.rl.train import TrackerConfig, train_tracker

    packaged_library().save(tmp_path / "lib.npz")
    config = TrackerConfig(
        motions=str(tmp_path / "lib.npz"),
        n_envs=2,
        ray=cluster.address,
        ray_workers=2,
        n_steps=16,
        batch_size=32,
        n_epochs=1,
        net_arch=[16],
        timesteps=64,
        checkpoint_every=64,
        eval_every=64,
        validation_clips=1,
        log_folder=str(tmp_path / "runs"),
        task=CONFIG.to_dict(),
    )
    run = train_tracker(config, progress_bar=False)
    for name in ("Track-v1.zip", "vecnormalize.pkl", "validation.csv", "checkpoints/rl_model_64_steps.zip"):
        assert (run / name).is_file(), name
    saved = yaml.safe_load((run / "config.yml").read_text())
    assert saved["ray"] == cluster.address and saved["ray_workers"] == 2
    with np.load(run / "checkpoints" / "rl_model_sampling_64_steps.npz") as f:
        assert f["attempts"].sum() > 0  # every worker's episode ends reached the driver's statistics
    train_tracker(config, resume=str(run), progress_bar=False, timesteps=128)
    assert (run / "checkpoints" / "rl_model_128_steps.zip").is_file()
    assert [r.split(",")[0] for r in (run / "validation.csv").read_text().splitlines()[1:]] == ["64", "128"]


def test_without_ray_the_option_is_refused_with_the_install_command(monkeypatch):
    import importlib.util

    from hsn_sim.rl.train import TrackerConfig

    real = importlib.util.find_spec
    monkeypatch.setattr(importlib.util, "find_spec", lambda name, *a: None if name == "ray" else real(name, *a))
    with pytest.raises(RuntimeError, match=r'pip install -e "\.\[ray\]"'):
        TrackerConfig(motions="x.npz", ray="local", ray_workers=2)
