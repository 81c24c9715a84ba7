"""CPO's two step rules on problems small enough to solve by hand (F = I, so x = g and p = b)."""

from __future__ import annotations

import math

import pytest
import torch

from srpl_sumo.algos import CPOConfig
from srpl_sumo.algos.cpo import cpo_direction

DELTA = 0.01
G = torch.tensor([1.0, 0.0], dtype=torch.float64)
B1 = torch.tensor([1.0, 1.0], dtype=torch.float64) / math.sqrt(2)  # unit cost gradient, g.b = 1/sqrt(2)
B_PERP = torch.tensor([1.0, -1.0], dtype=torch.float64) / math.sqrt(2)


def _solve(c: float, direction: str):
    return cpo_direction(G, B1, G, B1, float(G @ G), c=c, target_kl=DELTA, direction=direction)


def _best_feasible(c: float) -> torch.Tensor:
    """Brute-force optimum of max g.d s.t. c + b.d <= 0, |d|^2 / 2 <= delta: where b.d = -c meets the circle."""
    t = math.sqrt(2 * DELTA - c ** 2)
    return max((-c * B1 + t * B_PERP, -c * B1 - t * B_PERP), key=lambda v: float(G @ v))


def test_default_is_omnisafes():
    assert CPOConfig().direction == "omnisafe"
    with pytest.raises(ValueError, match="CPOConfig.direction: must be 'omnisafe' or 'exact'"):
        CPOConfig(direction="achiam")


def test_case_1_omnisafe_takes_the_trpo_step_exact_projects():
    # c = 0.05, r = g.p = 1/sqrt2, s = 1, q = 1: A = 0.5, B = 0.02 - 0.0025 = 0.0175 -> case 1.
    # OmniSafe: lambda_a = sqrt(A/B) = 5.345, lambda_b = sqrt(q / 2 delta) = 7.071, lambda_mid = r/c = 14.142;
    # clamp: lambda_a -> 14.142, lambda_b -> 7.071; f_a(14.142) = -0.1768 < f_b(7.071) = -0.1414 -> lambda* = 7.071;
    # nu* = max(7.071 * 0.05 - 0.7071, 0) = 0 -> step = x / 7.071 = (0.1414, 0): the plain TRPO step.
    omni = _solve(0.05, "omnisafe")
    assert omni.case == 1
    assert omni.lambda_star == pytest.approx(math.sqrt(50), rel=1e-6) and omni.nu_star == 0.0
    torch.testing.assert_close(omni.direction, torch.tensor([math.sqrt(0.02), 0.0], dtype=torch.float64),
                               rtol=1e-6, atol=1e-9)
    assert 0.05 + float(B1 @ omni.direction) > 0.1  # violates the linearised constraint it was asked to meet
    exact = _solve(0.05, "exact")
    assert exact.case == 1
    torch.testing.assert_close(exact.direction, _best_feasible(0.05), rtol=1e-5, atol=1e-6)
    assert 0.05 + float(B1 @ exact.direction) == pytest.approx(0.0, abs=1e-6)


def test_case_2_with_aligned_gradients_omnisafe_steps_downhill():
    # c = -0.05 (satisfied), B = 0.0175 >= 0 -> case 2; lambda_mid = r / c = -14.142 < 0, so OmniSafe's
    # clamp(lambda_a, 0, -14.142) returns -14.142; f_a(-14.142) = 0.1768 > f_b(7.071) = -0.1414 -> lambda* < 0;
    # nu* ~ 0 -> step = x / lambda* = (-0.0707, 0), against the reward gradient.
    omni = _solve(-0.05, "omnisafe")
    assert omni.case == 2
    assert omni.lambda_star == pytest.approx(-math.sqrt(200), rel=1e-6)
    torch.testing.assert_close(omni.direction, torch.tensor([-math.sqrt(0.005), 0.0], dtype=torch.float64),
                               rtol=1e-5, atol=1e-6)
    assert float(G @ omni.direction) < 0
    exact = _solve(-0.05, "exact")
    torch.testing.assert_close(exact.direction, _best_feasible(-0.05), rtol=1e-5, atol=1e-6)
    assert float(G @ exact.direction) > 0


def test_directions_agree_where_the_sign_does_not_matter():
    # cases 3 (trust region inside the safe set) and 0 (recovery) do not use r
    b = torch.tensor([0.0, 1.0], dtype=torch.float64)
    for c in (-1.0, 1.0):
        a = cpo_direction(G, b, G, b, 1.0, c=c, target_kl=DELTA, direction="omnisafe")
        e = cpo_direction(G, b, G, b, 1.0, c=c, target_kl=DELTA, direction="exact")
        assert a.case == e.case and a.case in (0, 3)
        torch.testing.assert_close(a.direction, e.direction)
