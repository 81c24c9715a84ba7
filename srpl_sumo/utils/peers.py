"""Where the reference simulators' and learners' venvs live: where the user says, never a fixed machine path.

A peer's Python is, in this order: the path given (a `--metadrive-python` / `--omnisafe-python` flag), the
environment variable (`SRPL_METADRIVE_PYTHON`, `SRPL_OMNISAFE_PYTHON`), or the git-ignored default inside the
project (`.peers/metadrive/venv/bin/python`, `.peers/omnisafe/venv/bin/python`), which the setup scripts fill
(`../shared/tools/metadrive_peer/setup.sh .peers/metadrive`, `benchmarks/peers/omnisafe_peer/setup.sh .peers/omnisafe`).
"""

from __future__ import annotations

import os
from pathlib import Path

PROJECT_ROOT = Path(__file__).resolve().parents[2]
PEERS = {"metadrive": "SRPL_METADRIVE_PYTHON", "omnisafe": "SRPL_OMNISAFE_PYTHON"}


def default_peer_python(name: str) -> Path:
    """The project-local default of peer `name` (may not exist)."""
    return PROJECT_ROOT / ".peers" / name / "venv" / "bin" / "python"


def find_peer_python(name: str, explicit: str | os.PathLike | None = None) -> Path | None:
    """The peer's Python executable, or None when none is given and none is at the default."""
    if name not in PEERS:
        raise ValueError(f"peer: must be one of {list(PEERS)}, got {name!r}")
    chosen = explicit or os.environ.get(PEERS[name])
    path = Path(chosen).expanduser() if chosen else default_peer_python(name)
    return path if path.is_file() else None


def peer_python(name: str, explicit: str | os.PathLike | None = None) -> Path:
    """The peer's Python executable, or a one-line error saying where it was looked for and how to make it."""
    path = find_peer_python(name, explicit)
    if path is None:
        where = explicit or os.environ.get(PEERS[name]) or default_peer_python(name)
        raise FileNotFoundError(f"{name} peer: no Python at {where} (give --{name}-python PATH, set {PEERS[name]}, "
                                f"or build it at {default_peer_python(name).parents[1]})")
    return path
