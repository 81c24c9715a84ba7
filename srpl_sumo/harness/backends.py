"""Where cells run: a local process pool (default) or Ray tasks (a cluster, or a local Ray instance).

Both run the same `run_cell` on the same cell objects and gather the same small result dicts; cells
communicate only through files under the run directory, so the tables do not depend on the backend.
On a Ray cluster those files travel through Ray to the driver's run directory (`transfer.py`), or,
with `shared_dir=True`, every node writes the run directory on shared storage.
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
    def wait_any(self, handles: list[Any], timeout: float | None = None) -> list[Any]: ...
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


SINGLE_THREADED = dict.fromkeys(("OMP_NUM_THREADS", "MKL_NUM_THREADS", "OPENBLAS_NUM_THREADS"), "1")
"""Every cell runs BLAS on one thread, whatever the backend: summation order, hence the last bits of every
result, would otherwise depend on the machine's core count. Set before a worker starts (numpy reads it
when imported, which a spawned worker does while unpickling its first task)."""


class LocalBackend:
    """A pool of `workers` spawned processes (spawn: libsumo and torch start clean in each)."""

    name = "local"

    def __init__(self, workers: int | None = None) -> None:
        workers = int(workers) if workers else (os.cpu_count() or 1)
        if workers < 1:
            raise ValueError(f"--workers: must be >= 1, got {workers}")
        self.capacity = workers
        self._pool: cf.ProcessPoolExecutor | None = None
        self._saved_env: dict[str, str | None] | None = None

    def start(self) -> None:
        if self._pool is None:
            if self._saved_env is None:  # workers spawn on demand while the pool lives: keep it set till close
                self._saved_env = {k: os.environ.get(k) for k in SINGLE_THREADED}
                os.environ.update(SINGLE_THREADED)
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

    def wait_any(self, handles: list[cf.Future], timeout: float | None = None) -> list[cf.Future]:
        done, _ = cf.wait(handles, timeout=timeout, return_when=cf.FIRST_COMPLETED)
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
        for k, v in (self._saved_env or {}).items():
            if v is None:
                os.environ.pop(k, None)
            else:
                os.environ[k] = v
        self._saved_env = None


class RayBackend:
    """One Ray task per cell. `address=None` starts a local Ray instance (`num_cpus` CPUs) and stops it after.

    Every ready cell is submitted at once; Ray queues them by CPU demand (a training cell asks for as
    many CPUs as it runs environments). By default no storage is shared: cells work in a scratch copy
    on their node and their files travel through Ray (`transfer.py`); `shared_dir=True` has every node
    write the run directory itself (it must then be on storage they all see). A task whose node or
    worker dies is retried (`max_retries`) elsewhere and resumes from what reached the run directory.
    """

    name = "ray"

    def __init__(self, address: str | None = None, num_cpus: int | None = None, shared_dir: bool = False,
                 max_retries: int = 3, scratch_root: str | None = None, sync_s: float | None = None) -> None:
        self.address = address
        self.num_cpus = num_cpus
        self.shared_dir = shared_dir
        self.max_retries = max_retries
        self.scratch_root = scratch_root
        self.sync_s = sync_s
        self.capacity = 1
        self._started_here = False
        self._remote = None
        self._servers: dict[str, Any] = {}
        self._node_cpus = 1

    def start(self) -> None:
        if self._remote is not None:
            return
        try:
            import ray
        except ImportError:
            raise RuntimeError("--backend ray: ray is not installed (pip install 'srpl-sumo[ray]')") from None
        if not ray.is_initialized():
            kwargs: dict[str, Any] = {  # one BLAS thread, as in the local pool: the same arithmetic
                "include_dashboard": False, "log_to_driver": False,
                "runtime_env": {"env_vars": {"PYTHONPATH": _pythonpath(), **SINGLE_THREADED}}}
            if self.address:
                ray.init(address=self.address, **kwargs)
            else:
                ray.init(num_cpus=self.num_cpus or os.cpu_count() or 1, **kwargs)
                self._started_here = True
        self.capacity = max(1, int(ray.cluster_resources().get("CPU", 1.0)))
        # a task asking for more CPUs than any one node has would wait for ever
        self._node_cpus = max([int(n["Resources"].get("CPU", 0)) for n in ray.nodes() if n.get("Alive")] or [1])
        entry = _ray_entry if self.shared_dir else _ray_transfer_entry
        self._remote = ray.remote(num_cpus=1, max_retries=self.max_retries, retry_exceptions=False)(entry)

    def submit(self, fn: Callable[..., dict[str, Any]], *args: Any, cpus: int = 1) -> Any:
        """`args` are run_cell's (cell_fn, cell, run_dir, context). A data cell with data_jobs > 1 takes one
        CPU and converts in that many Ray tasks of its own, on any node (`data_cell._RayPool`)."""
        self.start()
        cell_fn, cell, run_dir, context = args
        if getattr(cell, "kind", None) == "data" and int(context.get("data_jobs", 1)) > 1:
            context, cpus = {**context, "cluster_conversion": True}, 1
        task = self._remote.options(num_cpus=max(1, min(int(cpus), self.capacity, self._node_cpus)))
        if self.shared_dir:
            return task.remote(fn, cell_fn, cell, run_dir, context)
        from srpl_sumo.harness.transfer import start_server

        if run_dir not in self._servers:
            self._servers[run_dir] = start_server(run_dir)
        context = {**context, "relative_paths": True, "scratch_root": self.scratch_root}
        if self.sync_s is not None:
            context["sync_s"] = self.sync_s
        return task.remote(self._servers[run_dir], fn, cell_fn, cell, run_dir, context)

    def wait_any(self, handles: list[Any], timeout: float | None = None) -> list[Any]:
        import ray

        ready, _ = ray.wait(handles, num_returns=1, timeout=timeout)
        return ready

    def result(self, handle: Any) -> dict[str, Any]:
        import ray

        try:
            return ray.get(handle)
        except ray.exceptions.RayError as exc:
            raise RuntimeError(f"ray task failed: {str(exc).splitlines()[0]}") from None

    def close(self) -> None:
        if self._servers:
            import ray

            for server in self._servers.values():
                ray.kill(server)
            self._servers.clear()
        if self._started_here:
            import ray

            ray.shutdown()
            self._started_here = False
        self._remote = None


def _ray_entry(fn: Callable[..., dict[str, Any]], *args: Any) -> dict[str, Any]:
    return fn(*args)


def _ray_transfer_entry(server: Any, fn: Callable[..., dict[str, Any]], *args: Any) -> dict[str, Any]:
    from srpl_sumo.harness.transfer import run_remote

    return run_remote(server, fn, *args)


def _pythonpath() -> str:
    """The driver's import path for the workers, so they import this checkout of srpl_sumo."""
    import srpl_sumo

    root = str(Path(srpl_sumo.__file__).resolve().parents[1])
    parts = [root] + [p for p in os.environ.get("PYTHONPATH", "").split(os.pathsep) if p]
    return os.pathsep.join(dict.fromkeys(parts))


def make_backend(name: str = "local", workers: int | None = None, ray_address: str | None = None,
                 shared_dir: bool = False) -> Backend:
    """`local` (process pool of `workers`) or `ray` (tasks; `ray_address` None: a local instance of `workers`
    CPUs; `shared_dir`: the run directory is on storage every node sees)."""
    if name == "local":
        return LocalBackend(workers)
    if name == "ray":
        return RayBackend(ray_address, num_cpus=workers, shared_dir=shared_dir)
    raise ValueError(f"--backend: must be 'local' or 'ray', got {name!r}")
