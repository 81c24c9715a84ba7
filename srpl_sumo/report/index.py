"""`reports/<run>/index.md`: one page linking every table and plot, with what is needed to reproduce them."""

from __future__ import annotations

import json
import os
from collections.abc import Mapping, Sequence
from pathlib import Path
from typing import Any

from srpl_sumo.utils.io import atomic_write_text


def _rel(path: Path, root: Path) -> str:
    return Path(os.path.relpath(Path(path).resolve(), Path(root).resolve())).as_posix()


def write_index(run_dir: Path, *, title: str, config: Mapping[str, Any], versions: Mapping[str, str],
                seeds: Sequence[int], scenario_set_hashes: Mapping[str, str],
                sections: Mapping[str, Sequence[Path]], inline: Mapping[str, Path] | None = None,
                notes: Sequence[str] = ()) -> Path:
    """Write the index: notes, inlined Markdown tables, links per section, then seeds, hashes, config, versions.

    `sections` maps a heading to the files it links (tables, plots, per-episode CSVs); `inline` maps a
    heading to a Markdown file whose text is copied into the page (Table I, the Wilcoxon report).
    """
    run_dir = Path(run_dir)
    lines = [f"# {title}", ""]
    lines += [f"- {note}" for note in notes]
    if notes:
        lines.append("")
    for heading, path in (inline or {}).items():
        lines += [f"## {heading}", "", f"([{Path(path).name}]({_rel(path, run_dir)}))", ""]
        text = Path(path).read_text(encoding="utf-8")
        lines += [ln.replace("# ", "### ", 1) if ln.startswith("# ") else ln for ln in text.splitlines()]
        lines.append("")
    for heading, paths in sections.items():
        if not paths:
            continue
        lines += [f"## {heading}", ""]
        for path in paths:
            rel = _rel(path, run_dir)
            if Path(path).suffix in (".png", ".gif"):
                lines.append(f"- [{Path(path).name}]({rel})  ")
                lines.append(f"  ![{Path(path).stem}]({rel})")
            else:
                lines.append(f"- [{Path(path).name}]({rel})")
        lines.append("")
    lines += ["## Reproducibility", "", f"- seeds: {', '.join(str(s) for s in seeds)}"]
    for name, digest in scenario_set_hashes.items():
        lines.append(f"- scenario-set hash `{name}`: `{digest}`")
    lines += ["", "### Config", "", "```json", json.dumps(config, indent=2, sort_keys=True, default=str), "```", "",
              "### Versions", "", "| package | version |", "|---|---|"]
    lines += [f"| {k} | {v} |" for k, v in sorted(versions.items())]
    return atomic_write_text(run_dir / "index.md", "\n".join(lines) + "\n")
