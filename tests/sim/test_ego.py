"""The kinematic bicycle model against closed-form motion."""

from __future__ import annotations

import math

import numpy as np
import pytest

from srpl_sumo.sim.ego import BicycleModel, EgoParams, EgoState


def test_straight_acceleration_and_braking_limits():
    p = EgoParams(dt_s=0.1)
    m = BicycleModel(p, EgoState(0.0, 0.0, 0.0, 10.0))
    for _ in range(10):
        m.step(np.array([1.0, 0.0]))
    assert m.state.speed_mps == pytest.approx(10.0 + p.max_accel_mps2 * 1.0)
    assert m.state.y == pytest.approx(0.0)
    for _ in range(100):
        m.step(np.array([-5.0, 0.0]))  # clipped to -1: full braking, never reverses
    assert m.state.speed_mps == 0.0


def test_constant_steering_drives_a_circle_of_the_bicycle_radius():
    p = EgoParams(wheelbase_m=2.8, dt_s=0.01)
    m = BicycleModel(p, EgoState(0.0, 0.0, 0.0, 5.0))
    steer = 0.5
    delta = steer * p.max_steer_rad
    beta = math.atan(0.5 * math.tan(delta))
    radius = (0.5 * p.wheelbase_m) / math.sin(beta)
    pts = []
    for _ in range(1000):  # about one lap
        pts.append((m.state.x, m.state.y))
        m.step(np.array([0.0, steer]))
    pts = np.array(pts)
    centre = np.array([0.0, 0.0]) + radius * np.array([-math.sin(beta), math.cos(beta)])
    r = np.hypot(*(pts - centre).T)
    np.testing.assert_allclose(r, radius, rtol=5e-3)
    assert m.state.steer_rad == pytest.approx(delta)


def test_params_validated_and_sized():
    with pytest.raises(ValueError, match="max_steer_rad"):
        EgoParams(max_steer_rad=2.0)
    sized = EgoParams().sized(5.0, 2.0)
    assert (sized.length_m, sized.width_m, sized.wheelbase_m) == (5.0, 2.0, 3.0)
