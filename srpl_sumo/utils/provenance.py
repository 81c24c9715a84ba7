"""What a result needs next to it to be reproducible: package versions and the scenario-set hash."""

from __future__ import annotations

import hashlib
import os
import platform
import sys
from importlib import metadata
from pathlib import Path
from typing import Iterable

_PACKAGES = ("srpl-sumo", "numpy", "scipy", "pandas", "torch", "gymnasium", "libsumo", "eclipse-sumo",
             "sumolib", "shapely", "matplotlib", "ray")


def versions() -> dict[str, str]:
    out = {"python": sys.version.split()[0], "platform": platform.platform()}
    for name in _PACKAGES:
        try:
            out[name] = metadata.version(name)
        except metadata.PackageNotFoundError:
            continue
    return out


def scenario_set_hash(items: Iterable[object]) -> str:
    """Order-independent hash of a scenario set: `Scenario` objects by content, paths by file bytes."""
    digests = []
    for item in items:
        content_hash = getattr(item, "content_hash", None)
        if callable(content_hash):
            digests.append(content_hash())
        else:
            p = Path(os.fspath(item))  # type: ignore[arg-type]
            h = hashlib.sha256()
            with open(p, "rb") as f:
                for chunk in iter(lambda: f.read(1 << 20), b""):
                    h.update(chunk)
            digests.append(h.hexdigest())
    return hashlib.sha256("\n".join(sorted(digests)).encode()).hexdigest()
