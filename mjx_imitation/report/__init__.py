"""The learning report of a training run: report.md with verdicts on the paper's Sec. 5.2 claims.

``write_report(run_dir)`` reads the run only through :mod:`mjx_imitation.rundir` (metrics.json,
and evaluation.json for what ``mjx-imitation evaluate`` stored) and writes into the run directory

- ``fig11_distance.png``, ``fig12_falls.png``, ``fig13_em.png``, ``fig14_similarity.png``: the
  paper's Figs. 11-14 as small multiples, one panel per w_S (its fall-penalty control drawn in
  the same panel) and one for the conventional baseline;
- ``fig_summary.png``: the end-of-learning distance, falls per trial and S_m against w_S, 95 %
  t-intervals over runs, the baseline beside and the controls as a second series;
- ``fig_learning.png``: the learning signal per update (parameters moved by the step, standard
  error of A+ - A-, fall fraction of the perturbed trials, S of the non-fallen ones);
- ``report.md``: for each claim of the paper's Sec. 5.2 the verdict of *this* run, the numbers and
  the mechanism; the learning signal; the fall-penalty controls; the baseline's fit; the
  robustness of each group's best learned walk; the demonstration, config and timing.

Update numbering (:mod:`mjx_imitation.rundir`): learning update u = 0 .. U names the via-points
after u updates. ``per_run[f][r][u]`` (u < U) is the trial of update u's via-points and
``final.per_run[f][r]`` the trial of update U's, the learned result that is checkpointed and
exported. Curves run over u = 0 .. U with the final trial at u = U. Every "end of learning"
number is the final trial's, never the last ``per_run`` entry. Falls are those of the M perturbed
trials of each update, given per trial (falls / trials).

Group values are mean ± sample standard deviation over the runs; curve bands are ±1 standard
deviation over runs, clipped to the quantity's valid range (S <= 1, falls per trial in [0, 1]);
the summary figure's intervals are 95 % Student-t intervals.

The package follows the report's data flow, one layer a module:

- :mod:`~mjx_imitation.report.analysis`: metrics.json -> groups and their statistics (pure);
- :mod:`~mjx_imitation.report.readings`: the final trial's reading of each claim (pure);
- :mod:`~mjx_imitation.report.declared`: the declared tests' verdicts (:mod:`mjx_imitation.claims`)
  as markdown;
- :mod:`~mjx_imitation.report.stats`: means, intervals, Welch, Spearman (scipy.stats);
- :mod:`~mjx_imitation.report.figures`: the PNGs (matplotlib, Agg canvas, no pyplot state);
- :mod:`~mjx_imitation.report.markdown`: report.md's text; :mod:`~mjx_imitation.report.text` its
  number formatting;
- :mod:`~mjx_imitation.report.write`: :func:`write_report`, the only I/O.

Nothing here simulates: the robustness replay and the reachable S_m are computed by training or
``mjx-imitation evaluate`` and stored in the run. The curves and best runs the report shares
with export and the viewer are :mod:`mjx_imitation.rundir.results`.
"""

from mjx_imitation.report.analysis import Analysis, Group, analyse, stored_robustness
from mjx_imitation.report.figures import FIGURES, curve_figure, draw_figures, learning_figure, summary_figure
from mjx_imitation.report.markdown import render_markdown
from mjx_imitation.report.readings import Claim
from mjx_imitation.report.stats import band, t_interval, welch
from mjx_imitation.report.write import REPORT_FILE, write_report
from mjx_imitation.rundir.results import CURVES, Curve, best_of, best_runs, curve

__all__ = ["Analysis", "Group", "Claim", "analyse", "stored_robustness", "FIGURES", "CURVES", "Curve",
           "curve_figure", "draw_figures", "learning_figure", "summary_figure", "render_markdown", "band",
           "t_interval", "welch", "REPORT_FILE", "write_report", "best_of", "best_runs", "curve"]
