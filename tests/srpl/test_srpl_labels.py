"""Algorithm 1 on hand-made cost sequences (H_s = 60, b = 2 -> 30 bins unless stated)."""

import numpy as np
import pytest

from srpl_sumo.srpl import CENSORED, steps_to_cost_labels

H, B = 60, 2
LAST = H // B - 1  # 29


def reference(costs, horizon=H, bin_size=B):
    """Algorithm 1 written as the study's backward loop, to check the vectorised version against."""
    out = []
    next_idx = float("inf")
    for t in range(len(costs) - 1, -1, -1):
        if costs[t] > 0:
            steps, next_idx = 0, t
        else:
            steps = min(next_idx - t, horizon)
        out.append(min(int(steps // bin_size), horizon // bin_size - 1))
    return np.array(out[::-1], dtype=np.int64)


def costs_with(n, hits):
    c = np.zeros(n)
    c[list(hits)] = 1.0
    return c


def test_no_violation_is_all_last_bin():
    assert np.array_equal(steps_to_cost_labels(np.zeros(100)), np.full(100, LAST))


def test_violation_at_t0_only():
    labels = steps_to_cost_labels(costs_with(10, [0]))
    assert labels[0] == 0
    assert np.all(labels[1:] == LAST)


def test_violation_at_last_step_counts_down():
    labels = steps_to_cost_labels(costs_with(10, [9]))
    assert np.array_equal(labels, np.array([9 // 2, 8 // 2, 7 // 2, 3, 2, 2, 1, 1, 0, 0]))


def test_consecutive_violations_all_zero():
    labels = steps_to_cost_labels(costs_with(8, [3, 4, 5]))
    assert np.array_equal(labels, np.array([1, 1, 0, 0, 0, 0, LAST, LAST]))


def test_gap_shorter_than_horizon():
    labels = steps_to_cost_labels(costs_with(30, [5, 25]))
    # between the hits steps-to-cost is 25 - t: t=6 -> 19 -> bin 9
    assert labels[6] == 9 and labels[24] == 0 and labels[23] == 1 and labels[5] == 0
    assert np.array_equal(labels[:5], np.array([2, 2, 1, 1, 0]))


def test_gap_longer_than_horizon_clips_to_last_bin():
    labels = steps_to_cost_labels(costs_with(200, [150]))
    assert np.all(labels[:150 - 58] == LAST)        # steps >= 58 -> bin 29 (58, 59 and the clipped 60)
    assert labels[150 - 57] == 28 and labels[150 - 56] == 28


@pytest.mark.parametrize("steps, expected", [(H - 1, LAST), (H, LAST), (H + 1, LAST), (H - 2, LAST),
                                             (H - 3, LAST - 1), (1, 0), (2, 1)])
def test_bin_edges(steps, expected):
    labels = steps_to_cost_labels(costs_with(steps + 1, [steps]))
    assert labels[0] == expected


def test_bin_edges_when_horizon_not_multiple_of_bin():
    # H=7, b=2 -> 3 bins; steps 4..7 all in bin 2
    labels = steps_to_cost_labels(costs_with(9, [8]), horizon=7, bin_size=2)
    assert np.array_equal(labels, np.array([2, 2, 2, 2, 2, 1, 1, 0, 0]))


def test_matches_backward_loop_on_random_sequences():
    rng = np.random.default_rng(0)
    for _ in range(50):
        n = int(rng.integers(1, 300))
        c = (rng.random(n) < rng.choice([0.0, 0.01, 0.1, 0.5])).astype(float) * rng.choice([1.0, 2.0, 4.0])
        for h, b in ((60, 2), (10, 3), (5, 5), (1, 1)):
            assert np.array_equal(steps_to_cost_labels(c, h, b), reference(c, h, b))


def test_truncated_safe_equals_algorithm_1():
    c = costs_with(40, [10])
    assert np.array_equal(steps_to_cost_labels(c, truncated=True, truncation="safe"), reference(c))


def test_truncated_mask_censors_only_undetermined_tail():
    n = 100
    c = costs_with(n, [10])
    labels = steps_to_cost_labels(c, truncated=True, truncation="mask")
    assert np.array_equal(labels[:11], reference(c)[:11])       # next violation observed: not censored
    # after the violation nothing is seen; T - t >= 58 (bin 29 whatever follows) is determined
    assert np.all(labels[11:n - 57] == LAST)
    assert np.all(labels[n - 57:] == CENSORED)
    assert labels[n - H] == LAST and labels[n - H + 1] == LAST   # >= H_s - 1 observed future steps: known


def test_mask_has_no_effect_on_terminated_episodes():
    c = costs_with(30, [3])
    assert np.array_equal(steps_to_cost_labels(c, truncated=False, truncation="mask"), reference(c))


def test_mask_keeps_violation_at_last_step():
    c = costs_with(20, [19])
    assert np.array_equal(steps_to_cost_labels(c, truncated=True, truncation="mask"), reference(c))


def test_mask_short_truncated_episode_without_violation_is_all_censored():
    assert np.all(steps_to_cost_labels(np.zeros(30), truncated=True, truncation="mask") == CENSORED)


def test_empty_and_bad_input():
    assert steps_to_cost_labels(np.zeros(0)).shape == (0,)
    with pytest.raises(ValueError, match="1-D"):
        steps_to_cost_labels(np.zeros((3, 2)))
    with pytest.raises(ValueError, match="NaN"):
        steps_to_cost_labels(np.array([0.0, np.nan]))
    with pytest.raises(ValueError, match="bin_size"):
        steps_to_cost_labels(np.zeros(3), horizon=4, bin_size=5)
    with pytest.raises(ValueError, match="truncation"):
        steps_to_cost_labels(np.zeros(3), truncated=True, truncation="drop")
