"""`run_matrix`: run every unfinished cell of a spec on a backend, writing the report as each agent is judged
and again at the end.

Resumable by construction: a cell with a `done.json` is skipped, an unfinished training cell resumes
from its checkpoint, and a cell is submitted as soon as the cells it reads are finished. One runner per
run directory at a time (an advisory lock). A failed cell is reported in one line and its dependants
are skipped; the other cells go on, and rerunning the command retries what failed.
"""

from __future__ import annotations

import fcntl
import json
import os
import sys
import time
from collections.abc import Callable, Mapping
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

from srpl_sumo.harness.backends import Backend, LocalBackend
from srpl_sumo.harness.cells import Cell, CellFn, describe_failure, execute_cell, is_done, matrix_cells, run_cell
from srpl_sumo.harness.plan import Throughput, cell_cpus
from srpl_sumo.harness.progress import MatrixProgress
from srpl_sumo.harness.spec import MatrixSpec
from srpl_sumo.utils.io import atomic_write_json
from srpl_sumo.utils.provenance import record_start, versions


@dataclass
class MatrixResult:
    """What one `run_matrix` call did."""

    out_dir: Path
    """The run directory."""
    ran: list[str] = field(default_factory=list)
    """Cells executed (and finished) by this call."""
    skipped: list[str] = field(default_factory=list)
    """Cells already finished before this call."""
    failed: dict[str, str] = field(default_factory=dict)
    """Cell id -> one-line error (dependants of a failed cell included, as 'blocked by ...')."""
    report: dict[str, Any] = field(default_factory=dict)
    """Paths written by the report stage."""
    wall_s: float = 0.0
    """Wall time of this call."""

    @property
    def ok(self) -> bool:
        return not self.failed


PROGRESS_POLL_S = 2.0
"""How often the progress display reads the running training cells' progress."""
HEARTBEAT_S = 60.0
"""How often a call records its wall time so far in `<run>/calls.json` (a killed call loses at most this)."""


class CallClock:
    """Every call's start and wall time in `<run>/calls.json`, this one's updated as it runs: a run that spans
    several calls (sittings, kills, resumes) can state its whole wall time."""

    def __init__(self, out: Path, t0: float):
        self.path, self.t0, self.last = out / "calls.json", t0, -HEARTBEAT_S
        try:
            calls = list(json.loads(self.path.read_text(encoding="utf-8"))["calls"]) if self.path.is_file() else []
            if not all(isinstance(c, dict) and isinstance(c.get("wall_s"), (int, float)) for c in calls):
                raise TypeError("an entry without wall_s")
        except (ValueError, KeyError, TypeError):
            print(f"{self.path}: calls: unreadable, the earlier calls' wall time is lost", file=sys.stderr)
            calls = []
        self.calls = calls + [{"start_utc": time.strftime("%Y-%m-%dT%H:%M:%SZ", time.gmtime()), "wall_s": 0.0}]

    def tick(self, force: bool = False) -> None:
        now = time.perf_counter()
        if force or now - self.last >= HEARTBEAT_S:
            self.calls[-1]["wall_s"] = round(now - self.t0, 1)
            atomic_write_json(self.path, {"wall_s": round(sum(c["wall_s"] for c in self.calls), 1),
                                          "calls": self.calls})
            self.last = now


class RunLockedError(RuntimeError):
    pass


def _lock(out_dir: Path):
    f = open(out_dir / ".run.lock", "a+")  # noqa: SIM115  (held open for the run: the lock lives with it)
    try:
        fcntl.flock(f.fileno(), fcntl.LOCK_EX | fcntl.LOCK_NB)
    except BlockingIOError:
        f.close()
        raise RunLockedError(f"{out_dir}: another run_matrix is writing this run directory") from None
    return f


def check_spec(spec: MatrixSpec, out_dir: Path) -> None:
    """Refuse a run directory that holds another matrix; record the spec in a new one."""
    path = out_dir / "spec.json"
    new = spec.to_dict()
    if path.is_file():
        old = json.loads(path.read_text(encoding="utf-8"))
        if old != new:
            keys = sorted(k for k in set(old) | set(new) if old.get(k) != new.get(k))
            raise ValueError(f"{path}: {', '.join(keys)}: the run directory holds a different matrix; "
                             "rerun with the same arguments or choose another --out")
    else:
        atomic_write_json(path, new)


def run_matrix(spec: MatrixSpec, out_dir: str | os.PathLike, backend: Backend | None = None, *,
               cell_fn: CellFn = execute_cell, cells: list[Cell] | None = None, report: bool = True,
               cache_root: str | os.PathLike = "sumo_nets", progress: bool = True,
               on_event: Callable[[str, str], None] | None = None, data_jobs: int = 1,
               throughput: Throughput | None = None) -> MatrixResult:
    """Run the matrix into `out_dir` (resuming whatever an earlier call left) and write its report.

    `cell_fn` and `cells` exist for tests (a trivial cell function, a hand-made cell list); `on_event`
    receives ('start' | 'done' | 'failed', cell_id); `data_jobs` processes convert a data cell's scenarios;
    `throughput` (a plan's calibration) weighs the cells in the progress display.
    """
    t0 = time.perf_counter()
    out = Path(out_dir).resolve()
    out.mkdir(parents=True, exist_ok=True)
    lock = _lock(out)
    backend = backend or LocalBackend()
    result = MatrixResult(out)
    clock = CallClock(out, t0)
    try:
        check_spec(spec, out)
        meta = versions()
        atomic_write_json(out / "versions.json", meta)
        warning = record_start(out, meta)
        if warning:
            print(warning, file=sys.stderr)
        all_cells = cells if cells is not None else matrix_cells(spec)
        by_id = {c.cell_id: c for c in all_cells}
        for c in all_cells:
            missing = [d for d in c.deps if d not in by_id]
            if missing:
                raise ValueError(f"{c.cell_id}: deps: unknown cells {missing}")
        done = {c.cell_id for c in all_cells if is_done(out, c.cell_id)}
        result.skipped = [c.cell_id for c in all_cells if c.cell_id in done]
        context = {"cache_root": str(Path(cache_root).resolve()), "data_jobs": int(data_jobs)}
        bar = MatrixProgress(spec, all_cells, done, out, enabled=progress, throughput=throughput)
        group_done = _report_when_judged(spec, out, all_cells, result, bar, t0) if report else None
        _schedule(all_cells, done, out, backend, cell_fn, context, result, bar, on_event, group_done, clock)
        clock.tick(force=True)
        if report:
            from srpl_sumo.harness.report_builder import build_report

            result.report = build_report(spec, out, wall_s=time.perf_counter() - t0, failed=result.failed)
    finally:
        backend.close()
        clock.tick(force=True)
        result.wall_s = time.perf_counter() - t0
        atomic_write_json(out / "run.json", {"ran": result.ran, "skipped": result.skipped, "failed": result.failed,
                                             "wall_s": round(result.wall_s, 2), "backend": backend.name})
        lock.close()
    return result


def _report_when_judged(spec: MatrixSpec, out: Path, cells: list[Cell], result: MatrixResult, bar: MatrixProgress,
                        t0: float) -> Callable[[Cell, set[str]], None]:
    """A hook that rebuilds the report each time a group of cells is all finished: the data, the Expert's
    evaluations and the observation set; or one agent's training and every cell that judges it. A run that
    spans several sittings thus shows each agent's rows as soon as they exist (the last call's report too)."""
    from srpl_sumo.harness.report_builder import build_report

    kinds = {c.cell_id: c.kind for c in cells}

    def group(c: Cell) -> str:
        return c.cell_id if c.kind == "train" else next((d for d in c.deps if kinds.get(d) == "train"), "")

    members: dict[str, list[str]] = {}
    for c in cells:
        members.setdefault(group(c), []).append(c.cell_id)

    def hook(cell: Cell, done: set[str]) -> None:
        if not all(m in done for m in members[group(cell)]):
            return
        try:
            build_report(spec, out, wall_s=time.perf_counter() - t0, failed=result.failed)
        except Exception as exc:  # noqa: BLE001  (the cells go on; the report at the end raises)
            bar.write(f"report: not rebuilt after {cell.cell_id}: {type(exc).__name__}: {exc}")

    return hook


def _block_failed(pending: list[Cell], result: MatrixResult, bar) -> None:
    """A failure blocks its dependants, and theirs."""
    changed = True
    while changed:
        changed = False
        for c in list(pending):
            blocked = [d for d in c.deps if d in result.failed]
            if blocked:
                pending.remove(c)
                result.failed[c.cell_id] = f"blocked by failed cell {blocked[0]}"
                bar.finish(c.cell_id, ok=False)
                changed = True


def _schedule(cells: list[Cell], done: set[str], out: Path, backend: Backend, cell_fn: CellFn,
              context: Mapping[str, Any], result: MatrixResult, bar: MatrixProgress,
              on_event: Callable[[str, str], None] | None,
              on_done: Callable[[Cell, set[str]], None] | None = None, clock: CallClock | None = None) -> None:
    pending = [c for c in cells if c.cell_id not in done]
    if not pending:
        bar.close()
        return
    backend.start()
    running: dict[Any, Cell] = {}
    try:
        while pending or running:
            _block_failed(pending, result, bar)
            for c in list(pending):
                if len(running) < backend.capacity and all(d in done for d in c.deps):
                    pending.remove(c)
                    cpus = cell_cpus(c, int(context.get("data_jobs", 1)))
                    running[backend.submit(run_cell, cell_fn, c, str(out), dict(context), cpus=cpus)] = c
                    bar.start(c.cell_id)
                    if on_event:
                        on_event("start", c.cell_id)
            if not running:
                if pending:  # nothing can start: dependencies that will never finish
                    for c in pending:
                        result.failed[c.cell_id] = "dependencies not finished"
                    pending.clear()
                break
            if clock:
                clock.tick()
            for handle in backend.wait_any(list(running), timeout=PROGRESS_POLL_S if bar.enabled else HEARTBEAT_S):
                c = running.pop(handle)
                try:
                    res = backend.result(handle)
                except Exception as exc:  # noqa: BLE001  (worker died: the cell is unfinished, a rerun retries it)
                    res = {"ok": False, "error": str(exc)}
                bar.finish(c.cell_id, ok=bool(res.get("ok")))
                if res.get("ok"):
                    done.add(c.cell_id)
                    result.ran.append(c.cell_id)
                    if on_event:
                        on_event("done", c.cell_id)
                    if on_done:
                        on_done(c, done)
                else:
                    result.failed[c.cell_id] = res.get("error", "failed")
                    bar.write(f"{c.cell_id}: {result.failed[c.cell_id]} (traceback: {describe_failure(out, c.cell_id)})")
                    if on_event:
                        on_event("failed", c.cell_id)
            bar.refresh()
    finally:
        bar.close()
