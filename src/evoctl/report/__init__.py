"""Reports of a run: the paper's figures, the timing table and the HTML page.

- :mod:`evoctl.report.figures`: one function per figure (matplotlib, never pyplot.show).
- :mod:`evoctl.report.html`: the self-contained ``report.html``.
- :mod:`evoctl.report.build`: :func:`build_report` (run directory -> figures and page).
"""

from evoctl.report.build import FIGURE_FILES, ReportResult, build_report, simulate_baseline

__all__ = ["FIGURE_FILES", "ReportResult", "build_report", "simulate_baseline"]
