"""The viewer's layout (a rerun blueprint) of a ``view`` recording or a live ``train --rerun``: one
tab per input; a recording's 3D scene beside its segmentation panels, a run's learning curves beside
its best walks. The viewer opens on the first input's own timeline (a run: ``update``).

rerun is imported only inside this function (the GPU machines lack it).
"""

from __future__ import annotations

from mjx_imitation.viz.recording_view import RECORDING_TIMELINE
from mjx_imitation.viz.run_view import UPDATE_TIMELINE, _curve_name


def run_summary(entity: str, checkpoint_walks: bool = False) -> dict:
    """What :func:`blueprint` needs of a run: its entity prefix and the report's curve keys (a
    live training run has no :func:`~mjx_imitation.viz.run_view.log_run` summary yet), and whether it
    logs the best walks at every checkpoint (``train --rerun``'s panel of them)."""
    from mjx_imitation.rundir import results as run_results

    return {"kind": "run", "entity": entity, "curves": [c.key for c in run_results.CURVES],
            "checkpoint_walks": checkpoint_walks}


def blueprint(summaries: list[dict]):
    """The blueprint of ``summaries`` (log_recording / log_run / :func:`run_summary` dicts: kind,
    entity; curves for a run; truth for a recording with ground truth)."""
    import rerun.blueprint as rrb

    tabs = []
    for s in summaries:
        root = s["entity"]
        if s["kind"] == "recording":
            side = [rrb.StateTimelineView(origin=f"{root}/segmentation/label", name="label")]
            if "truth" in s:
                side.append(rrb.StateTimelineView(origin=f"{root}/truth/label", name="true label"))
            side += [
                rrb.TimeSeriesView(origin=f"{root}/segmentation/similarity", name="S per module"),
                rrb.TimeSeriesView(origin=root, name="period (s)",
                                   contents=[f"+ {root}/segmentation/period",
                                             f"+ {root}/truth/period"]),
                rrb.TimeSeriesView(origin=root, name="phase",
                                   contents=[f"+ {root}/segmentation/phase",
                                             f"+ {root}/truth/phase"]),
                rrb.TextLogView(origin=root, name="segments",
                                contents=[f"+ {root}/segmentation/segments",
                                          f"+ {root}/robot/motion"]),
            ]
            tab = rrb.Horizontal(
                rrb.Spatial3DView(origin=root, name="human and robot",
                                  contents=[f"+ {root}/human/**", f"+ {root}/robot/**"]),
                rrb.Vertical(*side), column_shares=[3, 2], name=root.strip("/"))
        else:
            curves = [rrb.TimeSeriesView(origin=f"{root}/curves/{key}", name=_curve_name(key))
                      for key in s["curves"]]
            walks = [rrb.Spatial3DView(origin=f"{root}/walks",
                                       name="best walks (walk on timeline sim_time)"),
                     rrb.TimeSeriesView(origin=f"{root}/walks",
                                        name="replayed distance (m, timeline sim_time)")]
            if s.get("checkpoint_walks"):  # train --rerun: the walks at every checkpoint too
                walks += [rrb.Spatial3DView(
                    origin=f"{root}/checkpoint_walks",
                    name="best walks at each checkpoint (timeline checkpoint_walk)")]
            tab = rrb.Horizontal(
                rrb.Grid(*curves, name="learning curves (timeline update)"),
                rrb.Vertical(*walks, row_shares=[3, 1, 3][:len(walks)]),
                column_shares=[1, 1], name=root.strip("/"))
        tabs.append(tab)
    # The viewer opens on the first input's own timeline: a run on its learning curves.
    first = summaries[0] if summaries else {"kind": "recording"}
    timeline = UPDATE_TIMELINE if first["kind"] == "run" else RECORDING_TIMELINE
    return rrb.Blueprint(rrb.Tabs(*tabs) if len(tabs) > 1 else tabs[0],
                         rrb.TimePanel(timeline=timeline), collapse_panels=False)
