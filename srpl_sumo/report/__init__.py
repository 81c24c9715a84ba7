"""Tables (Markdown, LaTeX, CSV), plots (PNG + PDF) and the run index; reads only result files."""

from srpl_sumo.report.index import write_index
from srpl_sumo.report.plots import plot_action_scatter, plot_robustness, plot_training_curves, read_training_curve
from srpl_sumo.report.tables import (
    ALGO_LABELS,
    TableBlock,
    agent_label,
    results_frame,
    wilcoxon_frame,
    write_dataset_table,
    write_frame_table,
    write_results_table,
    write_table_i,
    write_table_ii,
    write_wilcoxon_report,
)

__all__ = [
    "ALGO_LABELS",
    "TableBlock",
    "agent_label",
    "plot_action_scatter",
    "plot_robustness",
    "plot_training_curves",
    "read_training_curve",
    "results_frame",
    "wilcoxon_frame",
    "write_dataset_table",
    "write_frame_table",
    "write_index",
    "write_results_table",
    "write_table_i",
    "write_table_ii",
    "write_wilcoxon_report",
]
