"""Inspection: a `.sumocfg` that opens in sumo-gui / netedit, and a PNG + PDF overlay of the
network's lanes over the source lanes."""

from __future__ import annotations

import os
from pathlib import Path

import numpy as np

from ..scenario.model import Scenario
from ..utils.io import atomic_write, atomic_write_text
from .convert import ConvertedScenario


def write_sumocfg(converted: ConvertedScenario, out_dir: Path) -> Path:
    out_dir = Path(out_dir)
    net = os.path.relpath(converted.net_file, out_dir)
    routes = os.path.relpath(converted.route_file, out_dir)
    text = ("<configuration>\n  <input>\n"
            f'    <net-file value="{net}"/>\n    <route-files value="{routes}"/>\n'
            "  </input>\n  <time>\n    <step-length value=\"0.1\"/>\n  </time>\n</configuration>\n")
    return atomic_write_text(out_dir / "view.sumocfg", text)


def write_view(scenario: Scenario, converted: ConvertedScenario, out_dir: Path) -> dict[str, Path]:
    """Write `view.sumocfg`, `overlay.png` and `overlay.pdf` into `out_dir`."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    import sumolib

    out_dir = Path(out_dir)
    out_dir.mkdir(parents=True, exist_ok=True)
    cfg = write_sumocfg(converted, out_dir)
    net = sumolib.net.readNet(str(converted.net_file), withInternal=True)
    fig, ax = plt.subplots(figsize=(9, 9))
    for poly in getattr(converted.drivable.polygon, "geoms", [converted.drivable.polygon]):
        if poly.is_empty:
            continue
        x, y = poly.exterior.xy
        ax.fill(x, y, color="0.92", zorder=0)
        for hole in poly.interiors:  # blocks enclosed by roads are not drivable
            hx, hy = hole.xy
            ax.fill(hx, hy, color="white", zorder=0)
    for lane in scenario.map.lanes:
        xy = lane.centerline
        ax.plot(xy[:, 0], xy[:, 1], color="tab:blue", lw=2.5, alpha=0.35, zorder=1)
    for edge in net.getEdges(withInternal=True):
        internal = edge.getFunction() == "internal"
        for lane in edge.getLanes():
            s = np.asarray(lane.getShape())
            ax.plot(s[:, 0], s[:, 1], color="tab:orange" if internal else "tab:red", lw=0.8, zorder=2)
    ego = scenario.ego
    xy = ego.xy[ego.valid]
    ax.plot(xy[:, 0], xy[:, 1], color="k", lw=1.5, ls="--", zorder=3)
    ax.set_aspect("equal")
    ax.set_title(f"{scenario.scenario_id}: source lanes (blue), SUMO lanes (red), junction links (orange), ego (dashed)",
                 fontsize=8)
    paths = {"sumocfg": cfg}
    for ext in ("png", "pdf"):
        paths[ext] = atomic_write(out_dir / f"overlay.{ext}", lambda p, e=ext: fig.savefig(p, format=e, dpi=150))
    plt.close(fig)
    return paths
