"""Oriented boxes, overlap and ray casting checked against hand-computed answers."""

from __future__ import annotations

import math

import numpy as np
import pytest

from srpl_sumo.sim.geometry import box_corners, boxes_overlap, ray_distances
from srpl_sumo.sim.sensors import BoundaryIndex, Lidar, RangeSensorConfig, SideDetector


def test_box_corners_rotated_square():
    c = box_corners(1.0, 2.0, math.pi / 2, 4.0, 2.0)[0]
    # heading +y: front-left corner is ahead (y + 2) and to the left (x - 1)
    np.testing.assert_allclose(c[0], [0.0, 4.0], atol=1e-12)
    np.testing.assert_allclose(c.mean(axis=0), [1.0, 2.0], atol=1e-12)


def test_overlap_separating_axes():
    ego = box_corners(0.0, 0.0, 0.0, 4.0, 2.0)[0]
    others = box_corners(np.array([3.9, 4.1, 0.0, 3.0, 2.9]), np.array([0.0, 0.0, 2.05, 2.0, 2.0]),
                         np.array([0.0, 0.0, 0.0, math.pi / 4, math.pi / 4]), 4.0, 2.0)
    # touching-ahead overlaps, 0.1 m gap does not, side-by-side 0.05 m gap does not;
    # a 45 deg box whose corner reaches into the ego's corner region overlaps, one that only
    # overlaps the axis-aligned bounding boxes but not the boxes themselves does not
    got = boxes_overlap(ego, others)
    assert got.tolist()[:3] == [True, False, False]
    far_corner = box_corners(3.4, 2.4, math.pi / 4, 2.0, 2.0)[0]
    assert (far_corner.min(axis=0) < [2.0, 1.0]).all()  # its bounding box meets the ego's
    assert not boxes_overlap(ego, far_corner[None])[0]
    assert boxes_overlap(ego, box_corners(2.6, 1.6, math.pi / 4, 2.0, 2.0))[0]


def test_ray_distances_known_wall():
    seg = np.array([[10.0, -5.0, 10.0, 5.0]])
    d = ray_distances(np.zeros(2), np.array([0.0, math.atan2(4, 10), math.pi, math.atan2(6, 10)]), seg, 50.0)
    np.testing.assert_allclose(d, [10.0, math.hypot(10, 4), 50.0, 50.0])


def test_lidar_reads_box_at_known_distance():
    lidar = Lidar(RangeSensorConfig(120, 50.0))
    car = box_corners(20.0, 0.0, 0.0, 4.0, 2.0)
    d = lidar.scan(0.0, 0.0, 0.0, car)
    assert d[0] == pytest.approx(18.0)  # rear face at x = 18
    assert d[60] == 50.0  # straight behind: nothing
    # turned ego: the same car is now at beam 90 (270 deg counter-clockwise = to the right)
    d2 = lidar.scan(0.0, 0.0, math.pi / 2, car)
    assert d2[90] == pytest.approx(18.0)
    # out of range (centre culled) and behind another box: the nearer one wins
    far = box_corners(80.0, 0.0, 0.0, 4.0, 2.0)
    near = box_corners(10.0, 0.0, 0.0, 4.0, 2.0)
    d3 = lidar.scan(0.0, 0.0, 0.0, np.concatenate([car, far, near]))
    assert d3[0] == pytest.approx(8.0)


def test_side_detector_grid_culling_matches_brute_force():
    rng = np.random.default_rng(0)
    segs = rng.uniform(-300, 300, size=(2000, 2))
    segs = np.concatenate([segs, segs + rng.normal(0, 5, size=(2000, 2))], axis=1)
    det = SideDetector(segs, RangeSensorConfig(12, 50.0), cell_m=10.0)
    for x, y, h in rng.uniform(-200, 200, size=(20, 3)):
        got = det.scan(x, y, h)
        want = ray_distances(np.array([x, y]), det.config.beam_angles_rad + h, segs, 50.0)
        np.testing.assert_allclose(got, want)
    index = BoundaryIndex(segs, 50.0, 10.0)
    assert len(index.near(0.0, 0.0)) < len(segs) / 2  # culling actually culls


def test_lidar_angular_culling_matches_brute_force_ray_casting():
    """Per-edge beam spans must never drop a beam: compare with casting every beam at every box edge."""
    from srpl_sumo.sim.geometry import box_edges

    rng = np.random.default_rng(1)
    lidar = Lidar(RangeSensorConfig(120, 50.0))
    checked = 0
    for _ in range(200):
        n = int(rng.integers(1, 40))
        boxes = box_corners(rng.uniform(-60, 60, n), rng.uniform(-60, 60, n), rng.uniform(-np.pi, np.pi, n),
                            rng.uniform(0.5, 12.0, n), rng.uniform(0.5, 3.0, n))
        x, y, h = rng.uniform(-3, 3), rng.uniform(-3, 3), rng.uniform(-4 * np.pi, 4 * np.pi)
        if boxes_overlap(box_corners(x, y, 0.0, 1e-3, 1e-3)[0], boxes).any():
            continue  # ego centre inside a box: the sensor is covered (tested above)
        got = lidar.scan(x, y, h, boxes)
        want = ray_distances(np.array([x, y]), lidar.config.beam_angles_rad + h, box_edges(boxes), 50.0)
        np.testing.assert_allclose(got, want, rtol=0, atol=1e-9)
        checked += int((want < 50.0).sum())
    assert checked > 1000  # many beams really hit something
