"""Where cells run: a local process pool (default) or Ray tasks (a cluster, or a local Ray instance).

Both run the same `run_cell` on the same cell objects and gather the same small result dicts; cells
communicate only through files under the run directory, so the tables do not depend on the backend
(on a cluster the run directory must be on storage every node sees).
"""

from __future__ import annotations

import concurrent.futures as cf
import multiprocessing
import os
import signal
from collections.abc import Callable
from pathlib import Path
from typing import Any, Protocol


class Backend(Protocol):
    """Submit cells, wait for any to finish, fetch results."""

    name: str
    capacity: int

    def start(self) -> None: ...
    def submit(self, fn: Callable[..., dict[str, Any]], *args: Any, cpus: int = 1) -> Any: ...
    def wait_any(self, handles: list[Any]) -> list[Any]: ...
    def result(self, handle: Any) -> dict[str, Any]: ...
    def close(self) -> None: ...


def _die_with_parent() -> None:
    """Pool workers get SIGKILL when the runner dies, so a killed run leaves no orphan still writing."""
    try:
        import ctypes

        libc = ctypes.CDLL("libc.so.6", use_errno=True)
        libc.prctl(1, int(signal.SIGKILL))  # PR_SET_PDEATHSIG
    except (OSError, AttributeError):
        pass
    signal.signal(signal.SIGINT, signal.SIG_IGN)  # Ctrl-C is the runner's to handle
    for var in ("OMP_NUM_THREADS", "MKL_NUM_THREADS", "OPENBLAS_NUM_THREADS"):
        os.environ.setdefault(var, "1")


class LocalBackend:
    """A pool of `workers` spawned processes (spawn: libsumo and torch start clean in each)."""

    name = "local"

    def __init__(self, workers: int | None = None) -> None:
        workers = int(workers) if workers else (os.cpu_count() or 1)
        if workers < 1:
            raise ValueError(f"--workers: must be >= 1, got {workers}")
        self.capacity = workers
        self._pool: cf.ProcessPoolExecutor | None = None

    def start(self) -> None:
        if self._pool is None:
            self._pool = cf.ProcessPoolExecutor(self.capacity, mp_context=multiprocessing.get_context("spawn"),
                                                initializer=_die_with_parent)

    def submit(self, fn: Callable[..., dict[str, Any]], *args: Any, cpus: int = 1) -> cf.Future:
        """`cpus` is Ray's business; locally each cell takes one pool slot (size --workers to match)."""
        self.start()
        try:
            return self._pool.submit(fn, *args)
        except cf.process.BrokenProcessPool:
            self._restart()
            return self._pool.submit(fn, *args)

    def wait_any(self, handles: list[cf.Future]) -> list[cf.Future]:
        done, _ = cf.wait(handles, return_when=cf.FIRST_COMPLETED)
        return list(done)

    def result(self, handle: cf.Future) -> dict[str, Any]:
        try:
            return handle.result()
        except cf.process.BrokenProcessPool:
            self._restart()
            raise RuntimeError("a worker process died (killed or out of memory)") from None

    def _restart(self) -> None:
        if self._pool is not None:
            self._pool.shutdown(wait=False, cancel_futures=True)
        self._pool = None
        self.start()

    def close(self) -> None:
        if self._pool is not None:
            self._pool.shutdown(wait=True, cancel_futures=True)
            self._pool = None


class RayBackend:
    """One Ray task per cell. `address=None` starts a local Ray instance (`num_cpus` CPUs) and stops it after.

    Every ready cell is submitted at once; Ray queues them by CPU demand (a training cell asks for as
    many CPUs as it runs environments).
    """

    name = "ray"

    def __init__(self, address: str | None = None, num_cpus: int | None = None) -> None:
        self.address = address
        self.num_cpus = num_cpus
        self.capacity = 1
        self._started_here = False
        self._remote = None

    def start(self) -> None:
        if self._remote is not None:
            return
        try:
            import ray
        except ImportError:
            raise RuntimeError("--backend ray: ray is not installed (pip install 'srpl-sumo[ray]')") from None
        if not ray.is_initialized():
            kwargs: dict[str, Any] = {"include_dashboard": False, "log_to_driver": False,
                                      "runtime_env": {"env_vars": {"PYTHONPATH": _pythonpath()}}}
            if self.address:
                ray.init(address=self.address, **kwargs)
            else:
                ray.init(num_cpus=self.num_cpus or os.cpu_count() or 1, **kwargs)
                self._started_here = True
        self.capacity = max(1, int(ray.cluster_resources().get("CPU", 1.0)))
        self._remote = ray.remote(num_cpus=1, max_retries=0)(_ray_entry)

    def submit(self, fn: Callable[..., dict[str, Any]], *args: Any, cpus: int = 1) -> Any:
        self.start()
        return self._remote.options(num_cpus=min(int(cpus), self.capacity)).remote(fn, *args)

    def wait_any(self, handles: list[Any]) -> list[Any]:
        import ray

        ready, _ = ray.wait(handles, num_returns=1)
        return ready

    def result(self, handle: Any) -> dict[str, Any]:
        import ray

        try:
            return ray.get(handle)
        except ray.exceptions.RayError as exc:
            raise RuntimeError(f"ray task failed: {str(exc).splitlines()[0]}") from None

    def close(self) -> None:
        if self._started_here:
            import ray

            ray.shutdown()
            self._started_here = False
        self._remote = None


def _ray_entry(fn: Callable[..., dict[str, Any]], *args: Any) -> dict[str, Any]:
    return fn(*args)


def _pythonpath() -> str:
    """The driver's import path for the workers, so they import this checkout of srpl_sumo."""
    import srpl_sumo

    root = str(Path(srpl_sumo.__file__).resolve().parents[1])
    parts = [root] + [p for p in os.environ.get("PYTHONPATH", "").split(os.pathsep) if p]
    return os.pathsep.join(dict.fromkeys(parts))


def make_backend(name: str = "local", workers: int | None = None, ray_address: str | None = None) -> Backend:
    """`local` (process pool of `workers`) or `ray` (tasks; `ray_address` None: a local instance of `workers` CPUs)."""
    if name == "local":
        return LocalBackend(workers)
    if name == "ray":
        return RayBackend(ray_address, num_cpus=workers)
    raise ValueError(f"--backend: must be 'local' or 'ray', got {name!r}")
