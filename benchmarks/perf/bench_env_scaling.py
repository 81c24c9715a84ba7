"""Env step cost against the number of vehicles in the scene (`bench_env.py --scaling`).

Synthetic WOMD-like scenes with 10 / 50 / 100 / 200 / 400 vehicle tracks (the generator's vehicle
target scaled until the placed count is as close as the layout allows; the placed count is printed),
the logged ego replayed (`ego_control="log_replay"`, so every episode runs its full length) with
reactive and replayed background traffic. Per row: vehicles present per step of the log ("in scene",
parked ones included), vehicles SUMO holds per step, the median over repeats of CPU time per env step
and its SUMO / sensors+reward wall-time split. The slope is a least-squares fit of step time on vehicles
in the scene (us per vehicle), with the log-log exponent between the smallest and largest scene (1:
linear; 2 would mean every vehicle is checked against every other) and the quadratic coefficient.
"""

from __future__ import annotations

import dataclasses
import tempfile
import time

import numpy as np

TARGETS = (10, 50, 100, 200, 400)


def scene(target: int, seed: int = 0):
    """A WOMD-like scenario with about `target` vehicle tracks (the ego included)."""
    from srpl_sumo.scenario import ObjectType
    from srpl_sumo.scenario import synthetic as syn

    base = syn.FLAVOUR_SPECS["womd-like"]
    mean, best = float(target), None
    try:
        for _ in range(5):
            syn.FLAVOUR_SPECS["womd-like"] = dataclasses.replace(base, vehicles_mean=mean)
            sc = syn.generate_scenario("womd-like", seed, index=0)
            got = sum(t.object_type == ObjectType.VEHICLE for t in sc.tracks)
            if best is None or abs(got - target) < abs(best[1] - target):
                best = (sc, got)
            if got == target or got == 0:
                break
            mean *= target / got
    finally:
        syn.FLAVOUR_SPECS["womd-like"] = base
    return best


def in_scene(sc) -> float:
    """Vehicles present (valid) per step of the log, averaged over the steps."""
    from srpl_sumo.scenario import ObjectType

    valid = [t.valid for t in sc.tracks if t.object_type == ObjectType.VEHICLE]
    return float(np.mean(np.sum(valid, axis=0))) if valid else 0.0


def _episode_cpu(env, seed: int) -> tuple[list[float], float, float, list[int]]:
    import libsumo

    env.reset(seed=seed)
    env.timings.update(sumo_s=0.0, sensors_s=0.0, steps=0)
    per_step, counts, done = [], [], False
    while not done:
        t = time.process_time()
        _, _, term, trunc, _ = env.step(np.zeros(2))
        per_step.append(time.process_time() - t)
        try:
            counts.append(libsumo.vehicle.getIDCount())
        except libsumo.FatalTraCIError:
            pass  # the simulation already closed at the episode's end
        done = term or trunc
    return per_step, env.timings["sumo_s"], env.timings["sensors_s"], counts


def run(args) -> int:
    from srpl_sumo.env.driving_env import DrivingConfig, ScenarioDrivingEnv

    rows = []
    with tempfile.TemporaryDirectory(prefix="bench-scaling-") as cache:
        for target in TARGETS:
            sc, placed = scene(target)
            for traffic in ("reactive", "replay"):
                env = ScenarioDrivingEnv(scenario_objects=[sc], traffic=traffic, cache_root=cache,
                                         config=DrivingConfig(ego_control="log_replay"))
                try:
                    _episode_cpu(env, 0)  # conversion, SUMO start
                    reps = [_episode_cpu(env, r + 1) for r in range(args.repeats)]
                finally:
                    env.close()
                steps = [len(r[0]) for r in reps]
                rows.append({"target": target, "tracks": placed, "traffic": traffic, "in_scene": in_scene(sc),
                             "in_sumo": float(np.mean([np.mean(r[3]) if r[3] else 0.0 for r in reps])),
                             "step_ms": float(np.median([1e3 * sum(r[0]) / len(r[0]) for r in reps])),
                             "sumo_ms": float(np.median([1e3 * r[1] / n for r, n in zip(reps, steps)])),
                             "sensors_ms": float(np.median([1e3 * r[2] / n for r, n in zip(reps, steps)])),
                             "steps": steps[0]})
    print(f"{'target':>6} {'tracks':>6} {'in scene':>8} {'traffic':>8} {'in SUMO':>7} {'step CPU ms':>11} "
          f"{'SUMO wall ms':>12} {'sensors wall ms':>15} {'steps':>5}")
    for r in rows:
        print(f"{r['target']:>6} {r['tracks']:>6} {r['in_scene']:>8.1f} {r['traffic']:>8} {r['in_sumo']:>7.1f} "
              f"{r['step_ms']:>11.3f} {r['sumo_ms']:>12.3f} {r['sensors_ms']:>15.3f} {r['steps']:>5}")
    for traffic in ("reactive", "replay"):
        sel = [r for r in rows if r["traffic"] == traffic]
        x = np.array([r["in_scene"] for r in sel])
        y = np.array([r["step_ms"] for r in sel])
        slope, icpt = np.polyfit(x, y, 1)
        r2 = 1 - np.sum((y - (slope * x + icpt)) ** 2) / max(np.sum((y - y.mean()) ** 2), 1e-12)
        lo, hi = sel[0], sel[-1]
        expo = np.log(hi["step_ms"] / lo["step_ms"]) / np.log(hi["in_scene"] / max(lo["in_scene"], 1e-9))
        quad = np.polyfit(x, y, 2)[0]
        print(f"{traffic}: slope {1e3 * slope:.2f} us per vehicle in the scene, intercept {icpt:.3f} ms, "
              f"R^2 {r2:.3f}; log-log exponent {lo['in_scene']:.0f} -> {hi['in_scene']:.0f} vehicles: {expo:.2f}; "
              f"quadratic term {1e6 * quad:.4f} ns per vehicle^2")
    print(f"(CPU time, median of {args.repeats} episodes per row; the machine may be shared)")
    return 0
