"""EnvWorkers: whole jobs per worker process on real SUMO; a crashed worker is restarted and its job rerun."""

from __future__ import annotations

import numpy as np
import psutil
import pytest

from srpl_sumo.env import EnvWorkers, env_factory
from srpl_sumo.scenario.synthetic import generate_set

from .workers_jobs import always_raise, die_first_time, drive


@pytest.fixture(scope="module")
def env_kwargs(tmp_path_factory):
    return {"scenario_objects": generate_set("nuplan-like", 2, seed=1), "traffic": "reactive",
            "cache_root": str(tmp_path_factory.mktemp("nets"))}


def _gone(pids: list[int]) -> bool:
    return not any(psutil.pid_exists(p) and psutil.Process(p).status() != psutil.STATUS_ZOMBIE for p in pids)


def test_jobs_run_in_their_own_processes_and_match_in_process_runs(env_kwargs):
    jobs = [{"seed": 5, "steps": 30}, {"seed": 6, "steps": 30}]
    with EnvWorkers([env_factory(env_kwargs) for _ in range(2)]) as workers:
        pids = workers.worker_pids()
        out = workers.run(drive, jobs)
        assert [o["pid"] for o in out] == pids and len(set(pids)) == 2
        again = workers.run(drive, jobs)  # workers keep their env (and SUMO) between jobs
        assert [o["pid"] for o in again] == pids
    assert _gone(pids)
    with EnvWorkers([env_factory(env_kwargs)], in_process=True) as local:
        ref = local.run(drive, jobs[1:])[0]
    np.testing.assert_array_equal(ref["obs"], out[1]["obs"])  # same seed, same actions: same trajectory
    np.testing.assert_array_equal(out[1]["obs"], again[1]["obs"])


def test_a_killed_worker_is_restarted_and_its_job_rerun(env_kwargs):
    jobs = [{"seed": 5, "steps": 20}, {"seed": 6, "steps": 20, "victim": True}]
    with EnvWorkers([env_factory(env_kwargs) for _ in range(2)]) as workers:
        before = workers.worker_pids()
        out = workers.run(die_first_time, jobs)
        assert workers.restarts == 1 and "died" in workers.restart_log[0]
        assert [o["attempt"] for o in out] == [0, 1]
        after = workers.worker_pids()
        assert after[0] == before[0] and after[1] != before[1]
        assert workers.run(drive, jobs)[1]["pid"] == after[1]  # the run goes on
    assert _gone(before + after)


def test_a_job_that_fails_twice_ends_the_run_in_one_line(env_kwargs):
    with EnvWorkers([env_factory(env_kwargs)]) as workers, pytest.raises(RuntimeError) as err:
        workers.run(always_raise, [{}])
    msg = str(err.value)
    assert "\n" not in msg and "worker 0: the job failed twice" in msg and "broken job (attempt 1)" in msg
