"""Bird's-eye picture of a scenario, to see at a glance what a reader or the generator produced."""

from __future__ import annotations

import os
from pathlib import Path

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt
import numpy as np
from matplotlib.collections import LineCollection, PolyCollection

from ..utils.io import atomic_write
from .model import ObjectType, Scenario, Track

_TRACK_COLOURS = {
    ObjectType.VEHICLE: "tab:blue",
    ObjectType.PEDESTRIAN: "tab:green",
    ObjectType.CYCLIST: "tab:orange",
    ObjectType.OTHER: "tab:gray",
}


def render_scenario(s: Scenario, out_path: str | os.PathLike, *, dpi: int = 150) -> Path:
    """Write a PNG (and a PDF beside it when `out_path` ends in .pdf); returns the path written first.

    Lanes grey (intersection lanes purple), road edges black, road lines light, crosswalks hatched,
    tracks as faded polylines with a box at their first valid step, the ego's logged path in red.
    """
    out_path = Path(out_path)
    png = out_path.with_suffix(".png")
    fig = _figure(s, dpi)
    try:
        atomic_write(png, lambda p: fig.savefig(p, format="png", dpi=dpi))
        if out_path.suffix.lower() == ".pdf":
            atomic_write(out_path, lambda p: fig.savefig(p, format="pdf"))
    finally:
        plt.close(fig)
    return out_path if out_path.suffix.lower() == ".pdf" else png


def _figure(s: Scenario, dpi: int):
    fig, ax = plt.subplots(figsize=(9, 9), dpi=dpi)
    m = s.map
    plain = [lane.centerline for lane in m.lanes if not lane.is_intersection and len(lane.centerline) > 1]
    inter = [lane.centerline for lane in m.lanes if lane.is_intersection and len(lane.centerline) > 1]
    surfaces = [lane.polygon for lane in m.lanes if lane.polygon is not None and len(lane.polygon) > 2]
    if surfaces:
        ax.add_collection(PolyCollection(surfaces, facecolors="0.93", edgecolors="none", zorder=0))
    ax.add_collection(LineCollection(plain, colors="0.6", linewidths=0.6, zorder=1))
    ax.add_collection(LineCollection(inter, colors="tab:purple", linewidths=0.5, alpha=0.6, zorder=1))
    ax.add_collection(
        LineCollection(
            [p.points for p in m.road_lines if len(p.points) > 1],
            colors="goldenrod",
            linewidths=0.4,
            alpha=0.5,
            zorder=1,
        )
    )
    ax.add_collection(
        LineCollection([p.points for p in m.road_edges if len(p.points) > 1], colors="black", linewidths=1.0, zorder=2)
    )
    if m.crosswalks:
        ax.add_collection(
            PolyCollection(
                [p.points for p in m.crosswalks if len(p.points) > 2],
                facecolors="none",
                edgecolors="0.3",
                hatch="////",
                linewidths=0.5,
                zorder=2,
            )
        )
    for t in s.tracks:
        if t.id == s.ego_id or not t.valid.any():
            continue
        _draw_track(ax, t, _TRACK_COLOURS.get(t.object_type, "tab:gray"), alpha=0.45)
    ego = s.ego
    _draw_track(ax, ego, "red", alpha=1.0, linewidth=2.2)
    points = [lane.centerline for lane in m.lanes if len(lane.centerline)]
    points.append(ego.xy[ego.valid])
    xy = np.concatenate(points) if points else np.zeros((1, 2))
    lo, hi = xy.min(axis=0), xy.max(axis=0)
    pad = 0.05 * float(max(hi - lo)) + 5.0
    ax.set_xlim(lo[0] - pad, hi[0] + pad)
    ax.set_ylim(lo[1] - pad, hi[1] + pad)
    ax.set_aspect("equal")
    ax.set_xlabel("x [m]")
    ax.set_ylabel("y [m]")
    ax.set_title(f"{s.scenario_id} ({s.dataset}, {s.num_steps} steps, {len(s.tracks)} tracks)", fontsize=9)
    fig.tight_layout()
    return fig


def _draw_track(ax, t: Track, colour: str, alpha: float, linewidth: float = 1.0) -> None:
    xy = t.xy[t.valid]
    if len(xy) > 1:
        seg = np.stack([xy[:-1], xy[1:]], axis=1)
        fade = np.linspace(0.15, 1.0, len(seg)) * alpha
        rgba = np.array([matplotlib.colors.to_rgba(colour)] * len(seg))
        rgba[:, 3] = fade
        ax.add_collection(LineCollection(seg, colors=rgba, linewidths=linewidth, zorder=3))
    i = int(np.argmax(t.valid))
    c, sn = np.cos(t.heading[i]), np.sin(t.heading[i])
    hl, hw = 0.5 * max(t.length[i], 0.3), 0.5 * max(t.width[i], 0.3)
    corners = np.array([[hl, hw], [hl, -hw], [-hl, -hw], [-hl, hw]])
    box = corners @ np.array([[c, sn], [-sn, c]]) + [t.x[i], t.y[i]]
    ax.add_patch(
        plt.Polygon(
            box, closed=True, facecolor=colour, edgecolor="black", linewidth=0.3, alpha=min(1.0, alpha + 0.3), zorder=4
        )
    )
