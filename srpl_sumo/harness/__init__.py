"""The experiment matrix: presets, cells, local/Ray backends, and the resumable runner."""

from typing import Any

from srpl_sumo.harness.backends import LocalBackend, RayBackend, make_backend
from srpl_sumo.harness.cells import Cell, execute_cell, matrix_cells
from srpl_sumo.harness.runner import MatrixResult, RunLockedError, run_matrix
from srpl_sumo.harness.spec import ALL_ALGOS, PRESETS, DatasetSpec, MatrixSpec


def __getattr__(name: str) -> Any:
    """`build_report` (matplotlib, scipy) loads on first use, so cell workers start light."""
    if name == "build_report":
        from srpl_sumo.harness.report_builder import build_report

        return build_report
    raise AttributeError(f"module {__name__!r} has no attribute {name!r}")


__all__ = ["ALL_ALGOS", "PRESETS", "Cell", "DatasetSpec", "LocalBackend", "MatrixResult", "MatrixSpec",
           "RayBackend", "RunLockedError", "build_report", "execute_cell", "make_backend", "matrix_cells",
           "run_matrix"]
