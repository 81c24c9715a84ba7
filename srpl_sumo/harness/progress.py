"""The matrix's progress display: training env steps and evaluation episodes done, with an ETA.

The bar advances in estimated seconds of work (the plan's cost model, with the saved calibration when
there is one, else default proportions: only the proportions between cells matter, the rate is what this
run measures), so the ETA covers the evaluation still to come and not only the cells finished; a running training cell counts the epochs its
progress.csv holds (those it held when the cell started count as earlier work, outside the rate).
"""

from __future__ import annotations

import time
from collections.abc import Iterable
from pathlib import Path

from srpl_sumo.harness.cells import Cell, cell_dir
from srpl_sumo.harness.plan import Throughput, cell_seconds, cell_work
from srpl_sumo.harness.spec import MatrixSpec

DEFAULT_THROUGHPUT = Throughput(
    collect_s_per_step=1 / 400, update_s_per_step={"base": 1 / 600, "srpl": 1 / 450}, eval_s_per_step=1 / 400,
    episode_steps=100, convert_s_per_scenario=0.5, cell_start_s=2.0, checkpoint_bytes={"base": 0, "srpl": 0},
    net_bytes_per_scenario=0, scenario_bytes=0, source="default proportions")
"""Relative costs of the kinds of work (the progress bar's weights; not a measurement)."""


def _or_default(estimate, default):
    """A cell the cost model cannot read (a hand-made cell list) weighs the same as any other."""
    try:
        return estimate()
    except (KeyError, TypeError, ValueError):
        return default


def training_steps_done(run_dir: Path, cell_id: str) -> int:
    """env_steps of the last row a running training cell's progress.csv holds (0 before its first epoch)."""
    path = cell_dir(run_dir, cell_id) / "run" / "progress.csv"
    try:
        with open(path, "rb") as f:
            f.seek(0, 2)
            f.seek(max(0, f.tell() - 4096))
            lines = f.read().decode("utf-8", "replace").splitlines()
        header = path.open(encoding="utf-8").readline().strip().split(",")
        return int(float(lines[-1].split(",")[header.index("env_steps")])) if len(lines) > 1 else 0
    except (OSError, ValueError, IndexError):
        return 0


class MatrixProgress:
    """Counts work of finished and running cells; `refresh()` polls the running training cells."""

    def __init__(self, spec: MatrixSpec, cells: Iterable[Cell], done: set[str], run_dir: Path,
                 enabled: bool = True, throughput: Throughput | None = None) -> None:
        from tqdm import tqdm

        tp = throughput or DEFAULT_THROUGHPUT

        self.run_dir = run_dir
        self.enabled = enabled
        self.cells = {c.cell_id: c for c in cells}
        self.seconds = {cid: _or_default(lambda c=c: cell_seconds(c, spec, tp), 1.0)
                        for cid, c in self.cells.items()}
        self.work = {cid: _or_default(lambda c=c: cell_work(c, spec), (0, 0)) for cid, c in self.cells.items()}
        self.finished: set[str] = set(done)
        self.running: set[str] = set()
        self.total_steps = sum(w[0] for w in self.work.values())
        self.total_episodes = sum(w[1] for w in self.work.values())
        start = sum(self.seconds[c] for c in done)
        self.bar = tqdm(total=round(sum(self.seconds.values())), initial=round(start), desc="matrix",
                        disable=not enabled, dynamic_ncols=True, mininterval=1.0, smoothing=0,
                        bar_format="{desc}{postfix} {percentage:3.0f}%|{bar}| [{elapsed}<{remaining}]")
        self._last_poll = 0.0
        self.refresh(force=True)

    def start(self, cell_id: str) -> None:
        """A resumed training cell's earlier epochs count as done before this run, not as this run's work:
        they join the bar's `initial`, which tqdm leaves out of the rate, so a resumed matrix's ETA is true."""
        self.running.add(cell_id)
        if self.cells[cell_id].kind == "train":
            total = max(1, self.work[cell_id][0])
            earlier = min(training_steps_done(self.run_dir, cell_id), total)
            self.bar.initial = getattr(self.bar, "initial", self.bar.n) + round(self.seconds[cell_id] * earlier / total)

    def finish(self, cell_id: str, ok: bool) -> None:
        self.running.discard(cell_id)
        if ok:
            self.finished.add(cell_id)
        self.refresh(force=True)

    def refresh(self, force: bool = False) -> None:
        now = time.monotonic()
        if not force and now - self._last_poll < 2.0:
            return
        self._last_poll = now
        steps = sum(self.work[c][0] for c in self.finished)
        episodes = sum(self.work[c][1] for c in self.finished)
        units = sum(self.seconds[c] for c in self.finished)
        for cid in self.running:
            if self.cells[cid].kind == "train":
                total = max(1, self.work[cid][0])
                got = min(training_steps_done(self.run_dir, cid), total)
                steps += got
                units += self.seconds[cid] * got / total
        self.bar.update(max(0, round(units) - self.bar.n))  # average rate over this call: a true ETA
        self.bar.set_postfix_str(f"env steps {steps:,}/{self.total_steps:,}, eval episodes {episodes:,}/"
                                 f"{self.total_episodes:,}, cells {len(self.finished)}/{len(self.cells)}",
                                 refresh=False)
        self.bar.refresh()

    def write(self, text: str) -> None:
        self.bar.write(text)

    def close(self) -> None:
        self.bar.close()
