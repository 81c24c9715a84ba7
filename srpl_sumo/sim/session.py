"""The one SUMO of this process: started once, reloaded per scenario with an explicit seed.

libsumo runs a single simulation per process, so a session is a process-wide handle: `libsumo.start`
on the first load, `libsumo.load` (much cheaper than a restart) on every later one. Every libsumo
error raised inside a step becomes a `SimulationError` naming the scenario, so the env can end that
episode and carry on.
"""

from __future__ import annotations

import os
import xml.parsers.expat
from dataclasses import dataclass
from pathlib import Path
from typing import Sequence

import libsumo

from ..utils import checks

TraCIException = libsumo.TraCIException


class SimulationError(RuntimeError):
    """SUMO failed during an episode; `str(e)` is one line naming the scenario and the SUMO message."""

    def __init__(self, scenario: str, what: str, reason: object) -> None:
        self.scenario = scenario
        self.what = what
        super().__init__(" ".join(f"{scenario}: {what}: {reason}".split()))


@dataclass(frozen=True)
class SumoOptions:
    """The SUMO options that matter for the co-simulation (see SUMO_NOTES.md)."""

    step_length_s: float = 0.1
    """Simulation step, the log rate."""
    collision_action: str = "warn"
    """What SUMO does on its own collisions; the env computes crashes itself, so nothing is removed."""
    time_to_teleport_s: float = -1.0
    """-1: a jammed vehicle waits instead of jumping ahead."""
    insertion_checks: str = "leaderGap followerGap stop arrivalSpeed pedestrian"
    """SUMO's checks before inserting a vehicle: all but `junction` and `speedLimit`. Reactive vehicles
    follow logged speeds and ignore right of way (the log holds when each crossed), so SUMO refusing a
    logged vehicle that could not stop for a junction, or that drives faster than a lane ahead allows
    ("slow lane ahead"), only turned it into a replayed one and printed an error per episode. Dropping
    both cut such fallbacks and left the expert's SR and cost unchanged (figures in DESIGN.md)."""
    extra_args: tuple[str, ...] = ()
    """Further `--option value` arguments appended verbatim (argument list, never a shell string)."""
    warm_reset: bool = True
    """Loading the scenario that is in memory already clears it instead (every vehicle unsubscribed and
    removed, one empty step) and the new episode runs on from there: a reset several times faster than
    loading the real nets again (`benchmarks/perf/bench_env.py`, cold / warm reset column; figures in DESIGN.md).
    Nothing in the co-simulation reads SUMO's clock or draws from its RNG (sigma 0, speedDev 0, given
    departures), and episodes are bit-identical to ones after a full load (tests/sim/test_warm_reset.py). SUMO's own `simulation.loadState` is not used: it rewinds the
    clock, and SUMO's per-edge memory of failed insertions (keyed by time) then refuses vehicles that a
    fresh load inserts. Another scenario, or a SUMO that failed, always loads from the files."""

    def __post_init__(self) -> None:
        checks.positive_float(self, "step_length_s")
        checks.one_of(self, "collision_action", ("none", "warn", "teleport", "remove"))
        checks.require(bool(self.insertion_checks.strip()), "SumoOptions", "insertion_checks",
                       "must name at least one check (or 'none', or 'all')", self.insertion_checks)


def sumo_command(net_file: str | os.PathLike, route_files: Sequence[str | os.PathLike], seed: int,
                 options: SumoOptions) -> list[str]:
    """The complete SUMO argument list (without the binary) for one scenario."""
    args = ["-n", os.fspath(net_file)]
    if route_files:
        args += ["-r", ",".join(os.fspath(p) for p in route_files)]
    args += [
        "--seed", str(int(seed)),
        "--step-length", repr(float(options.step_length_s)),
        "--default.action-step-length", repr(float(options.step_length_s)),
        "--collision.action", options.collision_action,
        "--collision.check-junctions", "true",
        "--collision.mingap-factor", "0",
        "--time-to-teleport", repr(float(options.time_to_teleport_s)),
        "--insertion-checks", options.insertion_checks,
        "--no-step-log", "true",
        "--no-warnings", "true",
        "--duration-log.disable", "true",
        "--xml-validation", "never",
        "--xml-validation.net", "never",
        "--xml-validation.routes", "never",
        "--begin", "0",
    ]
    return args + list(options.extra_args)


_ACTIVE: "SumoSession | None" = None
_CHECKED: set[tuple[str, int, int]] = set()
_LOADED: tuple[str, ...] | None = None
"""The command line of the simulation in memory (what `load` would load again)."""


def check_input_file(path: str | os.PathLike, what: str) -> None:
    """Fail cleanly on a missing or malformed XML input: libsumo 1.28 segfaults on malformed XML.

    Each (file, size, mtime) is parsed once per process (expat, C speed), so resets stay cheap.
    """
    p = os.fspath(path)
    try:
        st = os.stat(p)
    except OSError as e:
        raise SimulationError(p, what, f"not readable: {e.strerror or e}") from None
    key = (p, st.st_size, st.st_mtime_ns)  # one stat per reset, no path resolution
    if key in _CHECKED:
        return
    parser = xml.parsers.expat.ParserCreate()
    try:
        with open(p, "rb") as f:
            parser.ParseFile(f)
    except xml.parsers.expat.ExpatError as e:
        raise SimulationError(p, what, f"malformed XML: {e}") from None
    except OSError as e:
        raise SimulationError(p, what, f"not readable: {e.strerror or e}") from None
    _CHECKED.add(key)


def _clear_vehicles() -> None:
    """Unsubscribe and remove every vehicle (inserted or pending); one step makes the removals take effect."""
    vehicle = libsumo.vehicle
    for vid in vehicle.getIDList() + libsumo.simulation.getPendingVehicles():
        try:
            vehicle.unsubscribe(vid)
            vehicle.remove(vid)
        except TraCIException:
            pass
    libsumo.simulationStep()
    leftover = vehicle.getIDCount() + len(libsumo.simulation.getPendingVehicles())
    if leftover:
        raise TraCIException(f"{leftover} vehicle(s) left after clearing the scenario for a warm reset")


class SumoSession:
    """Process-wide handle on libsumo; every SUMO call of the project goes through `self.sumo`."""

    def __init__(self, options: SumoOptions | None = None) -> None:
        self.options = options or SumoOptions()
        self.scenario = ""
        self.loads = 0
        self.warm_loads = 0
        self.sumo = libsumo

    @property
    def started(self) -> bool:
        return _ACTIVE is self

    def load(self, net_file: str | os.PathLike, route_files: Sequence[str | os.PathLike], seed: int,
             scenario: str = "") -> None:
        """Load a scenario (starting SUMO on first use); `seed` makes the run reproducible.

        An episode never depends on the one before: either a full `libsumo.load` from the files, or (the
        same scenario again, `SumoOptions.warm_reset`) the loaded one cleared of every vehicle.
        """
        global _ACTIVE, _LOADED
        self.scenario = scenario or Path(net_file).stem
        check_input_file(net_file, "net_file")
        for route_file in route_files:
            check_input_file(route_file, "route_file")
        args = sumo_command(net_file, route_files, seed, self.options)
        key = tuple(args)
        try:
            if self.options.warm_reset and _ACTIVE is not None and _LOADED == key:
                _clear_vehicles()
                _ACTIVE = self
                self.warm_loads += 1
            else:
                _LOADED = None
                if _ACTIVE is None:
                    libsumo.start(["sumo"] + args)
                else:  # also when another handle of this process started it: take its SUMO over
                    libsumo.load(args)
                _ACTIVE, _LOADED = self, key
        except (TraCIException, libsumo.FatalTraCIError) as e:
            _LOADED = None
            raise SimulationError(self.scenario, "load", e) from None
        self.loads += 1

    def step(self) -> None:
        """One simulation step; a SUMO failure becomes a `SimulationError`."""
        try:
            libsumo.simulationStep()
        except (TraCIException, libsumo.FatalTraCIError) as e:
            raise SimulationError(self.scenario, "simulationStep", e) from None

    @property
    def time_s(self) -> float:
        return libsumo.simulation.getTime()

    def close(self) -> None:
        """Shut SUMO down; a later `load` starts a fresh one."""
        global _ACTIVE, _LOADED
        if _ACTIVE is self:
            _LOADED = None
            try:
                libsumo.close()
            except (TraCIException, libsumo.FatalTraCIError):
                pass
            _ACTIVE = None

    def __enter__(self) -> "SumoSession":
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()
