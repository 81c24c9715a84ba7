"""Cells on a cluster without shared storage: their files travel through Ray to and from the driver.

The driver's run directory is the only copy that counts. A `RunDirServer` actor, placed on the driver's
node, reads and writes it (atomically; `done.json` last). A cell on any node works in that node's
scratch copy of the run directory: before it starts it fetches what it reads (its dependencies' files
and its own partial outputs, e.g. a training checkpoint) from the server, keeping files the node
already holds with the same content; while it runs, a thread sends the files it changed every
`sync_s` seconds; when it ends, everything it wrote goes back, then its `done.json`. A cell retried on
another node after a node died thus resumes from the last checkpoint that reached the driver.
Conversion caches are per node (`<scratch>/sumo_nets`): conversion is deterministic, so every node
converts what its cells need once.
"""

from __future__ import annotations

import hashlib
import os
import shutil
import tempfile
import threading
from collections.abc import Callable, Mapping
from pathlib import Path
from typing import Any

from srpl_sumo.harness.cells import DONE, Cell
from srpl_sumo.utils.io import atomic_write_bytes

SYNC_S = 5.0
"""How often a running cell sends the files it changed to the driver."""


def _sha(path: Path) -> str:
    h = hashlib.sha256()
    with open(path, "rb") as f:
        for block in iter(lambda: f.read(1 << 20), b""):
            h.update(block)
    return h.hexdigest()


def _is_temp(path: Path) -> bool:
    return path.name.startswith(".") and path.name.endswith(".tmp")


def _files_under(root: Path) -> list[Path]:
    return sorted(p for p in root.rglob("*") if p.is_file() and not _is_temp(p)) if root.is_dir() else []


def _checkpoints_first(rels: list[str]) -> list[str]:
    """Checkpoints (.pt) are read before the CSVs beside them, so the CSVs sent are never older than the
    checkpoint sent with them (the trainer truncates newer rows on resume; it cannot invent missing ones);
    done.json last."""
    return sorted(rels, key=lambda r: (r.endswith(DONE), not r.endswith(".pt"), r))


class RunDirServer:
    """The driver's run directory, served to cells on other nodes (a Ray actor on the driver's node)."""

    def __init__(self, run_dir: str) -> None:
        self.run_dir = Path(run_dir)

    def manifest(self, cell_ids: list[str], skip_checkpoints_of: list[str] = ()) -> dict[str, tuple[int, str]]:
        """{path relative to the run dir: (size, sha256)} of the cells' files."""
        out = {}
        for cid in cell_ids:
            for f in _files_under(self.run_dir / "cells" / cid):
                rel = f.relative_to(self.run_dir).as_posix()
                if cid in skip_checkpoints_of and "/checkpoints/" in rel:
                    continue
                out[rel] = (f.stat().st_size, _sha(f))
        return out

    def read(self, rels: list[str]) -> dict[str, bytes]:
        return {rel: (self.run_dir / rel).read_bytes() for rel in rels}

    def write(self, files: Mapping[str, bytes]) -> int:
        """Atomic per file, in the order given (the sender puts done.json last)."""
        for rel, data in files.items():
            target = (self.run_dir / rel).resolve()
            if self.run_dir.resolve() not in target.parents:
                raise ValueError(f"{rel}: path: outside the run directory")
            atomic_write_bytes(target, data)
        return len(files)


def node_scratch(context: Mapping[str, Any], run_key: str) -> Path:
    """This node's working copy of the run directory."""
    import ray

    root = context.get("scratch_root") or Path(tempfile.gettempdir()) / "srpl-sumo-nodes"
    node = ray.get_runtime_context().get_node_id()[:12]
    return Path(root) / node / run_key


def _fetch(server: Any, scratch: Path, cell: Cell) -> None:
    import ray

    own = f"cells/{cell.cell_id}"
    shutil.rmtree(scratch / own, ignore_errors=True)  # the driver's copy is the one that counts
    train_deps = [d for d in cell.deps if d.startswith("train-")]
    manifest = ray.get(server.manifest.remote([*cell.deps, cell.cell_id], train_deps))
    missing = []
    for rel, (size, sha) in manifest.items():
        local = scratch / rel
        if not (local.is_file() and local.stat().st_size == size and _sha(local) == sha):
            missing.append(rel)
    for i in range(0, len(missing), 64):  # bounded messages: a data cell can hold thousands of files
        for rel, data in ray.get(server.read.remote(missing[i:i + 64])).items():
            atomic_write_bytes(scratch / rel, data)


class _Sender:
    """Sends a cell directory's new or changed files to the driver (periodically and at the end)."""

    def __init__(self, server: Any, scratch: Path, cell_id: str) -> None:
        self.server, self.scratch, self.root = server, scratch, scratch / "cells" / cell_id
        self.sent: dict[str, tuple[int, int]] = {}
        self.lock = threading.Lock()
        self.stop = threading.Event()

    def send(self, final: bool = False) -> None:
        import ray

        with self.lock:
            stamps = {f.relative_to(self.scratch).as_posix(): (f.stat().st_mtime_ns, f.stat().st_size)
                      for f in _files_under(self.root)}
            changed = [r for r, s in stamps.items() if self.sent.get(r) != s and (final or not r.endswith(DONE))]
            batch: dict[str, bytes] = {}
            for rel in _checkpoints_first(changed):
                if rel.endswith(DONE):
                    if batch:
                        ray.get(self.server.write.remote(batch))
                    batch = {}
                batch[rel] = (self.scratch / rel).read_bytes()
                if sum(len(v) for v in batch.values()) > 64 << 20:
                    ray.get(self.server.write.remote(batch))
                    batch = {}
            if batch:
                ray.get(self.server.write.remote(batch))
            self.sent.update({r: stamps[r] for r in changed})

    def loop(self, every_s: float) -> None:
        while not self.stop.wait(every_s):
            try:
                self.send()
            except FileNotFoundError:  # a file replaced while being read: the next round sends it
                continue


def run_remote(server: Any, fn: Callable[..., dict[str, Any]], cell_fn: Any, cell: Cell, run_dir: str,
               context: Mapping[str, Any]) -> dict[str, Any]:
    """`run_cell` on this node's scratch copy; outputs sent back to the driver's `run_dir`."""
    run_key = hashlib.sha256(str(run_dir).encode()).hexdigest()[:12]
    scratch = node_scratch(context, run_key)
    scratch.mkdir(parents=True, exist_ok=True)
    local_context = dict(context)
    if not context.get("shared_cache"):
        local_context["cache_root"] = str(scratch.parent / "sumo_nets")
    _fetch(server, scratch, cell)
    sender = _Sender(server, scratch, cell.cell_id)
    thread = threading.Thread(target=sender.loop, args=(float(context.get("sync_s", SYNC_S)),), daemon=True)
    thread.start()
    try:
        result = fn(cell_fn, cell, str(scratch), local_context)
    finally:
        sender.stop.set()
        thread.join()
    sender.send(final=True)
    return result


def start_server(run_dir: str) -> Any:
    """The run directory's server on the driver's node (dies with the driver)."""
    import ray
    from ray.util.scheduling_strategies import NodeAffinitySchedulingStrategy

    node = ray.get_runtime_context().get_node_id()
    actor = ray.remote(num_cpus=0, max_restarts=0)(RunDirServer)
    return actor.options(scheduling_strategy=NodeAffinitySchedulingStrategy(node, soft=False)).remote(
        os.fspath(run_dir))
