"""What the step-trace scripts share (`md_contact_trace.py`, `md_obs_trace.py`): their arguments, and staging the
scenes for MetaDrive (the export, its venv's python, the reward weights). Imports nothing at module level beyond
the standard library: the MetaDrive half of each script parses the same arguments in the MetaDrive venv."""

from __future__ import annotations

import argparse
import json
import sys
from pathlib import Path

ROOT = Path(__file__).resolve().parents[2]


def trace_parser(doc: str) -> argparse.ArgumentParser:
    ap = argparse.ArgumentParser(description=doc, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--side", choices=("both", "metadrive"), default="both", help=argparse.SUPPRESS)
    ap.add_argument("--policy", required=True)
    ap.add_argument("--scenarios", nargs="+", required=True)
    ap.add_argument("--out", required=True)
    ap.add_argument("--metadrive-python", dest="peer", default=None)
    ap.add_argument("--cache-root", default=str(ROOT / "sumo_nets"))
    ap.add_argument("--name", default=None, help=argparse.SUPPRESS)
    ap.add_argument("--horizon", type=int, default=None, help=argparse.SUPPRESS)
    return ap


def stage(args: argparse.Namespace, script: str) -> tuple[Path, Path, Path, list[dict]] | None:
    """(MetaDrive's python, out folder, scene folder, the export's written rows): the scenes exported to
    `--out`/scenes and MetaDrive's reward weights beside them; None (the reason printed) without a MetaDrive venv."""
    sys.path.insert(0, str(Path(__file__).resolve().parent))
    from md_transfer import export_folder, metadrive_weights

    from srpl_sumo.utils.peers import peer_python

    try:
        peer = peer_python("metadrive", args.peer)
    except FileNotFoundError as exc:
        print(f"{script}: {exc}", file=sys.stderr)
        return None
    out = Path(args.out)
    out.mkdir(parents=True, exist_ok=True)
    folder = out / "scenes"
    written = export_folder(args.scenarios, folder)
    (out / "weights.json").write_text(json.dumps(metadrive_weights()))
    return peer, out, folder, written
