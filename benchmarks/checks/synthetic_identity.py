"""Synthetic sets of the working tree against those of a git revision: content hashes per flavour and seed.

Run `python benchmarks/checks/synthetic_identity.py [--base REV] [--seeds 0 1 2] [--count 8]`. A reshape of the
generator must leave every set bit-identical; the table also gives the generation time of both (median of
`--repeats`), so a reshape that slows generation shows. Exit status 1 when any hash differs.
"""

from __future__ import annotations

import argparse
import hashlib
import importlib.util
import statistics
import subprocess
import sys
import tempfile
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parents[2]
sys.path.insert(0, str(ROOT))

from srpl_sumo.scenario import synthetic


def _base_module(rev: str):
    """The revision's generator, loaded inside the scenario package so its relative imports resolve."""
    ls = subprocess.run(["git", "-C", str(ROOT), "ls-tree", "-r", "--name-only", rev, "srpl_sumo/scenario/"],
                        capture_output=True, text=True, check=True).stdout.split()
    files = [f for f in ls if f.startswith("srpl_sumo/scenario/synthetic")]
    tmp = Path(tempfile.mkdtemp(prefix="synthetic-base-"))
    for f in files:
        dest = tmp / Path(f).relative_to("srpl_sumo/scenario")
        dest.parent.mkdir(parents=True, exist_ok=True)
        dest.write_bytes(subprocess.run(["git", "-C", str(ROOT), "show", f"{rev}:{f}"], capture_output=True,
                                        check=True).stdout)
    name = "srpl_sumo.scenario._synthetic_base"
    entry = tmp / "synthetic" / "__init__.py" if (tmp / "synthetic").is_dir() else tmp / "synthetic.py"
    locations = [str(entry.parent)] if entry.name == "__init__.py" else None
    spec = importlib.util.spec_from_file_location(name, entry, submodule_search_locations=locations)
    module = importlib.util.module_from_spec(spec)
    sys.modules[name] = module
    spec.loader.exec_module(module)
    return module


def _set_hash(gen, flavour: str, count: int, seed: int) -> tuple[str, float]:
    t = time.perf_counter()
    scenarios = gen.generate_set(flavour, count, seed)
    dt = time.perf_counter() - t
    h = hashlib.sha256("".join(s.content_hash() for s in scenarios).encode()).hexdigest()
    return h, dt


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--base", default="HEAD", help="git revision to compare against (default HEAD)")
    ap.add_argument("--seeds", type=int, nargs="+", default=[0, 1, 2, 7, 123])
    ap.add_argument("--count", type=int, default=8, help="scenarios per set")
    ap.add_argument("--repeats", type=int, default=1, help="timing repeats (median)")
    args = ap.parse_args(argv)
    base = _base_module(args.base)
    print(f"{'flavour':<12} {'seed':>5} {'count':>5}  {'same':<5} {'base s':>7} {'tree s':>7} {'ratio':>6}  hash")
    differ = 0
    for flavour in synthetic.FLAVOURS:
        for seed in args.seeds:
            runs = [(_set_hash(base, flavour, args.count, seed), _set_hash(synthetic, flavour, args.count, seed))
                    for _ in range(args.repeats)]
            (hb, _), (ht, _) = runs[0]
            tb = statistics.median(r[0][1] for r in runs)
            tt = statistics.median(r[1][1] for r in runs)
            differ += hb != ht
            print(f"{flavour:<12} {seed:>5} {args.count:>5}  {hb == ht!s:<5} {tb:7.2f} {tt:7.2f} "
                  f"{tt / tb:6.2f}  {ht[:16]}")
    print("all identical" if not differ else f"{differ} set(s) differ")
    return 1 if differ else 0


if __name__ == "__main__":
    sys.exit(main())
