"""The command line imports a stage only when its command runs, so --help and validate start quickly."""

from __future__ import annotations

import os
import subprocess
import sys
from pathlib import Path

import pytest

_HEAVY = ("torch", "scipy.stats", "libsumo", "pandas", "shapely")
_PROBE = """
import sys
from srpl_sumo.cli import main
try:
    main(sys.argv[1:])
except SystemExit:
    pass
print("HEAVY=" + ",".join(m for m in {heavy!r} if m in sys.modules))
"""


def _heavy_imported(*argv: str) -> list[str]:
    env = dict(os.environ, PYTHONPATH=str(Path(__file__).resolve().parents[1]))
    out = subprocess.run([sys.executable, "-c", _PROBE.format(heavy=_HEAVY), *argv], capture_output=True,
                         text=True, env=env, check=True).stdout.splitlines()
    return [m for m in out[-1].removeprefix("HEAVY=").split(",") if m]


@pytest.mark.parametrize("argv", [("--help",), ("train", "--help"), ("evaluate", "--help"), ("convert", "--help")])
def test_parser_imports_no_stage(argv):
    assert _heavy_imported(*argv) == []


def test_validate_imports_no_torch_scipy_or_sumo(shared_scenarios):
    path = shared_scenarios / "womd_gpudrive" / "tfrecord-ab2a72c63f8fd589.json"
    # this file names no ego: choosing one by rule measures on-lane fractions with shapely (light), the only
    # library of the list a validation may need
    assert [m for m in _heavy_imported("validate", str(path)) if m != "shapely"] == []


def test_lazy_names_resolve_to_the_eager_objects():
    import srpl_sumo.net.convert  # noqa: F401  (binding the submodule must not hide the function)
    from srpl_sumo import algos, evaluation, net

    assert net.convert is sys.modules["srpl_sumo.net.convert"].convert
    assert algos.train.__module__ == "srpl_sumo.algos.core.trainer"  # a lazy name resolves to the real function
    assert evaluation.paired_wilcoxon.__module__ == "srpl_sumo.evaluation.stats"
    with pytest.raises(AttributeError):
        net.no_such_name  # noqa: B018
