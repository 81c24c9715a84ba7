"""Vectorised rollouts with one SUMO per worker process, surviving crashed workers.

libsumo runs one simulation per process, so parallel envs need processes. Gymnasium's
`AsyncVectorEnv` loses the whole run when a worker dies; `SumoVectorEnv` instead restarts a dead
(segfaulted, killed, hung) worker, resets its env and reports the cut episode as truncated with
`info["worker_restarted"] = True`. Autoreset is `SAME_STEP`: a finished episode's last observation
and info are in `info["final_obs"]` / `info["final_info"]` and the returned observation starts the next.
"""

from __future__ import annotations

import multiprocessing as mp
import traceback
from collections.abc import Callable
from typing import Any

import gymnasium as gym
import numpy as np
from gymnasium.vector import AutoresetMode, VectorEnv
from gymnasium.vector.utils import batch_space

from .workers import WorkerProcess

_STEP_TIMEOUT_S = 300.0


def _make_env(env_kwargs: dict) -> gym.Env:
    from .driving_env import ScenarioDrivingEnv

    return ScenarioDrivingEnv(**env_kwargs)


def _worker(conn, env_fn: Callable[[], gym.Env]) -> None:
    env = env_fn()
    try:
        while True:
            cmd, arg = conn.recv()
            if cmd == "reset":
                conn.send(("ok", env.reset(seed=arg[0], options=arg[1])))
            elif cmd == "step":
                obs, reward, terminated, truncated, info = env.step(arg)
                if terminated or truncated:
                    info = dict(info, final_obs=obs, final_info=dict(info))
                    obs, reset_info = env.reset()
                    info["reset_info"] = reset_info
                conn.send(("ok", (obs, reward, terminated, truncated, info)))
            elif cmd == "call":
                conn.send(("ok", getattr(env.unwrapped, arg)))
            elif cmd == "close":
                conn.send(("ok", None))
                break
    except (EOFError, KeyboardInterrupt):
        pass
    except Exception:  # report, then die: the parent restarts this worker
        try:
            conn.send(("error", traceback.format_exc(limit=5)))
        except OSError:
            pass
    finally:
        env.close()


class SumoVectorEnv(VectorEnv):
    """`num_envs` envs in worker processes (spawned: no libsumo state is ever forked)."""

    def __init__(self, env_fns: list[Callable[[], gym.Env]], seed: int = 0, context: str = "spawn",
                 step_timeout_s: float = _STEP_TIMEOUT_S) -> None:
        self.env_fns = env_fns
        self.num_envs = len(env_fns)
        self.base_seed = int(seed)
        self.step_timeout_s = float(step_timeout_s)
        self._ctx = mp.get_context(context)
        self.metadata = {"autoreset_mode": AutoresetMode.SAME_STEP}
        probe = env_fns[0]  # spaces without starting SUMO: the env starts it on reset only
        env = probe()
        self.single_observation_space = env.observation_space
        self.single_action_space = env.action_space
        env.close()
        self.observation_space = batch_space(self.single_observation_space, self.num_envs)
        self.action_space = batch_space(self.single_action_space, self.num_envs)
        self.restarts = 0
        self.restart_log: list[str] = []
        self._last_obs = np.zeros((self.num_envs,) + self.single_observation_space.shape, np.float32)
        self._workers = [WorkerProcess(_worker, fn, i, self._ctx) for i, fn in enumerate(env_fns)]
        self.closed = False

    def _recv(self, i: int) -> tuple[bool, Any]:
        return self._workers[i].recv(self.step_timeout_s)

    def _restart(self, i: int, why: str) -> tuple[np.ndarray, dict]:
        """Replace worker i and start a fresh episode there (seeded from the restart count)."""
        self.restarts += 1
        self.restart_log.append(why)
        self._workers[i].restart()
        seed = self.base_seed + i + 100_003 * self.restarts
        self._workers[i].send(("reset", (seed, None)))
        ok, payload = self._recv(i)
        if not ok:
            raise RuntimeError(f"worker {i} failed again right after a restart: {payload}")
        return payload

    def reset(self, *, seed: int | list[int] | None = None, options: dict | None = None
              ) -> tuple[np.ndarray, dict]:
        if seed is None:
            seeds = [None] * self.num_envs
        elif isinstance(seed, int):
            seeds = [seed + i for i in range(self.num_envs)]
        else:
            seeds = list(seed)
        for i in range(self.num_envs):
            self._workers[i].send(("reset", (seeds[i], options)))
        infos: dict = {}
        for i in range(self.num_envs):
            ok, payload = self._recv(i)
            if not ok:
                payload = self._restart(i, payload)
            obs, info = payload
            self._last_obs[i] = obs
            infos = self._add_info(infos, info, i)
        return self._last_obs.copy(), infos

    def step(self, actions: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray, dict]:
        actions = np.asarray(actions, dtype=np.float32).reshape((self.num_envs,) + self.single_action_space.shape)
        sent = [w.send(("step", actions[i])) for i, w in enumerate(self._workers)]
        rewards = np.zeros(self.num_envs)
        terminated = np.zeros(self.num_envs, dtype=bool)
        truncated = np.zeros(self.num_envs, dtype=bool)
        infos: dict = {}
        for i in range(self.num_envs):
            ok, payload = self._recv(i) if sent[i] else (False, f"worker {i} pipe broken")
            if ok:
                obs, reward, term, trunc, info = payload
            else:
                final_obs = self._last_obs[i].copy()
                obs, reset_info = self._restart(i, payload)
                reward, term, trunc = 0.0, False, True
                cut = {"cost": 0.0, "worker_restarted": True, "worker_error": payload}
                info = dict(cut, final_obs=final_obs, final_info=dict(cut), reset_info=reset_info)
            self._last_obs[i] = obs
            rewards[i], terminated[i], truncated[i] = reward, term, trunc
            infos = self._add_info(infos, info, i)
        return self._last_obs.copy(), rewards, terminated, truncated, infos

    def worker_pids(self) -> list[int]:
        return [w.pid for w in self._workers]

    def close_extras(self, **kwargs: Any) -> None:
        for worker in self._workers:
            worker.close()


class _EnvFactory:
    """Picklable env constructor for spawned workers."""

    def __init__(self, env_kwargs: dict) -> None:
        self.env_kwargs = dict(env_kwargs)

    def __call__(self) -> gym.Env:
        return _make_env(self.env_kwargs)


def env_factory(env_kwargs: dict) -> Callable[[], gym.Env]:
    """A picklable constructor of `ScenarioDrivingEnv(**env_kwargs)` for spawned worker processes."""
    return _EnvFactory(env_kwargs)


def make_vector_env(env_kwargs: dict, num_envs: int, seed: int, asynchronous: bool | None = None) -> VectorEnv:
    """A Gymnasium VectorEnv of `ScenarioDrivingEnv(**env_kwargs)`; autoreset mode SAME_STEP.

    `asynchronous=None` means: worker processes when `num_envs > 1`. In-process (synchronous) mode
    holds a single env only, as libsumo runs one simulation per process.
    """
    if num_envs < 1:
        raise ValueError(f"num_envs: must be >= 1, got {num_envs}")
    if asynchronous is None:
        asynchronous = num_envs > 1
    if not asynchronous:
        if num_envs != 1:
            raise ValueError("num_envs: libsumo runs one SUMO per process; use asynchronous=True for num_envs > 1")
        env = gym.vector.SyncVectorEnv([_EnvFactory(env_kwargs)], autoreset_mode=AutoresetMode.SAME_STEP)
        env.reset(seed=seed)
        return env
    vec = SumoVectorEnv([_EnvFactory(env_kwargs) for _ in range(num_envs)], seed=seed)
    vec.reset(seed=seed)
    return vec
