"""--plan: the cost model's schedule, the paper preset's counts, the command line; the progress counters."""

from __future__ import annotations

import importlib.util
import json
from dataclasses import asdict
from pathlib import Path

import pytest

from srpl_sumo.harness import PRESETS, Cell, matrix_cells
from srpl_sumo.harness.plan import Throughput, cell_cpu_seconds, cell_seconds, make_plan, simulate_wall
from srpl_sumo.harness.progress import MatrixProgress, training_steps_done
from srpl_sumo.utils.io import atomic_write_text

ROOT = Path(__file__).resolve().parents[2]
TP = Throughput(collect_s_per_step=1 / 300, update_s_per_step={"base": 1 / 600, "srpl": 1 / 400},
                eval_s_per_step=1 / 300, episode_steps=90, convert_s_per_scenario=1.0, cell_start_s=2.0,
                checkpoint_bytes={"base": 1_000_000, "srpl": 3_000_000}, net_bytes_per_scenario=50_000,
                scenario_bytes=20_000, source="test figures")


def test_schedule_follows_dependencies_and_cpus():
    cells = [Cell("d", "data"), Cell("t1", "train", {"num_workers": 2}, ("d",)), Cell("t2", "train", {}, ("d",)),
             Cell("e1", "eval", {}, ("t1",)), Cell("e2", "eval", {}, ("t2",))]
    secs = {"d": 1.0, "t1": 10.0, "t2": 4.0, "e1": 1.0, "e2": 1.0}
    # one CPU: everything in a row
    assert simulate_wall(cells, secs, 1) == pytest.approx(17.0)
    # two CPUs: t1 takes both, then t2 and e1 side by side, then e2
    assert simulate_wall(cells, secs, 2) == pytest.approx(1 + 10 + 4 + 1)
    # three: t1 (2 CPUs) and t2 together; e2 after t2, e1 after t1
    assert simulate_wall(cells, secs, 3) == pytest.approx(1 + 10 + 1)


def test_local_schedule_starts_a_cell_per_slot_and_shares_the_cores():
    """The local backend runs `--workers` cells at once whatever their CPUs (the runner's rule), so two-worker
    runs on 2 cores go side by side and each fills the cores the other's serial update leaves idle."""
    cells = [Cell("t1", "train", {"num_workers": 2}), Cell("t2", "train", {"num_workers": 2})]
    secs = {"t1": 10.0, "t2": 10.0}
    busy = {"t1": 15.0, "t2": 15.0}  # alone, each keeps 1.5 cores busy (collection on 2, the update on 1)
    assert simulate_wall(cells, secs, 2) == pytest.approx(20.0)  # Ray: one at a time
    assert simulate_wall(cells, secs, 2, slots=2, cpu_seconds=busy) == pytest.approx(15.0)  # 30 core-s on 2
    assert simulate_wall(cells, secs, 4, slots=2, cpu_seconds=busy) == pytest.approx(10.0)  # cores to spare
    assert simulate_wall(cells, secs, 2, slots=1, cpu_seconds=busy) == pytest.approx(20.0)  # --workers 1
    # a short cell leaves: the long one speeds up for the rest of its work
    cells = [Cell("a", "train"), Cell("b", "train")]
    got = simulate_wall(cells, {"a": 2.0, "b": 10.0}, 1, slots=2)
    assert got == pytest.approx(12.0)  # 1 core: a and b at half speed until a's 2 s done at 4 s, then b alone


def test_s2c_training_is_priced_per_epoch_not_per_step():
    """The S2C makes `updates_per_epoch` minibatch steps per learner epoch whatever the epoch's size."""
    tp = Throughput(**{**asdict(TP), "s2c_s_per_epoch": 1.0})
    big_epochs = tp.train_s(1_200_000, True, 2, epochs=60)
    small_epochs = tp.train_s(1_200_000, True, 2, epochs=600)
    assert small_epochs - big_epochs == pytest.approx(540.0)
    assert tp.train_s(1_200_000, False, 2, epochs=60) == TP.train_s(1_200_000, False, 2)  # a baseline pays none
    cell = Cell("t", "train", {"algo": "cpo", "srpl": True, "total_steps": 40_000, "steps_per_epoch": 20_000,
                               "num_workers": 1})
    assert cell_seconds(cell, PRESETS["smoke"], tp) == pytest.approx(TP.train_s(40_000, True, 1) + 2.0)


def test_paper_plan_counts_the_study():
    spec = PRESETS["paper"]
    plan = make_plan(spec, TP, local_cpus=2, cluster_cpus=64)
    assert plan.cells == {"data": 2, "eval": 402, "obs": 1, "train": 80, "stab": 40}
    assert plan.env_steps_train == 80 * 3_840_000
    # Expert on both sets, every agent in-distribution and cross-dataset, WOMD agents at 6 noise levels on 500
    # scenarios (sigma 0 on 500 is its own cell), the stabilisation observations drive the 1,000 WOMD ones
    assert plan.eval_episodes == 2 * 1000 + 80 * 2 * 1000 + 40 * 6 * 500 + 1000
    assert plan.checkpoint_bytes == 40 * 1_000_000 + 40 * 3_000_000
    assert plan.net_bytes_per_node == 12_000 * 50_000
    # 64 CPUs: 16 four-CPU training runs at a time, 5 waves after the data cells
    one_run, data = TP.train_s(3_840_000, True, 4), 2.0 + 6000 * 1.0
    assert 5 * TP.train_s(3_840_000, False, 4) + data < plan.cluster_wall_s < 6 * one_run + data
    # 2 cores, 2 cells at a time: the cores are never idle while training runs wait, so the whole run takes its
    # CPU time over 2 (the two data cells and the last evaluations leave a core idle at times)
    cells = matrix_cells(spec)
    cpu = sum(cell_cpu_seconds(c, spec, TP) for c in cells)
    assert plan.local_slots == 2 and cpu / 2 <= plan.local_wall_s < cpu / 2 + data
    assert plan.local_wall_s < 80 * TP.train_s(3_840_000, False, 2)  # less than one run at a time
    assert plan.local_wall_s > 10 * plan.cluster_wall_s
    # conversion jobs shorten the data cells
    faster = make_plan(spec, TP, local_cpus=2, cluster_cpus=64, data_jobs=8)
    assert faster.cluster_wall_s < plan.cluster_wall_s - 0.8 * (data - data / 8)


def _cli():
    spec = importlib.util.spec_from_file_location("run_matrix_cli", ROOT / "benchmarks" / "run_matrix.py")
    module = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(module)
    return module


def test_plan_command_prints_and_runs_nothing(tmp_path, monkeypatch, capsys):
    cli = _cli()
    from srpl_sumo.harness.plan import _calibration_key

    store = tmp_path / "calibration.json"
    store.write_text(json.dumps({_calibration_key(PRESETS["paper"]): asdict(TP)}))
    monkeypatch.setattr(cli, "CALIBRATION", store)
    monkeypatch.chdir(tmp_path)
    assert cli.main(["--preset", "paper", "--plan", "--cpus", "64"]) == 0
    text = capsys.readouterr().out
    assert "cells: 2 data, 80 train, 1 obs, 402 eval, 40 stab (525 in all)" in text
    assert "training env steps: 307,200,000 (80 runs x 3,840,000)" in text
    assert "saved test figures" in text and "Ray cluster of 64 CPUs" in text and "checkpoints 152.6 MB" in text
    assert not (tmp_path / "reports" / "paper").exists()


def test_progress_counts_steps_of_running_training_and_finished_evaluations(tmp_path):
    spec = PRESETS["smoke"]
    cells = matrix_cells(spec)
    train = next(c for c in cells if c.kind == "train")
    ev = next(c for c in cells if c.kind == "eval")
    atomic_write_text(tmp_path / "cells" / train.cell_id / "run" / "progress.csv",
                      "epoch,env_steps,x\n1,300,0.5\n")
    assert training_steps_done(tmp_path, train.cell_id) == 300
    bar = MatrixProgress(spec, cells, {ev.cell_id}, tmp_path, enabled=False)
    bar.start(train.cell_id)
    bar.refresh(force=True)
    assert f"env steps 300/{4 * 600:,}" in bar.bar.postfix
    assert f"eval episodes {ev.params['count']}/" in bar.bar.postfix
    bar.finish(train.cell_id, ok=True)
    assert f"env steps 600/{4 * 600:,}" in bar.bar.postfix and "cells 2/21" in bar.bar.postfix
    bar.close()


def test_a_resumed_training_cell_does_not_count_its_earlier_epochs_as_this_runs_rate(tmp_path):
    spec = PRESETS["smoke"]
    cells = matrix_cells(spec)
    train = next(c for c in cells if c.kind == "train")
    csv = tmp_path / "cells" / train.cell_id / "run" / "progress.csv"
    atomic_write_text(csv, "epoch,env_steps,x\n1,300,0.5\n")  # written by the run that stopped
    bar = MatrixProgress(spec, cells, set(), tmp_path, enabled=True)  # a live bar: tqdm keeps its counts
    bar.start(train.cell_id)
    bar.refresh(force=True)
    assert bar.bar.n == bar.bar.initial > 0  # nothing done by this run yet: no rate, no ETA from resumed work
    atomic_write_text(csv, "epoch,env_steps,x\n1,300,0.5\n2,600,0.5\n")  # this run's first epoch
    bar.refresh(force=True)
    assert bar.bar.n > bar.bar.initial and "env steps 600/" in bar.bar.postfix
    bar.close()


def test_expected_update_passes_follow_the_measured_runs():
    from srpl_sumo.algos.config import CPOConfig, P3OConfig, PPOLagConfig
    from srpl_sumo.harness.plan import expected_update_passes

    assert expected_update_passes(PPOLagConfig(), True, 2_000) == pytest.approx(16.0)
    assert 7.5 < expected_update_passes(PPOLagConfig(), True, 20_000) < 8.5  # measured means 8.1 and 8.9
    assert expected_update_passes(P3OConfig(), True, 2_000) == 10.0  # all of P3O's 10
    assert expected_update_passes(CPOConfig(), False, 20_000) == 10.0  # the critics' fixed passes
    spec = PRESETS["quick"]
    tp = Throughput(**{**asdict(TP), "update_s_per_step": {"base": 1e-3, "srpl": 2e-3, "ppo_lag": 5e-3,
                                                           "ppo_lag+srpl": 6e-3}})
    assert tp.update_s("ppo_lag", True) == 6e-3 and tp.update_s("cpo", False) == 1e-3  # unmeasured: the default
    assert tp.train_s(1000, False, 1, "ppo_lag") > tp.train_s(1000, False, 1, "cpo")
    assert spec.steps_per_epoch == 2_000


def test_calibration_is_shared_across_cost_limits_not_across_work():
    from srpl_sumo.harness.plan import _calibration_key

    quick = PRESETS["quick"]
    tighter = quick.narrowed(train_overrides={**quick.train_overrides, "cost_limit": 1.0})
    wider_s2c = quick.narrowed(train_overrides={**quick.train_overrides, "s2c": {"hidden": (256, 256)}})
    assert _calibration_key(tighter) == _calibration_key(quick) != _calibration_key(wider_s2c)
