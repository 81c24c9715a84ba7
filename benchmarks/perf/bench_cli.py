"""Command-line start-up: wall and CPU (user + sys) time of `python -m srpl_sumo.cli CMD` for this tree
against a git revision, runs interleaved, median of `--repeats`.

    python benchmarks/perf/bench_cli.py --base REV [--repeats 5] [--file SCENARIO]

The revision is exported with `git archive` to a temporary folder and run from there. Commands: `--help`,
`validate FILE`, `stats FILE`, `train --help` (FILE defaults to one real GPUDrive scenario).
"""

from __future__ import annotations

import argparse
import os
import statistics
import subprocess
import sys
import tempfile
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parents[2]
DEFAULT_FILE = ROOT.parent / "shared" / "scenarios" / "womd_gpudrive" / "tfrecord-00003-of-01000_109.json"


def _export(rev: str, dest: Path) -> Path:
    archive = subprocess.run(["git", "-C", str(ROOT), "archive", rev, "srpl_sumo"], capture_output=True, check=True)
    subprocess.run(["tar", "-x", "-C", str(dest)], input=archive.stdout, check=True)
    return dest


def _run(tree: Path, argv: list[str]) -> tuple[float, float]:
    """Wall seconds and CPU seconds (user + sys) of one start."""
    env = dict(os.environ, PYTHONPATH=str(tree))
    t = time.perf_counter()
    p = subprocess.Popen([sys.executable, "-m", "srpl_sumo.cli", *argv], env=env, cwd=tempfile.gettempdir(),
                         stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)
    _, _, usage = os.wait4(p.pid, 0)
    return time.perf_counter() - t, usage.ru_utime + usage.ru_stime


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--base", required=True, help="git revision to compare against")
    ap.add_argument("--repeats", type=int, default=5)
    ap.add_argument("--file", type=Path, default=DEFAULT_FILE, help="scenario for validate and stats")
    args = ap.parse_args(argv)
    commands = [["--help"], ["validate", str(args.file)], ["stats", str(args.file)], ["train", "--help"]]
    print(f"{'command':<10} {'wall base':>9} {'wall tree':>9} {'ratio':>6} {'cpu base':>8} {'cpu tree':>8} {'ratio':>6}")
    with tempfile.TemporaryDirectory(prefix="bench-cli-") as tmp:
        trees = {"base": _export(args.base, Path(tmp)), "tree": ROOT}
        for cmd in commands:
            runs: dict[str, list[tuple[float, float]]] = {k: [] for k in trees}
            for _ in range(args.repeats):
                for k, tree in trees.items():
                    runs[k].append(_run(tree, cmd))
            wb, wt = (statistics.median(r[0] for r in runs[k]) for k in trees)
            cb, ct = (statistics.median(r[1] for r in runs[k]) for k in trees)
            print(f"{cmd[0]:<10} {wb:9.2f} {wt:9.2f} {wt / wb:6.2f} {cb:8.2f} {ct:8.2f} {ct / cb:6.2f}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
