"""Off-road guarantee on real scenes: the share of points 5 m beyond every road edge (the rule of
`tests/net/test_road_surface.py::_beyond_edges`) that the drivable area leaves out, without and with the
junction-interior fill (`NetSettings.drivable_junction_interiors`).

    python benchmarks/checks/drivable_beyond_edges.py PATH [PATH ...]
"""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

ROOT = Path(__file__).resolve().parents[2]


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("paths", nargs="+", help="scenario files or folders")
    args = ap.parse_args()
    sys.path.insert(0, str(ROOT))
    sys.path.insert(0, str(ROOT / "tests" / "net"))
    from test_road_surface import _beyond_edges

    from srpl_sumo.net.drivable import build_drivable_area
    from srpl_sumo.net.settings import NetSettings
    from srpl_sumo.scenario import ScenarioError, find_scenario_files, load

    total = off_before = off_after = 0
    changed = []
    for f in find_scenario_files(args.paths):
        try:
            s = load(f)
        except ScenarioError as e:
            print("refused:", e)
            continue
        pts = _beyond_edges(s)
        if not len(pts):
            continue
        a = int((~build_drivable_area(s, NetSettings(drivable_junction_interiors=False)).contains(pts)).sum())
        b = int((~build_drivable_area(s).contains(pts)).sum())
        total, off_before, off_after = total + len(pts), off_before + a, off_after + b
        if a != b:
            changed.append((s.scenario_id, a - b))
    print(f"points {total}: outside without the fill {off_before} ({off_before / max(total, 1):.4f}), "
          f"with it {off_after} ({off_after / max(total, 1):.4f}); scenes that differ (points fewer outside): {changed}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
