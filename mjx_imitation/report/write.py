"""Writing a run's report: the figures and report.md into the run directory (the only I/O of the
report; the robustness and the reachable S_m are read from the run, never simulated here)."""

from __future__ import annotations

from pathlib import Path

from mjx_imitation import rundir
from mjx_imitation.report.analysis import analyse, stored_robustness
from mjx_imitation.report.figures import draw_figures
from mjx_imitation.report.markdown import render_markdown

REPORT_FILE = "report.md"


def write_report(run_dir, *, robustness: bool = True) -> Path:
    """Draw the figures into run_dir and write run_dir/report.md; returns report.md's path.

    robustness: show the robustness of each group's best final walk and the reachable S_m, as
      stored in the run (metrics.json's ``robustness``, written by training, or evaluation.json,
      written by ``mjx-imitation evaluate``: :mod:`mjx_imitation.rundir.evaluation`); False to leave
      them out.
    Raises:
      rundir.RunDirError: metrics.json is missing or malformed (the message names the file).
    """
    out = Path(run_dir)
    if out.name == rundir.METRICS_FILE and not out.is_dir():
        out = out.parent
    a = analyse(out)
    if robustness:
        stored = rundir.RunDir(out).read_evaluation()
        a.robustness = stored_robustness(a, a.doc.get("robustness") or stored.get("robustness"))
        if a.baseline is not None:
            a.reachable = stored.get("reachable") or {
                "message": f"not computed: run `mjx-imitation evaluate {out}` to compute it"}
    draw_figures(a, out)
    path = out / REPORT_FILE
    rundir.write_text_atomic(path, render_markdown(a))
    return path
