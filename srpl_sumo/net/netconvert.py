"""Run netconvert on plain XML; its warnings and errors are captured and summarised, never lost."""

from __future__ import annotations

import re
import shutil
import subprocess
from collections import Counter
from pathlib import Path

NETCONVERT_OPTIONS = (
    "--offset.disable-normalization", "true",  # network coordinates = scenario coordinates
    "--junctions.minimal-shape", "true",  # keep lane shapes: junction shapes otherwise cut lanes by metres
    "--no-turnarounds", "true",
    "--junctions.corner-detail", "0",
    "--geometry.remove", "false",
    "--no-internal-links", "false",
    "--tls.guess", "false",
    "--edges.join", "false",
)


class NetconvertError(RuntimeError):
    """netconvert failed; the message names the scenario and carries netconvert's first error lines."""


def netconvert_binary() -> str:
    try:
        import sumo  # the eclipse-sumo wheel

        candidate = Path(sumo.SUMO_HOME) / "bin" / "netconvert"
        if candidate.is_file():
            return str(candidate)
    except ImportError:
        pass
    found = shutil.which("netconvert")
    if not found:
        raise NetconvertError("netconvert not found: install eclipse-sumo (pip) or put SUMO's bin on PATH")
    return found


_KIND = re.compile(r"\d+(?:\.\d+)?")


def summarise_messages(text: str, first: int = 8) -> dict:
    """Counts of warnings and errors by kind (numbers and ids stripped) plus the first few lines."""
    warnings = [ln.strip() for ln in text.splitlines() if ln.startswith("Warning:")]
    errors = [ln.strip() for ln in text.splitlines() if ln.startswith("Error:")]

    def kind(line: str) -> str:
        body = line.split(":", 1)[1]
        body = re.sub(r"'[^']*'", "'…'", body)
        return _KIND.sub("#", body).strip()[:90]

    return {
        "warnings": len(warnings),
        "errors": len(errors),
        "warning_kinds": dict(Counter(kind(w) for w in warnings).most_common(12)),
        "error_kinds": dict(Counter(kind(e) for e in errors).most_common(12)),
        "first_warnings": warnings[:first],
        "first_errors": errors[:first],
    }


def run_netconvert(plain: dict[str, Path], net_file: Path, scenario_name: str, timeout_s: float = 120.0,
                   extra_options: tuple[str, ...] = ()) -> dict:
    """Build `net_file` from plain XML; returns the message summary, raises NetconvertError on failure."""
    net_file = Path(net_file)
    tmp = net_file.with_name(f".{net_file.name}.tmp.xml")
    cmd = [netconvert_binary(), "--node-files", str(plain["nodes"]), "--edge-files", str(plain["edges"]),
           "--connection-files", str(plain["connections"]), "--output-file", str(tmp), *NETCONVERT_OPTIONS,
           *extra_options]
    try:
        proc = subprocess.run(cmd, capture_output=True, text=True, timeout=timeout_s, check=False)
    except subprocess.TimeoutExpired:
        tmp.unlink(missing_ok=True)
        raise NetconvertError(f"{scenario_name}: netconvert: timed out after {timeout_s:.0f} s") from None
    summary = summarise_messages(proc.stdout + "\n" + proc.stderr)
    if proc.returncode != 0 or not tmp.is_file():
        tmp.unlink(missing_ok=True)
        first = "; ".join(summary["first_errors"][:3]) or (proc.stderr.strip().splitlines() or ["no output"])[-1]
        raise NetconvertError(f"{scenario_name}: netconvert exited {proc.returncode}: {first}")
    tmp.replace(net_file)
    return summary
