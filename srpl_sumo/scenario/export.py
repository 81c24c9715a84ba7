"""Export every scenario this project reads as a ScenarioNet dataset folder MetaDrive's ScenarioEnv loads.

MetaDrive 0.4.3 takes a `data_directory` holding `sd_*.pkl` scenario pickles, `dataset_summary.pkl` (file
name -> the scenario's metadata, in the order ScenarioEnv indexes them) and `dataset_mapping.pkl` (file name
-> sub-folder, "" here). Any input this project reads (GPUDrive / Nocturne JSON, raw WOMD TFRecord,
ScenarioNet pickles, a generated synthetic set) goes through the same model, so the export of a ScenarioNet
scene reads back as the same model. A refused scene is one line and the batch goes on; every file is written
atomically and the summary last, so a folder with a summary is complete.
"""

from __future__ import annotations

import dataclasses
import os
import pickle
from collections.abc import Iterable, Iterator
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from .errors import ScenarioError
from .model import ObjectType, Scenario
from .scenarionet import MAPPING_FILE, SUMMARY_FILE, scenario_to_dict, scenarionet_file_name

MANIFEST_FILE = "srpl_export.json"
"""Beside the summary: per exported file its source path, scenario id and steps; per refusal its line."""


@dataclass
class ExportReport:
    """What an export wrote and what it refused (each refusal is the one-line `PATH: FIELD: reason`)."""

    directory: Path
    written: list[dict] = field(default_factory=list)
    refused: list[str] = field(default_factory=list)


def metadrive_refusal(scenario: Scenario) -> str | None:
    """Why MetaDrive could not drive this scene's ego, or None: it drives vehicles only, and a scene needs at
    least two steps of the ego logged."""
    ego = scenario.ego
    if ego.object_type is not ObjectType.VEHICLE:
        return f"ego {ego.id!r} is a {ego.object_type.value}, MetaDrive drives vehicles only"
    if int(ego.valid.sum()) < 2:
        return f"ego {ego.id!r} is logged at fewer than 2 steps"
    return None


def trim_to_ego_start(scenario: Scenario) -> tuple[Scenario, int]:
    """The scene from the ego's first logged step on, and that step. MetaDrive places the ego where the log
    has it at step 0 (an ego logged later would start at a masked, zero position), so an ego that enters
    late starts the exported scene; every track and light is cut at the same step."""
    first = int(np.flatnonzero(scenario.ego.valid)[0])
    if first == 0:
        return scenario, 0
    cut = ("x", "y", "heading", "vx", "vy", "valid", "length", "width")
    tracks = tuple(dataclasses.replace(t, **{k: getattr(t, k)[first:] for k in cut}) for t in scenario.tracks)
    lights = tuple({**light, "states": tuple(light["states"])[first:]} for light in scenario.traffic_lights)
    metadata = dict(scenario.metadata)
    if isinstance(metadata.get("current_time_index"), int):
        metadata["current_time_index"] = max(0, metadata["current_time_index"] - first)
    return dataclasses.replace(scenario, tracks=tracks, traffic_lights=lights, metadata=metadata), first


def fill_ego_gaps(scenario: Scenario) -> Scenario:
    """The scene with the ego's masked samples after its first logged step filled: interpolated between logged
    steps, the last logged pose held after the log ends; `valid` is unchanged. MetaDrive builds the ego's
    route from every position of its track and cuts it at the first jump of over 100 m, so a masked zero
    inside the log (or any masked sample near the map's origin) cut the route short (docs/export_transfer.md).
    This project's own route (`env.prepare.ego_log`) interpolates the same gaps, so both simulators follow one
    route."""
    ego = scenario.ego
    steps = np.arange(ego.num_steps)
    logged = np.flatnonzero(ego.valid)
    if len(logged) == 0 or len(logged) == ego.num_steps - int(logged[0]):
        return scenario
    masked = (steps > logged[0]) & ~ego.valid  # the logged samples stay bit for bit

    def filled(a: np.ndarray, unwrap: bool = False) -> np.ndarray:
        known = np.unwrap(a[logged]) if unwrap else a[logged]
        out = a.copy()
        fill = np.interp(steps[masked], logged, known)  # np.interp holds the end value past the last step
        out[masked] = (fill + np.pi) % (2 * np.pi) - np.pi if unwrap else fill
        return out

    moving = {k: filled(getattr(ego, k)) for k in ("x", "y", "length", "width")}
    moving["heading"] = filled(ego.heading, unwrap=True)
    for k in ("vx", "vy"):  # zero speed once the log has ended: the held pose is standing still
        v = filled(getattr(ego, k))
        v[masked & (steps > logged[-1])] = 0.0
        moving[k] = v
    tracks = tuple(dataclasses.replace(t, **moving) if t.id == ego.id else t for t in scenario.tracks)
    return dataclasses.replace(scenario, tracks=tracks)


def _unique_name(scenario: Scenario, taken: set[str]) -> str:
    name = scenarionet_file_name(scenario)
    if name not in taken:
        return name
    stem, k = name[:-4], 2
    while f"{stem}_{k}.pkl" in taken:
        k += 1
    return f"{stem}_{k}.pkl"


METADRIVE_KINDS = {"road_edge": "ROAD_EDGE_BOUNDARY", "road_line": "ROAD_LINE_SOLID_SINGLE_WHITE",
                   "crosswalk": "CROSSWALK"}
"""GPUDrive's map types under MetaDrive's names. MetaDrive builds nothing for a type it does not know (its side
detector and line tests would see no line at all). A GPUDrive road line has no solid/broken kind; this project
counts it as continuous (`env.lines`), so it goes to MetaDrive as solid."""


def metadrive_kinds(scenario: Scenario) -> Scenario:
    """The scenario with GPUDrive's road edge, road line and crosswalk types renamed to MetaDrive's (other
    kinds, e.g. ScenarioNet's own, are kept)."""
    def renamed(lines):
        return tuple(dataclasses.replace(p, kind=METADRIVE_KINDS.get(p.kind, p.kind)) for p in lines)

    m = scenario.map
    new_map = dataclasses.replace(m, road_edges=renamed(m.road_edges), road_lines=renamed(m.road_lines),
                                  crosswalks=renamed(m.crosswalks))
    return dataclasses.replace(scenario, map=new_map)


def export_scenarios(items: Iterable[tuple[Path | str, Scenario | ScenarioError]], directory: str | os.PathLike,
                     *, on_refusal=None, on_written=None) -> ExportReport:
    """Write each `(source, Scenario)` of `items` into `directory` as a MetaDrive-loadable ScenarioNet dataset;
    `(source, ScenarioError)` items and scenes MetaDrive cannot drive become refusal lines. A scene whose ego enters late starts at its first step; the ego's masked samples are filled
    (`fill_ego_gaps`)."""
    from ..utils.io import atomic_write_bytes, atomic_write_json

    directory = Path(directory)
    directory.mkdir(parents=True, exist_ok=True)
    report = ExportReport(directory)
    summary: dict[str, dict] = {}
    for source, s in items:
        line = None
        if isinstance(s, ScenarioError):
            line = " ".join(str(s).split())
        elif (why := metadrive_refusal(s)) is not None:
            line = str(ScenarioError(str(source), f"tracks[{s.ego_id}]", why))
        if line is not None:
            report.refused.append(line)
            if on_refusal:
                on_refusal(line)
            continue
        s, first_step = trim_to_ego_start(metadrive_kinds(s))
        s = fill_ego_gaps(s)
        name = _unique_name(s, set(summary))
        raw = scenario_to_dict(s)
        atomic_write_bytes(directory / name, pickle.dumps(raw, protocol=4))
        summary[name] = raw["metadata"]
        row = {"file": name, "source": str(source), "scenario_id": s.scenario_id, "dataset": s.dataset,
               "steps": s.num_steps, "first_step": first_step, "tracks": len(s.tracks), "lanes": len(s.map.lanes)}
        report.written.append(row)
        if on_written:
            on_written(directory / name)
    atomic_write_json(directory / MANIFEST_FILE, {"written": report.written, "refused": report.refused})
    atomic_write_bytes(directory / MAPPING_FILE, pickle.dumps({k: "" for k in summary}, protocol=4))
    atomic_write_bytes(directory / SUMMARY_FILE, pickle.dumps(summary, protocol=4))
    return report


def synthetic_items(spec: str) -> Iterator[tuple[str, Scenario | ScenarioError]]:
    """`FLAVOUR:COUNT:SEED` (e.g. `womd-like:5:0`) -> the generated set's scenes, tagged `synthetic:SPEC`."""
    parts = spec.split(":")
    tag = f"synthetic:{spec}"
    try:
        flavour, count, seed = parts[0], int(parts[1]), int(parts[2])
        if len(parts) != 3 or count < 1:
            raise ValueError
    except (ValueError, IndexError):
        yield tag, ScenarioError(tag, "synthetic", "expected FLAVOUR:COUNT:SEED with COUNT >= 1")
        return
    from .synthetic import generate_set

    try:
        scenes = generate_set(flavour, count, seed)
    except (ValueError, KeyError) as e:
        yield tag, ScenarioError(tag, "synthetic.flavour", str(e))
        return
    for s in scenes:
        yield tag, s
