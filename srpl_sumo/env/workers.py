"""Envs that each run whole jobs on their own, one SUMO per worker process, surviving crashed workers.

The lockstep vector env (`make_vector_env`) pays a pipe round trip per step and waits for the slowest
worker on every step, so one worker's reset stalls the other. Training does not need lockstep: each
worker can collect a whole rollout segment with a frozen copy of the policy. `EnvWorkers.run(fn, jobs)`
sends job i to env i, runs `fn(env, job, attempt)` there and returns the results in env order; the
parent only waits. A worker that dies (segfault, kill, hang) or raises is restarted and its job run
again with `attempt=1` (the job function decides what that changes, e.g. the seed); a second failure
of the same job ends the run with a one-line error. With `in_process=True` the jobs run one after the
other in this process (one env, or envs that reset at the start of every job).
"""

from __future__ import annotations

import contextlib
import multiprocessing as mp
import os
import time
import traceback
from collections.abc import Callable, Iterator, Sequence
from typing import Any

import gymnasium as gym

JobFn = Callable[[gym.Env, Any, int], Any]
"""fn(env, job, attempt) -> result; module-level, so that spawned workers can import it."""

DEFAULT_JOB_TIMEOUT_S = 1800.0
_THREAD_VARS = ("OMP_NUM_THREADS", "OPENBLAS_NUM_THREADS", "MKL_NUM_THREADS")


@contextlib.contextmanager
def single_threaded_children() -> Iterator[None]:
    """Processes started inside get one BLAS/OpenMP thread: a worker is one env on one core, and N workers
    with default pools would start N x cores threads. On the 2-core machine the measured effect is within
    its noise (`benchmarks/perf/bench_env.py`, rows "EnvWorkers" and "EnvWorkers, default BLAS threads"; figures
    in DESIGN.md), so this is a precaution, not a speed-up."""
    saved = {k: os.environ.get(k) for k in _THREAD_VARS}
    os.environ.update({k: "1" for k in _THREAD_VARS})
    try:
        yield
    finally:
        for k, v in saved.items():
            if v is None:
                os.environ.pop(k, None)
            else:
                os.environ[k] = v


def _worker(conn, env_fn: Callable[[], gym.Env]) -> None:
    env = None
    try:
        env = env_fn()
        while True:
            cmd, arg = conn.recv()
            if cmd == "run":
                fn, job, attempt = arg
                try:
                    conn.send(("ok", fn(env, job, attempt)))
                except Exception:  # report, then die: the parent restarts this worker
                    conn.send(("error", traceback.format_exc(limit=8)))
                    break
            elif cmd == "close":
                conn.send(("ok", None))
                break
    except (EOFError, KeyboardInterrupt, BrokenPipeError):
        pass
    finally:
        if env is not None:
            env.close()


class WorkerProcess:
    """One spawned process serving an env over a pipe: start, send, receive within a time, kill and respawn.

    `target(conn, env_fn)` is the worker loop; it answers ("ok", payload) or ("error", traceback).
    """

    def __init__(self, target: Callable, env_fn: Callable[[], gym.Env], index: int, ctx: Any,
                 single_threaded: bool = True) -> None:
        self.target, self.env_fn, self.index, self.ctx = target, env_fn, index, ctx
        self.single_threaded = single_threaded
        self.proc: Any = None
        self.conn: Any = None
        self.start()

    @property
    def pid(self) -> int:
        return self.proc.pid

    def start(self) -> None:
        parent, child = self.ctx.Pipe()
        proc = self.ctx.Process(target=self.target, args=(child, self.env_fn), daemon=True,
                                name=f"srpl-sumo-worker-{self.index}")
        with single_threaded_children() if self.single_threaded else contextlib.nullcontext():
            proc.start()
        child.close()
        self.proc, self.conn = proc, parent

    def send(self, msg: tuple) -> bool:
        try:
            self.conn.send(msg)
            return True
        except (OSError, ConnectionError):
            return False

    def recv(self, timeout_s: float) -> tuple[bool, Any]:
        """(True, payload), or (False, one line saying why: timeout, death, or the exception raised)."""
        i, proc = self.index, self.proc
        try:
            if not self.conn.poll(max(timeout_s, 0.0)):
                return False, f"worker {i} (pid {proc.pid}) did not answer within {timeout_s:.0f} s"
            status, payload = self.conn.recv()
        except (EOFError, OSError, ConnectionError):
            proc.join(timeout=1.0)
            return False, f"worker {i} (pid {proc.pid}) died (exit code {proc.exitcode})"
        if status == "error":
            return False, f"worker {i} raised: {payload.strip().splitlines()[-1]}"
        return True, payload

    def restart(self) -> None:
        if self.proc.is_alive():
            self.proc.kill()
        self.proc.join(timeout=5.0)
        self.conn.close()
        self.start()

    def close(self) -> None:
        self.send(("close", None))
        self.proc.join(timeout=10.0)
        if self.proc.is_alive():
            self.proc.kill()
            self.proc.join(timeout=5.0)
        self.conn.close()


class EnvWorkers:
    """`len(env_fns)` envs, each in its own spawned process (never forked: no libsumo state is copied).

    `single_threaded=False` leaves the workers numpy's default BLAS thread pools (a benchmark baseline).
    """

    def __init__(self, env_fns: Sequence[Callable[[], gym.Env]], in_process: bool = False,
                 job_timeout_s: float = DEFAULT_JOB_TIMEOUT_S, context: str = "spawn",
                 single_threaded: bool = True) -> None:
        if not env_fns:
            raise ValueError("env_fns: at least one env constructor is needed")
        self.env_fns = list(env_fns)
        self.num_envs = len(self.env_fns)
        self.in_process = bool(in_process)
        self.job_timeout_s = float(job_timeout_s)
        self.restarts = 0
        self.restart_log: list[str] = []
        probe = self.env_fns[0]()  # spaces; the driving env starts SUMO on reset only
        self.single_observation_space = probe.observation_space
        self.single_action_space = probe.action_space
        if self.in_process:
            self._envs = [probe] + [fn() for fn in self.env_fns[1:]]
        else:
            probe.close()
            ctx = mp.get_context(context)
            self._workers = [WorkerProcess(_worker, fn, i, ctx, single_threaded)
                             for i, fn in enumerate(self.env_fns)]
        self.closed = False

    # ------------------------------------------------------------------ jobs
    def run(self, fn: JobFn, jobs: Sequence[Any]) -> list[Any]:
        """`fn(env_i, jobs[i], attempt)` for every env i, concurrently; results in env order."""
        if len(jobs) != self.num_envs:
            raise ValueError(f"jobs: one per env ({self.num_envs}) expected, got {len(jobs)}")
        if self.closed:
            raise RuntimeError("EnvWorkers.run after close()")
        if self.in_process:
            return [fn(env, job, 0) for env, job in zip(self._envs, jobs)]
        sent = [w.send(("run", (fn, job, 0))) for w, job in zip(self._workers, jobs)]
        deadline = time.monotonic() + self.job_timeout_s
        results: list[Any] = []
        for i, worker in enumerate(self._workers):
            ok, payload = worker.recv(deadline - time.monotonic()) if sent[i] else (False, f"worker {i} pipe broken")
            if not ok:
                payload = self._rerun(worker, fn, jobs[i], payload)
            results.append(payload)
        return results

    def _rerun(self, worker: WorkerProcess, fn: JobFn, job: Any, why: str) -> Any:
        self.restarts += 1
        self.restart_log.append(why)
        worker.restart()
        ok, payload = (worker.recv(self.job_timeout_s) if worker.send(("run", (fn, job, 1)))
                       else (False, f"worker {worker.index} pipe broken"))
        if not ok:
            raise RuntimeError(f"worker {worker.index}: the job failed twice: {why}; then: {payload}")
        return payload

    def worker_pids(self) -> list[int]:
        return [] if self.in_process else [w.pid for w in self._workers]

    def close(self) -> None:
        if self.closed:
            return
        self.closed = True
        if self.in_process:
            for env in self._envs:
                env.close()
            return
        for worker in self._workers:
            worker.close()

    def __enter__(self) -> EnvWorkers:
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()


def random_actions(env: gym.Env, job: dict, attempt: int = 0) -> dict[str, float]:
    """A job for benchmarks and smoke runs: `job["steps"]` steps of seeded uniform random actions from
    `env.reset(seed=job["seed"])`, resetting at episode ends; returns steps, episodes and the worker's CPU s."""
    import numpy as np

    rng = np.random.default_rng(job["seed"] + 1_000_003 * attempt)
    low, high = env.action_space.low, env.action_space.high
    cpu = time.process_time()
    env.reset(seed=job["seed"] + 1_000_003 * attempt)
    episodes = 0
    for _ in range(job["steps"]):
        _, _, term, trunc, _ = env.step(rng.uniform(low, high).astype(np.float32))
        if term or trunc:
            episodes += 1
            env.reset()
    return {"steps": float(job["steps"]), "episodes": float(episodes), "cpu_s": time.process_time() - cpu}
