"""Why a logged drive is judged out of road under `rules=paper`: per task, the logged ego's footprint
against the drivable area of its conversion, step by step, with a picture.

    python benchmarks/checks/offroad_probe.py TASK [TASK ...] [--pics DIR] [--csv rows.csv]

TASK is a scenario file (its own ego) or FILE@TRACK (another logged vehicle as the ego, as
`expert_other_egos.py` names its tasks). Per task: the steps with a footprint corner outside the area,
the first of them, how far out the worst corner lies, whether the box centre is inside, whether the
segment from the centre to that corner crosses a road edge (a kerb: the driver left the road) or not (the
area misses road), and the distances from the centre to the nearest car-lane centreline and road edge.
The area is the map's (`build_drivable_area`, the conversion's), without the task's own logged drive that the
env's judge adds under `logged_drive_is_road`: the probe shows what the map misses.
`--pics`: one PNG per task around the first step out (area grey, lane centrelines blue, road edges black,
other vehicles' logged drives, i.e. the evidence, light orange; the ego's boxes, red where out).
"""

from __future__ import annotations

import argparse
import csv
import sys
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parents[2]


def probe(task: str, pics: Path | None, settings=None) -> dict:
    import shapely

    from srpl_sumo.env.config import DrivingConfig
    from srpl_sumo.env.prepare import ego_log, ego_params, logged_footprints
    from srpl_sumo.net.drivable import build_drivable_area
    from srpl_sumo.net.road_surface import edge_segments
    from srpl_sumo.scenario import load_task

    s = load_task(task)
    area = build_drivable_area(s, settings)
    log, _ = ego_log(s)
    boxes = logged_footprints(log, ego_params(DrivingConfig(), s.ego.mean_length_m(), s.ego.mean_width_m()))
    inside = area.contains(boxes.reshape(-1, 2)).reshape(len(log), 4)
    out_steps = np.flatnonzero(~inside.all(axis=1))
    row = {"task": task, "steps": len(log), "steps_out": len(out_steps), "first_out": "", "corner_out_m": "",
           "centre_in": "", "crosses_edge": "", "lane_centre_m": "", "edge_m": ""}
    edges = edge_segments(s)
    lanes = np.array([shapely.LineString(ln.centerline[:, :2]) for ln in s.map.lanes
                      if ln.lane_type.carries_cars and len(ln.centerline) >= 2], dtype=object)
    edge_lines = shapely.linestrings(edges.reshape(-1, 2, 2)) if len(edges) else np.array([])
    if len(out_steps):
        k = int(out_steps[0])
        corners = boxes[k][~inside[k]]
        dist = shapely.distance(area.polygon, shapely.points(corners))
        centre = shapely.points(log[k, :2])
        seg = shapely.linestrings([log[k, :2], corners[int(np.argmax(dist))]])  # centre to the worst corner
        row.update(first_out=k, corner_out_m=round(float(dist.max()), 3),
                   centre_in=bool(area.contains(log[k, None, :2])[0]),
                   crosses_edge=bool(len(edge_lines) and shapely.intersects(edge_lines, seg).any()),
                   lane_centre_m=round(float(shapely.distance(lanes, centre).min()) if len(lanes) else np.inf, 2),
                   edge_m=round(float(shapely.distance(edge_lines, centre).min()) if len(edge_lines) else np.inf, 2))
    else:  # no step out: draw the step whose box centre comes nearest the area's outline
        k = int(np.argmin(shapely.distance(area.polygon.boundary, shapely.points(boxes.mean(axis=1)))))
    if pics is not None:
        _picture(pics / f"{task_name(task)}.png", s, area, boxes, inside, k, edges)
    return row


def task_name(task: str) -> str:
    """A file name for a task: the file's stem, with `@TRACK` when it names one."""
    path, at, track = task.rpartition("@")
    return f"{Path(path).stem}@{track}" if at and path else Path(task).stem


def _picture(path: Path, s, area, boxes, inside, k: int, edges: np.ndarray) -> None:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    import shapely

    from srpl_sumo.scenario.model import ObjectType

    cx, cy = boxes[k].mean(axis=0)
    r = 25.0
    fig, ax = plt.subplots(figsize=(7, 7), dpi=110)
    for poly in shapely.get_parts(area.polygon):
        ax.fill(*poly.exterior.xy, color="0.82", zorder=0)
        for hole in poly.interiors:
            ax.fill(*hole.xy, color="white", zorder=0)
    for t in s.tracks:
        if t.id == s.ego_id or t.object_type is not ObjectType.VEHICLE:
            continue
        ok = t.valid
        ax.plot(t.x[ok], t.y[ok], color="orange", alpha=0.35, lw=1, zorder=1)
    for ln in s.map.lanes:
        if ln.lane_type.carries_cars and len(ln.centerline) >= 2:
            ax.plot(ln.centerline[:, 0], ln.centerline[:, 1], color="tab:blue", lw=0.8, zorder=2)
    for e in edges:
        ax.plot(e[[0, 2]], e[[1, 3]], color="black", lw=1.2, zorder=3)
    for i in range(0, len(boxes), 5):
        b = np.vstack([boxes[i], boxes[i][:1]])
        ax.plot(b[:, 0], b[:, 1], color="red" if not inside[i].all() else "tab:green", lw=0.7, zorder=4)
    b = np.vstack([boxes[k], boxes[k][:1]])
    ax.plot(b[:, 0], b[:, 1], color="red", lw=2.2, zorder=5)
    ax.set_xlim(cx - r, cx + r)
    ax.set_ylim(cy - r, cy + r)
    ax.set_aspect("equal")
    ax.set_title(f"{s.scenario_id[-48:]}\nstep {k}: {int((~inside[k]).sum())} corner(s) out", fontsize=9)
    path.parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(path)
    plt.close(fig)


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("tasks", nargs="+", help="FILE or FILE@TRACK")
    ap.add_argument("--pics", default=None, help="write one PNG per task here")
    ap.add_argument("--csv", default=None, help="also write the rows here")
    ap.add_argument("--set", action="append", default=[], metavar="FIELD=VALUE",
                    help="a NetSettings field for the area (repeatable), e.g. --set lane_gap_fill_m=8")
    args = ap.parse_args()
    sys.path.insert(0, str(ROOT))
    import dataclasses

    from srpl_sumo.net.settings import NetSettings
    from srpl_sumo.scenario import ScenarioError

    settings = NetSettings()
    for item in args.set:
        name, _, value = item.partition("=")
        field = {f.name: f for f in dataclasses.fields(NetSettings)}.get(name)
        if field is None:
            ap.error(f"--set {item}: NetSettings has no field {name!r}")
        old = getattr(settings, name)
        settings = dataclasses.replace(settings, **{name: type(old)(value == "True" if isinstance(old, bool) else value)})

    rows = []
    for task in args.tasks:
        try:
            rows.append(probe(task, Path(args.pics) if args.pics else None, settings))
        except (ScenarioError, ValueError, OSError) as e:
            print(f"{task}: FAILED: {e}")
            continue
        print(" ".join(f"{k}={v}" for k, v in rows[-1].items()), flush=True)
    if args.csv and rows:
        import io

        from srpl_sumo.utils.io import atomic_write_text

        buf = io.StringIO()
        w = csv.DictWriter(buf, fieldnames=list(rows[0]))
        w.writeheader()
        w.writerows(rows)
        atomic_write_text(Path(args.csv), buf.getvalue())
    return 0


if __name__ == "__main__":
    sys.exit(main())
