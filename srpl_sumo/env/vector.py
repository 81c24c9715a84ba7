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
from typing import Any, Callable

import gymnasium as gym
import numpy as np
from gymnasium.vector import AutoresetMode, VectorEnv
from gymnasium.vector.utils import batch_space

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
        self._procs: list[Any] = [None] * self.num_envs
        self._conns: list[Any] = [None] * self.num_envs
        self._seeds_used = [0] * self.num_envs
        self._last_obs = np.zeros((self.num_envs,) + self.single_observation_space.shape, np.float32)
        for i in range(self.num_envs):
            self._spawn(i)
        self.closed = False

    def _spawn(self, i: int) -> None:
        parent, child = self._ctx.Pipe()
        proc = self._ctx.Process(target=_worker, args=(child, self.env_fns[i]), daemon=True,
                                 name=f"srpl-sumo-env-{i}")
        proc.start()
        child.close()
        self._procs[i], self._conns[i] = proc, parent

    def _recv(self, i: int) -> tuple[bool, Any]:
        conn, proc = self._conns[i], self._procs[i]
        try:
            if not conn.poll(self.step_timeout_s):
                return False, f"worker {i} (pid {proc.pid}) did not answer within {self.step_timeout_s:.0f} s"
            status, payload = conn.recv()
        except (EOFError, OSError, ConnectionError):
            proc.join(timeout=1.0)
            return False, f"worker {i} (pid {proc.pid}) died (exit code {proc.exitcode})"
        if status == "error":
            return False, f"worker {i} raised: {payload.strip().splitlines()[-1]}"
        return True, payload

    def _restart(self, i: int, why: str) -> tuple[np.ndarray, dict]:
        """Replace worker i and start a fresh episode there (seeded from the restart count)."""
        self.restarts += 1
        self.restart_log.append(why)
        proc = self._procs[i]
        if proc.is_alive():
            proc.kill()
        proc.join(timeout=5.0)
        self._conns[i].close()
        self._spawn(i)
        seed = self.base_seed + i + 100_003 * self.restarts
        self._conns[i].send(("reset", (seed, None)))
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
            self._conns[i].send(("reset", (seeds[i], options)))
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
        sent = []
        for i in range(self.num_envs):
            try:
                self._conns[i].send(("step", actions[i]))
                sent.append(True)
            except (OSError, ConnectionError):
                sent.append(False)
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
        return [p.pid for p in self._procs if p is not None]

    def close_extras(self, **kwargs: Any) -> None:
        for i in range(self.num_envs):
            try:
                self._conns[i].send(("close", None))
            except (OSError, ConnectionError):
                pass
        for i in range(self.num_envs):
            proc = self._procs[i]
            proc.join(timeout=10.0)
            if proc.is_alive():
                proc.kill()
                proc.join(timeout=5.0)
            self._conns[i].close()


class _EnvFactory:
    """Picklable env constructor for spawned workers."""

    def __init__(self, env_kwargs: dict) -> None:
        self.env_kwargs = dict(env_kwargs)

    def __call__(self) -> gym.Env:
        return _make_env(self.env_kwargs)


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
