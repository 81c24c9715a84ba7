"""The index's driving check: the median validation SR of the agents in Table I, flagged below 0.5."""

import pandas as pd

from srpl_sumo.harness.report_builder import DRIVES_SR, driving_check


def _episodes(agent: str, train: str, evaluated: str, successes: list[int]) -> pd.DataFrame:
    return pd.DataFrame({"success": successes, "agent": agent, "train_dataset": train, "eval_dataset": evaluated})


def test_median_over_in_distribution_agent_cells_flags_agents_that_do_not_drive():
    expert = _episodes("Expert", "", "womd", [1, 1])
    cells = [_episodes("PPOLag", "womd", "womd", [1, 1, 1, 0]), _episodes("CPO", "womd", "womd", [0, 0, 0, 1]),
             _episodes("PPOLag", "nuplan", "nuplan", [0, 0, 0, 0])]
    cross = _episodes("PPOLag", "womd", "nuplan", [1, 1, 1, 1])  # Table II: not counted
    line = driving_check([expert, *cells, cross])
    assert "3 agent x dataset cells" in line and "median 0.25" in line and "range 0.00-0.75" in line
    assert f"below {DRIVES_SR}" in line
    good = driving_check([expert, cells[0], _episodes("CPO", "womd", "womd", [1, 1, 0, 1])])
    assert "median 0.75" in good and "below" not in good
    assert driving_check([expert]) is None
