"""Rollouts from a Ray cluster: W actors, each stepping one :class:`BatchedTrackingEnv` of N humanoids,
seen by the driver's PPO as one stable-baselines3 ``VecEnv`` of W x N environments (:class:`RayVecEnv`).

The learner, VecNormalize (observation statistics shared by every worker's samples), callbacks,
checkpoints and the run folder stay in the driver, as in a local run. Per step the driver sends each
worker one array of its N actions and gets back one array of observations, one of rewards and one
of dones, and the ``info`` dicts of the environments that ended (a few per step).

Same results as the local batched env: environment ``w * N + i`` is seeded as environment
``w * N + i`` of a local ``BatchedTrackingEnv`` of W x N, so with the same actions every transition
is bit for bit the same, provided the adaptive start sampling sees the same statistics. Workers
sample starts from statistics they do not update themselves (:class:`FrozenSampler`); the driver
records every worker's episode ends into its own :class:`StartSampler` after every step (``sampler``,
the one that checkpoints save: it evolves as a local env's sampler of all W x N would) and hands
its statistics to all workers at every reset and every ``rollout_steps`` steps (PPO's ``n_steps``:
before each rollout). A local run samples from statistics updated after every step; with
``rollout_steps`` of a few seconds of simulation the difference is small.

Faults: workers are Ray actors with ``max_restarts=-1``. At the start of each rollout every worker
sends the driver a snapshot of its environments (physics state, per-episode model parameters,
episode counters, random generator states: a few kB per environment); the driver keeps the calls
made since. When a worker dies (its process killed, its node lost), Ray starts it again, the
driver restores the snapshot into it and replays the calls since, which reproduces exactly the
steps already delivered, then repeats the step that failed. SB3's rollout buffer therefore only
ever receives complete, correct steps, the same as with no fault. Restarts are counted
(``restarts``) and logged.
"""

from __future__ import annotations

import importlib.util
import os
import sys
import time
from pathlib import Path

import numpy as np
from stable_baselines3.common.callbacks import BaseCallback

import hsn_sim
from hsn_sim.envs.tracking.config import TrackingConfig
from hsn_sim.envs.tracking.motions import ReferenceBank, StartSampler
from hsn_sim.envs.tracking.vec_env import BatchedTrackingEnv, OneObjectVecEnv, spaces

INSTALL = 'pip install -e ".[ray]"  (or: pip install "ray>=2.9")'
MAX_RECOVERIES = 5  # tries to bring back one worker for one step before the run stops
RESTART_SECONDS = 300  # the longest wait for Ray to start a dead worker again
CHUNK_BYTES = 90_000  # observations return in pieces under Ray's 100 kB limit for objects sent inline


def obs_chunks(n: int, obs_size: int) -> int:
    """Pieces a worker's step returns its (n, obs_size) float32 observations in: small objects travel
    inside Ray's reply, larger ones through the object store (about twice the cost per step)."""
    return max(1, -(-n * obs_size * 4 // CHUNK_BYTES))


def require_ray():
    """The ray module, or an error that says how to install it."""
    if importlib.util.find_spec("ray") is None:
        raise RuntimeError(f"--ray needs Ray, which is not installed; install it with: {INSTALL}")
    import ray

    return ray


def connect(address: str, **init_args):
    """Join the Ray cluster at ``address`` (``host:port`` of a ``ray start --head``), or start one on this
    machine for ``local``; an already initialised Ray is used as it is. Workers on a node where the
    driver's hsn_sim source folder exists import that one (a checkout), others their installed hsn_sim.
    ``init_args`` go to ``ray.init`` (e.g. ``num_cpus``, ``object_store_memory`` for a local one)."""
    ray = require_ray()
    if not ray.is_initialized():
        source = str(Path(hsn_sim.__file__).resolve().parent.parent)
        path = os.pathsep.join(p for p in (source, os.environ.get("PYTHONPATH")) if p)
        ray.init(
            address=None if address == "local" else address,
            runtime_env={"env_vars": {"PYTHONPATH": path}},
            include_dashboard=False,
            logging_level="WARNING",
            **init_args,
        )
    return ray


class FrozenSampler(StartSampler):
    """A worker's start sampler: it samples from the statistics it was last given and keeps its
    episode ends (``take``) for the driver instead of learning from them."""

    def __init__(self, *args, **kwargs):
        super().__init__(*args, **kwargs)
        self.pending: list[tuple[int, int, int, bool]] = []

    def record(self, episodes) -> None:
        self.pending.extend(episodes)

    def take(self) -> list[tuple[int, int, int, bool]]:
        ended, self.pending = self.pending, []
        return ended


def freeze_sampling(env: BatchedTrackingEnv) -> FrozenSampler:
    """Give ``env`` a :class:`FrozenSampler` (its statistics start empty, as a new sampler's)."""
    b = env.batch
    b.sampler = FrozenSampler(b.bank, env.config.sampling, env.config.physics.control_hz)
    return b.sampler


class EnvWorker:
    """One Ray actor: a BatchedTrackingEnv of ``n`` environments with a frozen start sampler."""

    def __init__(self, bank: ReferenceBank, n: int, config: dict, threads: int):
        self.env = BatchedTrackingEnv(bank, n, TrackingConfig.from_dict(config), threads)
        self.sampler = freeze_sampling(self.env)

    def where(self) -> tuple[int, str]:
        """(process id, Ray node id)."""
        import ray

        return os.getpid(), ray.get_runtime_context().get_node_id()

    def spaces(self):
        return self.env.observation_space, self.env.action_space

    def reset(self, sampling: dict, seed: int | None, options: list) -> np.ndarray:
        self.sampler.load_state(sampling)
        if seed is not None:
            self.env.seed(seed)
        self.env.set_options(options)
        return self.env.reset()

    def step(self, actions: np.ndarray) -> tuple:
        """(rewards, dones, infos of the ended envs by index, episode ends), then the observations in
        :func:`obs_chunks` pieces."""
        obs, rewards, dones, infos = self.env.step(actions)
        ended = {int(i): infos[i] for i in np.flatnonzero(dones)}
        return ((rewards, dones, ended, self.sampler.take()), *np.array_split(obs, obs_chunks(*obs.shape)))

    def snapshot(self, sampling: dict) -> dict:
        """Load the statistics of the rollout that starts, and return what restores this moment."""
        self.sampler.load_state(sampling)
        b = self.env.batch
        return {
            "sampling": self.sampler.state(),
            "envs": [b.save_state(i) for i in range(b.n)],
            "friction": np.array([m.geom_friction[b.floor] for m in b.models]),
            "mass": np.array([m.body_mass for m in b.models]),
            "inertia": np.array([m.body_inertia for m in b.models]),
            "counters": {k: getattr(b, k).copy() for k in ("start_frame", "steps", "next_push")},
            "physics_error": list(b.physics_error),
            "rngs": [r.bit_generator.state for r in b.rngs],
        }

    def replay(self, snapshot: dict | None, calls: list[tuple]) -> None:
        """Restore ``snapshot`` (None: this fresh actor's own state is the start) and repeat ``calls``."""
        if snapshot is not None:
            b = self.env.batch
            self.sampler.load_state(snapshot["sampling"])
            for i in range(b.n):
                m = b.models[i]
                m.geom_friction[b.floor] = snapshot["friction"][i]
                m.body_mass[:] = snapshot["mass"][i]
                m.body_inertia[:] = snapshot["inertia"][i]
                b.restore_state(i, snapshot["envs"][i])
                b.rngs[i] = np.random.Generator(np.random.PCG64())
                b.rngs[i].bit_generator.state = snapshot["rngs"][i]
            for key, value in snapshot["counters"].items():
                getattr(b, key)[:] = value
            b.physics_error[:] = snapshot["physics_error"]
        for name, *args in calls:
            getattr(self, name)(*args)
        self.sampler.take()  # these episode ends reached the driver before the fault


class RayVecEnv(OneObjectVecEnv):
    """``workers`` Ray actors of ``n_envs`` environments each, as one VecEnv of ``workers * n_envs``.

    Ray must be initialised (:func:`connect`). Each actor asks Ray for ``threads`` CPUs (its
    physics threads), so Ray places as many workers on a node as it has cores for."""

    def __init__(
        self,
        bank: ReferenceBank,
        config: TrackingConfig,
        workers: int,
        n_envs: int,
        threads: int = 1,
        rollout_steps: int = 64,
    ):
        ray = require_ray()
        if not ray.is_initialized():
            raise RuntimeError("Ray is not initialised: call hsn_sim.rl.ray_env.connect(address) first")
        if workers < 1 or n_envs < 1 or rollout_steps < 1:
            raise ValueError(f"workers, n_envs and rollout_steps must be >= 1, got {workers}, {n_envs}, {rollout_steps}")
        self.ray = ray
        self.n_workers, self.n_per_worker, self.rollout_steps = workers, n_envs, rollout_steps
        self.config = config
        self.names = bank.names
        self.sampler = StartSampler(bank, config.sampling, config.physics.control_hz)
        actor = ray.remote(num_cpus=threads, max_restarts=-1, max_task_retries=0)(EnvWorker)
        self._bank = ray.put(bank)  # held: a restarted worker is built from it again
        self.workers = [actor.remote(self._bank, n_envs, config.to_dict(), threads) for _ in range(workers)]
        obs_space, act_space = spaces(config)
        for w, (o, a) in enumerate(ray.get([worker.spaces.remote() for worker in self.workers])):
            if o != obs_space or a != act_space:
                raise RuntimeError(
                    f"Ray worker {w} observes {o} and acts in {a}, the driver expects {obs_space} and {act_space}: "
                    "install the same hsn_sim on every node"
                )
        self.render_mode = None
        super().__init__(workers * n_envs, obs_space, act_space)
        self.restarts = 0
        self._chunks = obs_chunks(n_envs, obs_space.shape[0])
        self._where = self.where()
        self._steps = 0  # steps since the last reset
        self._snapshots: list[dict | None] = [None] * workers
        self._calls: list[list[tuple]] = [[] for _ in range(workers)]  # per worker, since its snapshot
        self._pending: list[tuple] = []

    def _part(self, w: int) -> slice:
        return slice(w * self.n_per_worker, (w + 1) * self.n_per_worker)

    # --- calls with recovery ---
    def _submit(self, w: int, calls: list[tuple]) -> list[list]:
        refs = []
        for name, *args in calls:
            method = getattr(self.workers[w], name)
            if name == "step":
                refs.append(method.options(num_returns=1 + self._chunks).remote(*args))
            else:
                refs.append([method.remote(*args)])
        return refs

    def _run(self, calls_per_worker: list[list[tuple]]) -> list:
        """Each worker's calls, all submitted before any is awaited; returns each worker's last result.
        A ``snapshot`` call makes its result the worker's restore point."""
        refs = [self._submit(w, calls) for w, calls in enumerate(calls_per_worker)]
        return [self._collect(w, calls, refs[w]) for w, calls in enumerate(calls_per_worker)]

    def _collect(self, w: int, calls: list[tuple], refs: list):
        from ray.exceptions import RayActorError

        error: Exception | None = None
        for attempt in range(MAX_RECOVERIES + 1):
            try:
                if attempt:  # Ray restarts the actor; bring it to where it was when the calls were made
                    self._restarted(w, error)
                    self.ray.get(self.workers[w].replay.remote(self._snapshots[w], self._calls[w]))
                    refs = self._submit(w, calls)
                results = [self.ray.get(r) for r in refs]
                break
            except RayActorError as exc:
                error = exc
        else:
            raise RuntimeError(f"Ray worker {w} failed {MAX_RECOVERIES + 1} times on the same step") from error
        for (name, *args), result in zip(calls, results, strict=True):
            if name == "snapshot":
                self._snapshots[w], self._calls[w] = result[0], []
            else:
                self._calls[w].append((name, *args))
        if calls[-1][0] == "step":
            (rewards, dones, ended, episodes), *obs = results[-1]
            return np.concatenate(obs), rewards, dones, ended, episodes
        return results[-1][0]

    def _restarted(self, w: int, error: Exception) -> None:
        """Wait until Ray has started worker w again; count and log the restart."""
        from ray.exceptions import ActorUnavailableError

        deadline = time.monotonic() + RESTART_SECONDS
        while True:
            try:
                pid, node = self.ray.get(self.workers[w].where.remote())
                break
            except ActorUnavailableError:  # still restarting
                if time.monotonic() > deadline:
                    raise RuntimeError(f"Ray worker {w} did not come back within {RESTART_SECONDS} s") from error
                time.sleep(0.2)
        if pid != self._where[w][0]:
            self.restarts += 1
        self._where[w] = (pid, node)
        print(
            f"{time.strftime('%H:%M:%S')} Ray worker {w} failed ({type(error).__name__}); restarted as process {pid} "
            f"(restarts so far: {self.restarts}); replaying {len(self._calls[w])} call(s) since its snapshot",
            file=sys.stderr,
            flush=True,
        )

    # --- VecEnv ---
    def reset(self) -> np.ndarray:
        sampling = self.sampler.state()
        seeds = self._seeds
        calls = [[("reset", sampling, seeds[w * self.n_per_worker], self._options[self._part(w)])] for w in range(self.n_workers)]
        obs = np.concatenate(self._run(calls))
        self._reset_seeds()
        self._reset_options()
        self._steps = 0
        return obs

    def step_async(self, actions: np.ndarray) -> None:
        actions = np.asarray(actions)
        snapshot = []
        if self._steps % self.rollout_steps == 0:  # a rollout starts: merged statistics, restore points
            snapshot = [("snapshot", self.sampler.state())]
        self._pending = [snapshot + [("step", actions[self._part(w)].copy())] for w in range(self.n_workers)]

    def step_wait(self):
        results = self._run(self._pending)
        self._steps += 1
        obs = np.concatenate([r[0] for r in results])
        rewards = np.concatenate([r[1] for r in results])
        dones = np.concatenate([r[2] for r in results])
        infos: list[dict] = [{} for _ in range(self.num_envs)]
        for w, (_, _, _, ended, _) in enumerate(results):
            for i, info in ended.items():
                infos[w * self.n_per_worker + i] = info
        self.sampler.record([episode for r in results for episode in r[4]])  # as a local env of all of them
        return obs, rewards, dones, infos

    def where(self) -> list[tuple[int, str]]:
        """(process id, Ray node id) of each worker."""
        return self.ray.get([worker.where.remote() for worker in self.workers])

    def close(self) -> None:
        for worker in self.workers:
            self.ray.kill(worker)
        self.workers = []


def ray_vec_env(library, config, seed: int) -> RayVecEnv:
    """A training run's RayVecEnv (``config``: a :class:`~hsn_sim.rl.train.TrackerConfig` with ``ray``):
    ``ray_workers`` actors of ``n_envs`` environments, one core and one physics thread each, seeded
    as a local batched env of all of them would be, the start statistics merged before each rollout."""
    connect(config.ray)
    task = config.tracking
    bank = ReferenceBank(library, task.physics.control_hz)
    env = RayVecEnv(bank, task, config.ray_workers, config.n_envs, threads=1, rollout_steps=config.n_steps)
    env.seed(seed)
    return env


class RestartCount(BaseCallback):
    """The Ray workers' restarts so far as ``ray/worker_restarts``, logged with every rollout."""

    def _on_step(self) -> bool:
        return True

    def _on_rollout_end(self) -> None:
        envs = self.training_env
        while hasattr(envs, "venv"):
            envs = envs.venv
        self.logger.record("ray/worker_restarts", envs.restarts)
