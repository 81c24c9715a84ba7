"""Messy real-map geometry (self-touching outlines, spikes, masked vertices) converts instead of ending it."""

from __future__ import annotations

import numpy as np
import pytest
import shapely

from srpl_sumo.net import convert
from srpl_sumo.net.drivable import build_drivable_area
from srpl_sumo.net.shapes import robust_union
from srpl_sumo.scenario.model import Lane, MapData, ObjectType, Polyline, Scenario, Track

_OUTLINES = {
    "spike": [(20, 2), (40, 2), (40, 10), (30, 10), (30, 20), (30 + 1e-12, 10), (20, 10), (20, 2)],
    "self_touching": [(20, 2), (40, 2), (30, 8), (40, 14), (20, 14), (30, 8), (20, 2)],
    "masked_vertex": [(20, 2), (40, 2), (40, 10), (np.nan, np.nan), (20, 10), (20, 2)],
}


def _drive(track_id: str, steps: int = 40) -> Track:
    x = np.linspace(5.0, 60.0, steps)
    z = np.zeros(steps)
    return Track(track_id, ObjectType.VEHICLE, x, z.copy(), z.copy(), np.full(steps, 14.0), z.copy(),
                 np.ones(steps, bool), np.full(steps, 4.5), np.full(steps, 1.9))


def _scene(outline: list, where: str) -> Scenario:
    pts = np.array(outline, dtype=float)
    lane = Lane("l0", np.array([[0.0, 0.0], [100.0, 0.0]]), np.full(2, 3.5), 13.4)
    if where == "driveway":
        m = MapData(lanes=(lane,), other_areas=(Polyline("a", "driveway", pts),))
    else:
        m = MapData(lanes=(lane,), road_edges=(Polyline("e", "ROAD_EDGE_BOUNDARY", pts),))
    return Scenario(f"messy-{where}", "test", 0.1, m, (_drive("ego"),), "ego")


@pytest.mark.parametrize("name", sorted(_OUTLINES))
@pytest.mark.parametrize("where", ["driveway", "road_edge"])
def test_messy_outline_gives_a_valid_area(name: str, where: str) -> None:
    area = build_drivable_area(_scene(_OUTLINES[name], where))
    assert area.polygon.is_valid and area.parts_dropped == 0
    assert area.contains(np.array([[50.0, 0.0]])).all()  # the lane is road
    assert not area.contains(np.array([[50.0, 30.0]])).any()
    if where == "driveway":  # the driveway's body is road, the spike adds nothing
        assert area.contains(np.array([[25.0, 5.0]])).all()
        assert not area.contains(np.array([[30.0, 15.0]])).any()


def test_masked_vertex_outline_converts(tmp_path) -> None:
    c = convert(_scene(_OUTLINES["masked_vertex"], "driveway"), tmp_path)
    assert c.ego_route_edges and c.drivable.contains(np.array([[25.0, 5.0]])).all()


def test_robust_union_repairs_invalid_parts() -> None:
    bad = shapely.Polygon([(0, 0), (10, 0), (10, 10), (5, 10), (5, 20), (5 + 1e-13, 10), (0, 10)])
    assert not bad.is_valid
    with pytest.raises(shapely.errors.GEOSException):
        shapely.union_all([bad, shapely.box(8, 2, 20, 4)])
    union, dropped = robust_union([bad, shapely.box(8, 2, 20, 4)])
    assert dropped == 0 and union.is_valid and union.area == pytest.approx(100 + 20, abs=0.1)
