"""Analysis of runs: tracking metrics, scores, comparison tables and figures.

Typical use, comparing a fuzzy self-tuning PID with a fixed one::

    from fdi.analysis import build_report, format_report, write_figures

    runs = {"fuzzy": fuzzy_run, "fixed": fixed_run}
    report = build_report(runs, baseline="fixed")
    print(format_report(report))
    write_figures(runs, "out/")

The metrics, scores and tables (:mod:`~fdi.analysis.metrics`,
:mod:`~fdi.analysis.scoring`, :mod:`~fdi.analysis.report`) need numpy only; the
figures (:mod:`~fdi.analysis.figures`, :mod:`~fdi.analysis.residual_figures`) need
matplotlib, which loads on first use of a figure name, not with this package.
Detectors replayed offline on logged residuals (:mod:`~fdi.analysis.replay`) and
the evaluation tables (:mod:`~fdi.analysis.evaluation`, pandas) load on first use too.
"""

from __future__ import annotations

from typing import TYPE_CHECKING

from fdi._lazy import lazy_names
from fdi.analysis.metrics import (
    DisturbanceWindow,
    MetricSettings,
    disturbance_windows,
    injection_point,
    tracking_metrics,
)
from fdi.analysis.pooling import aggregate
from fdi.analysis.report import (
    build_report,
    compare,
    compare_metrics,
    format_report,
    format_table,
    write_report,
)
from fdi.analysis.residual_series import FaultWindow, chi2_statistic, fault_windows
from fdi.analysis.scoring import diagnosis_metrics

if TYPE_CHECKING:
    from fdi.analysis.evaluation import Scores, score_runs
    from fdi.analysis.figures import (
        FIGURE_FILES,
        gains_figure,
        path_plane,
        paths_figure,
        plot_gains,
        plot_paths,
        plot_torques,
        plot_tracking_error,
        torques_figure,
        tracking_error_figure,
        write_figures,
    )
    from fdi.analysis.replay import (
        Replay,
        diagnosis_events,
        replay,
        replay_diagnosis,
        replay_input,
    )
    from fdi.analysis.residual_figures import diagnosis_figure, write_diagnosis_figures

# name -> the module (needing matplotlib) that defines it, imported on first access
_FIGURES = {
    **dict.fromkeys(
        (
            "FIGURE_FILES",
            "gains_figure",
            "path_plane",
            "paths_figure",
            "plot_gains",
            "plot_paths",
            "plot_torques",
            "plot_tracking_error",
            "torques_figure",
            "tracking_error_figure",
            "write_figures",
        ),
        "fdi.analysis.figures",
    ),
    "diagnosis_figure": "fdi.analysis.residual_figures",
    "write_diagnosis_figures": "fdi.analysis.residual_figures",
    # offline replay and evaluation (they import fdi.detect; evaluation needs pandas)
    **dict.fromkeys(
        ("Replay", "diagnosis_events", "replay", "replay_diagnosis", "replay_input"),
        "fdi.analysis.replay",
    ),
    **dict.fromkeys(("Scores", "score_runs"), "fdi.analysis.evaluation"),
}


__all__ = [
    "FIGURE_FILES",
    "DisturbanceWindow",
    "FaultWindow",
    "MetricSettings",
    "Replay",
    "Scores",
    "aggregate",
    "build_report",
    "chi2_statistic",
    "compare",
    "compare_metrics",
    "diagnosis_events",
    "diagnosis_figure",
    "diagnosis_metrics",
    "disturbance_windows",
    "fault_windows",
    "format_report",
    "format_table",
    "gains_figure",
    "injection_point",
    "path_plane",
    "paths_figure",
    "plot_gains",
    "plot_paths",
    "plot_torques",
    "plot_tracking_error",
    "replay",
    "replay_diagnosis",
    "replay_input",
    "score_runs",
    "torques_figure",
    "tracking_error_figure",
    "tracking_metrics",
    "write_diagnosis_figures",
    "write_figures",
    "write_report",
]

__getattr__, __dir__ = lazy_names(__name__, _FIGURES, __all__)
