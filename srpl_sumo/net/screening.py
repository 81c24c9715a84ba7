"""Scenario screening: which scenarios are driving tasks, and why the others are not.

A scenario is screened out when its ego is parked (logged path under `MIN_EGO_PATH_M`, see
`scenario.validate.screen_reason`) or when the network stage cannot route the ego's logged path
(no connected route through the converted network explains it; an off-map ego when the network stage found
the drive mostly off the drivable area). Each reason is one line,
`PATH: FIELD: reason`, like every other data error.
"""

from __future__ import annotations

import os
from pathlib import Path
from collections.abc import Sequence

from ..scenario.errors import ScenarioError
from ..scenario.model import Scenario
from ..scenario.validate import screen_reason
from .settings import NetSettings


def unroutable_reason(scenario: Scenario, converted: object) -> str | None:
    """One line when the converted scenario has no route for the ego, else None. An ego the network stage
    classed off-map (`VehiclePlan.kind`: under `NetSettings.off_map_fraction` of its positions on the drivable
    area, so never given a route) is named so: the map has no road for its drive."""
    if getattr(converted, "ego_route_id", None):
        return None
    where = scenario.source_path or scenario.scenario_id
    plan = getattr(converted, "ego_plan", None)
    if plan is not None and plan.kind == "off_map":
        return str(ScenarioError(where, f"tracks[{scenario.ego_id}]",
                                 f"off-map ego: {plan.valid_fraction_on_road:.0%} of its logged positions on the mapped "
                                 "road, and no route explains it (a car park or driveway with no lane; no driving task)"))
    return str(ScenarioError(where, f"tracks[{scenario.ego_id}]",
                             "ego path cannot be routed on the converted network (no driving task)"))


def screen_scenario(scenario: Scenario, cache_root: str | os.PathLike | None = "sumo_nets",
                    settings: NetSettings | None = None) -> str | None:
    """The reason `scenario` is no driving task, or None. `cache_root=None` skips the routing check
    (no conversion); otherwise the scenario is converted (cached) and its ego route checked."""
    reason = screen_reason(scenario)
    if reason is not None or cache_root is None:
        return reason
    from .convert import convert

    return unroutable_reason(scenario, convert(scenario, Path(cache_root), settings))


def screen_scenarios(items: Sequence[Scenario | str | os.PathLike], cache_root: str | os.PathLike | None = "sumo_nets",
                     settings: NetSettings | None = None) -> tuple[list, list[dict]]:
    """Split scenarios (objects or files) into the driving tasks and the screened-out ones.

    Returns (kept items, screened rows `{"scenario": id or path, "reason": line, "kind": screen_kind}`); unreadable files are
    screened out with their read error, so a batch goes on with the rest."""
    from ..scenario import load

    kept, screened = [], []
    for item in items:
        try:
            s = item if isinstance(item, Scenario) else load(item)
            reason = screen_scenario(s, cache_root, settings)
        except (ScenarioError, OSError, RuntimeError, ValueError) as e:
            reason, s = " ".join(str(e).split()), None
        if reason is None:
            kept.append(item)
        else:
            name = s.scenario_id if s is not None else str(item)
            screened.append({"scenario": name, "reason": reason, "kind": screen_kind(reason)})
    return kept, screened


def screen_kind(reason: str) -> str:
    """"parked ego", "off-map ego", "unroutable ego" or "unreadable": the reason's class, for counts."""
    if "parked ego" in reason:
        return "parked ego"
    if "off-map ego" in reason:
        return "off-map ego"
    if "cannot be routed" in reason:
        return "unroutable ego"
    return "unreadable"


def screening_summary(screened: Sequence[dict]) -> str:
    """One line for a report: how many were screened out and why (reasons without the path)."""
    if not screened:
        return "screened out: 0"
    kinds: dict[str, int] = {}
    for row in screened:
        why = row.get("kind") or screen_kind(row["reason"])
        kinds[why] = kinds.get(why, 0) + 1
    return f"screened out: {len(screened)} (" + "; ".join(f"{n} x {k}" for k, n in sorted(kinds.items())) + ")"
