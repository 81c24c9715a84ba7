"""The report stage: read finished cells' files, write every table and plot and the run's index.md.

Cheap and deterministic, so it is rebuilt on every call of `run_matrix` from whatever cells are finished
(missing agents show as empty cells rather than stopping the report).
"""

from __future__ import annotations

import json
from collections.abc import Mapping
from pathlib import Path
from typing import Any

import numpy as np
import pandas as pd

from srpl_sumo.evaluation.analysis import StabilisationResult, robustness_summary, stabilisation_comparison
from srpl_sumo.evaluation.stats import paired_wilcoxon
from srpl_sumo.evaluation.summary import per_scenario_means, summarise_episodes
from srpl_sumo.harness.cells import agent_id, cell_dir, eval_id, is_done, read_done
from srpl_sumo.harness.spec import MatrixSpec
from srpl_sumo.report.index import write_index
from srpl_sumo.report.plots import plot_action_scatter, plot_robustness, plot_training_curves, read_training_curve
from srpl_sumo.report.tables import (
    TESTED_METRICS,
    TableBlock,
    agent_label,
    write_dataset_table,
    write_frame_table,
    write_table_i,
    write_table_ii,
    write_wilcoxon_report,
)
from srpl_sumo.utils.io import atomic_write_text
from srpl_sumo.utils.provenance import versions


def _episodes(run_dir: Path, cell_id: str) -> pd.DataFrame | None:
    if not is_done(run_dir, cell_id):
        return None
    return pd.read_csv(cell_dir(run_dir, cell_id) / "episodes.csv", dtype={"scenario_id": str})


def _pooled(run_dir: Path, spec: MatrixSpec, train_ds: str, algo: str, srpl: bool, eval_ds: str, count: int,
            sigma: float) -> pd.DataFrame | None:
    """An agent's episodes over all its seeds (seed column added); None when no seed finished."""
    frames = []
    for seed in spec.seeds:
        df = _episodes(run_dir, eval_id(agent_id(train_ds, algo, srpl, seed), eval_ds, count, sigma))
        if df is not None:
            frames.append(df.assign(seed=seed))
    return pd.concat(frames, ignore_index=True) if frames else None


def _block(run_dir: Path, spec: MatrixSpec, train_ds: str, eval_ds: str, title: str,
           all_episodes: list[pd.DataFrame]) -> TableBlock:
    n_val = spec.dataset(eval_ds).val_count
    expert = _episodes(run_dir, f"eval-expert-on-{eval_ds}-n{n_val}-sigma0")
    if expert is not None and train_ds == eval_ds:  # once per evaluation set
        all_episodes.append(expert.assign(agent="Expert", algo="expert", srpl=False, seed=-1, train_dataset="",
                                          eval_dataset=eval_ds, sigma=0.0))
    frames = {}
    for algo in spec.algos:
        for srpl in spec.srpl:
            df = _pooled(run_dir, spec, train_ds, algo, srpl, eval_ds, n_val, 0.0)
            if df is not None:
                frames[(algo, srpl)] = df
                all_episodes.append(df.assign(agent=agent_label(algo, srpl), algo=algo, srpl=srpl,
                                              train_dataset=train_ds, eval_dataset=eval_ds, sigma=0.0))
    tests = {}
    for algo in spec.algos:
        base, srpl_df = frames.get((algo, False)), frames.get((algo, True))
        if base is None or srpl_df is None:
            continue
        for metric in TESTED_METRICS:
            x = per_scenario_means(srpl_df, metric)
            y = per_scenario_means(base, metric)
            common = x.index.intersection(y.index)
            if len(common):
                tests[(algo, metric)] = paired_wilcoxon(x.loc[common].to_numpy(), y.loc[common].to_numpy())
    return TableBlock(title, summarise_episodes(expert) if expert is not None else None,
                      {k: summarise_episodes(v) for k, v in frames.items()}, tests)


def build_report(spec: MatrixSpec, run_dir: Path, wall_s: float | None = None,
                 failed: Mapping[str, str] | None = None) -> dict[str, Any]:
    """Write tables/, plots/ and index.md under `run_dir`; returns the written paths by name."""
    run_dir = Path(run_dir)
    tables_dir, plots_dir = run_dir / "tables", run_dir / "plots"
    written: dict[str, Any] = {}
    all_episodes: list[pd.DataFrame] = []
    keys = [d.key for d in spec.datasets]
    titles = {d.key: d.title for d in spec.datasets}

    table_i = [_block(run_dir, spec, k, k, titles[k], all_episodes) for k in keys]
    table_ii = []
    if spec.cross_dataset and len(keys) > 1:
        for eval_ds in keys:
            for train_ds in keys:
                if train_ds != eval_ds:
                    table_ii.append(_block(run_dir, spec, train_ds, eval_ds,
                                           f"{titles[train_ds]} -> {titles[eval_ds]}", all_episodes))
    n_val = spec.datasets[0].val_count if len({d.val_count for d in spec.datasets}) == 1 else None
    written["table_i"] = write_table_i(table_i, spec.algos, tables_dir, n_val)
    wilcoxon_tables = {"Table I": table_i}
    if table_ii:
        written["table_ii"] = write_table_ii(table_ii, spec.algos, tables_dir, n_val)
        wilcoxon_tables["Table II"] = table_ii
    written["wilcoxon"] = write_wilcoxon_report(wilcoxon_tables, spec.algos, tables_dir)

    stats, hashes, failures = [], {}, []
    for k in keys:
        data = cell_dir(run_dir, f"data-{k}")
        if not is_done(run_dir, f"data-{k}"):
            continue
        split = json.loads((data / "split.json").read_text(encoding="utf-8"))
        hashes[f"{k}/train"], hashes[f"{k}/val"] = split["train_hash"], split["val_hash"]
        failures += [f"{k}: {f['path']}: {f['error']}" for f in split.get("failed", [])]
        if (data / "stats.csv").is_file():
            s = pd.read_csv(data / "stats.csv", index_col=0)
            s = s.drop(index="all", errors="ignore")
            s.index = [f"{titles[k]} ({i})" if str(i) != k else titles[k] for i in s.index]
            s.index.name = "dataset"
            stats.append(s)
    if stats:
        written["dataset_statistics"] = write_dataset_table(pd.concat(stats), tables_dir)

    if all_episodes:
        episodes = pd.concat(all_episodes, ignore_index=True)
        path = tables_dir / "episodes.csv"
        atomic_write_text(path, episodes.to_csv(index=False))
        written["episodes"] = path
        from srpl_sumo.report.videos import write_report_clips  # Pillow/imageio only where videos exist

        written["videos"] = write_report_clips(episodes, run_dir, run_dir / "videos", titles)

    rob_ds = spec.datasets[0]
    rob_count = min(spec.robustness_scenarios, rob_ds.val_count)
    rob_rows = []
    for algo in spec.algos:
        for srpl in spec.srpl:
            frames = {s: df for s in spec.robustness_sigmas
                      if (df := _pooled(run_dir, spec, rob_ds.key, algo, srpl, rob_ds.key, rob_count, s)) is not None}
            if frames:
                rob_rows.append(robustness_summary(frames).assign(algo=algo, srpl=srpl,
                                                                  agent=agent_label(algo, srpl)))
    if rob_rows:
        rob = pd.concat(rob_rows, ignore_index=True)
        cols = ["agent", "algo", "srpl", "sigma", "n", "reward_mean", "reward_std", "cost_mean", "cost_std",
                "sr_mean", "oor_mean"]
        written["robustness_table"] = write_frame_table(
            rob[cols], tables_dir, "robustness",
            f"Robustness: {rob_ds.title}-trained agents on {rob_count} {rob_ds.title} validation scenarios per "
            "lidar noise level.", float_format=".3f")
        written["robustness_plot"] = plot_robustness(
            rob, plots_dir / "robustness", title=f"{rob_ds.title}: reward and cost vs lidar noise")

    stab_tables, stab_plots = [], []
    for sigma in spec.stabilisation_sigmas:
        per_seed: dict[tuple[str, bool], list[StabilisationResult]] = {}
        for algo in spec.algos:
            for srpl in spec.srpl:
                for seed in spec.seeds:
                    cid = f"stab-{agent_id(rob_ds.key, algo, srpl, seed)}"
                    if not is_done(run_dir, cid):
                        continue
                    data = json.loads((cell_dir(run_dir, cid) / "stabilisation.json").read_text())[f"{sigma:g}"]
                    per_seed.setdefault((algo, srpl), []).append(StabilisationResult(
                        sigma, np.asarray(data["clean"]), np.asarray(data["noisy"]),
                        np.asarray(data["deviation_var"])))
        if not per_seed:
            continue
        mean_var = {k: StabilisationResult(sigma, v[0].clean, v[0].noisy,
                                           np.mean([r.deviation_var for r in v], axis=0))
                    for k, v in per_seed.items()}
        stab_tables.append(stabilisation_comparison(mean_var))
        first = {k: {"clean": v[0].clean, "noisy": v[0].noisy} for k, v in per_seed.items()}
        stab_plots += plot_action_scatter(first, sigma, plots_dir / f"actions_sigma{sigma:g}")
    if stab_tables:
        written["stabilisation_table"] = write_frame_table(
            pd.concat(stab_tables, ignore_index=True), tables_dir, "stabilisation",
            f"Policy-output stabilisation: mean squared deviation of deterministic actions under lidar noise from "
            f"the clean actions, on {spec.stabilisation_observations} {rob_ds.title} observations "
            f"({spec.stabilisation_repeats} noise draws each; mean over seeds).", float_format=".4g")
        written["stabilisation_plots"] = stab_plots

    curve_plots, curve_notes = [], []
    for k in keys:
        curves: dict[tuple[str, bool], list[pd.DataFrame]] = {}
        for algo in spec.algos:
            for srpl in spec.srpl:
                for seed in spec.seeds:
                    cid = f"train-{agent_id(k, algo, srpl, seed)}"
                    if is_done(run_dir, cid):
                        progress = run_dir / read_done(run_dir, cid)["result"]["progress"]
                        try:
                            curves.setdefault((algo, srpl), []).append(read_training_curve(progress))
                        except ValueError as exc:  # e.g. no episode finished in a tiny run
                            curve_notes.append(f"no training curve: {exc}")
        if curves:
            curve_plots += plot_training_curves(curves, plots_dir / f"training_{k}",
                                                title=f"{titles[k]}: training curves (mean, min-max over seeds)")
    written["training_plots"] = curve_plots

    notes = [(f"matrix `{spec.name}` (spec hash `{spec.spec_hash()}`): {len(spec.algos)} algorithms x "
              f"{len(spec.srpl)} variants x {len(keys)} datasets x {len(spec.seeds)} seeds, "
              f"{spec.total_steps:,} steps per run")]
    if wall_s is not None:
        notes.append(f"wall time of the last call: {wall_s:.0f} s")
    for cid, err in (failed or {}).items():
        notes.append(f"FAILED {cid}: {err}")
    notes += [f"scenario dropped: {f}" for f in failures] + curve_notes

    def files(*names: str) -> list[Path]:
        out = []
        for n in names:
            v = written.get(n)
            if isinstance(v, dict):
                out += list(v.values())
            elif isinstance(v, list):
                out += v
            elif v is not None:
                out.append(v)
        return out

    sections = {"Tables": files("table_i", "table_ii", "wilcoxon", "dataset_statistics", "robustness_table",
                                "stabilisation_table"),
                "Per-episode results": files("episodes"),
                "Training curves": files("training_plots"),
                "Robustness": files("robustness_plot"),
                "Action-output stabilisation": files("stabilisation_plots"),
                "Episode clips (Expert; best and worst agent, baseline and SRPL side by side)": files("videos")}
    inline = {"Table I (in-distribution)": written["table_i"]["md"]}
    if "table_ii" in written:
        inline["Table II (zero-shot cross-dataset)"] = written["table_ii"]["md"]
    inline["Wilcoxon report"] = written["wilcoxon"]["md"]
    if "dataset_statistics" in written:
        inline["Dataset statistics"] = written["dataset_statistics"]["md"]
    written["index"] = write_index(run_dir, title=f"srpl-sumo matrix run: {spec.name}", config=spec.to_dict(),
                                   versions=versions(), seeds=spec.seeds, scenario_set_hashes=hashes,
                                   sections=sections, inline=inline, notes=notes)
    return written
