"""Job functions for the EnvWorkers tests (module-level: spawned workers import them by name)."""

from __future__ import annotations

import os
import signal

import numpy as np


def drive(env, job, attempt):
    """Reset with the job's seed and hold the wheel straight for `steps` steps; report who ran it."""
    obs, _ = env.reset(seed=job["seed"])
    total_cost = 0.0
    for _ in range(job["steps"]):
        obs, _, term, trunc, info = env.step(np.zeros(2, np.float32))
        total_cost += info["cost"]
        if term or trunc:
            obs, _ = env.reset()
    return {"pid": os.getpid(), "attempt": attempt, "obs": obs, "cost": total_cost}


def die_first_time(env, job, attempt):
    """A hard crash (as a libsumo segfault would be) on the first attempt only."""
    if attempt == 0 and job.get("victim"):
        os.kill(os.getpid(), signal.SIGKILL)
    return drive(env, job, attempt)


def always_raise(env, job, attempt):
    raise ValueError(f"broken job (attempt {attempt})")
