"""Every script under benchmarks/ answers --help with the project's Python, without its peers' venvs.

A script whose module level needs MetaDrive or OmniSafe, or whose parser is built after a long import that
fails, is caught here before a user meets it.
"""

from __future__ import annotations

import os
import subprocess
import sys
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[2]
SCRIPTS = sorted(p.relative_to(ROOT).as_posix() for p in (ROOT / "benchmarks").rglob("*.py")
                 if p.name != "__init__.py")


def test_the_benchmarks_are_found():
    assert "benchmarks/run_matrix.py" in SCRIPTS and len(SCRIPTS) > 10


@pytest.mark.parametrize("script", SCRIPTS)
def test_script_answers_help(script):
    env = {**os.environ, "PYTHONPATH": str(ROOT), "MPLBACKEND": "Agg"}
    proc = subprocess.run([sys.executable, script, "--help"], cwd=ROOT, env=env, capture_output=True, text=True,
                          timeout=240, check=False)
    assert proc.returncode == 0, f"{script} --help: rc {proc.returncode}: {proc.stderr[-1500:]}"
    if '__name__ == "__main__"' in (ROOT / script).read_text(encoding="utf-8"):  # else a helper another imports
        assert "usage" in proc.stdout.lower(), f"{script} --help printed no usage line: {proc.stdout[:300]}"
