"""A training run streamed to rerun while it trains (``mjx-imitation train --rerun SINK``), in the
entity layout and blueprint of :mod:`mjx_imitation.viz.run_view`, so the live view is what
``view RUNDIR`` shows of the same run:

* after every learning update u: each group's mean of the report's curves at u (distance (m),
  falls_per_trial, e_m (m), similarity (S_m)) on the ``update`` timeline, under
  ``/<name>/curves/<curve>/<group>``: the per-run values that ``train``'s ``progress_fn`` gets,
  rounded as metrics.json stores them (:func:`mjx_imitation.rundir.as_stored`), through
  ``run_results.curve`` and ``report.stats.band`` as ``view`` does; the baseline's fit phase is not shown (as
  in ``view``);
* at every checkpoint of the learning phase (``walks="checkpoints"``, the default): each group's
  best walk so far (the highest E_M of the update just measured, ``run_results.best_runs``), played
  from the via-points train passes (``info["theta"]``) in MuJoCo C, under
  ``/<name>/checkpoint_walks/<group>/robot`` (lanes as ``walks``) with its forward distance at
  ``/<name>/checkpoint_walks/<group>/distance`` and a line per walk at
  ``/<name>/checkpoint_walks/info``, on the timeline ``checkpoint_walk``: the k-th checkpoint's
  walks of this launch at k * (trial seconds + 1 s) onward, one after another, so the viewer
  plays how the walk changes over the learning without drawing two walks at the same time. It
  costs one MuJoCo C trial per group and checkpoint (about 0.1 s per walking step and group on
  a 2-core CPU), in the training loop's thread;
* at the end of the launch, also when it is interrupted (Ctrl-C, SIGTERM): the final trial's
  points (u = U) and each group's best walk on ``sim_time`` (``viz.run_view``'s code: the latest
  checkpoint restored by ``rundir.restore``, one MuJoCo C rollout of one trial per group, plus
  the restore, a few seconds): what ``view DIR`` shows.

Everything but ``checkpoint_walks`` is what ``view DIR`` logs of the finished run. The training
loop never imports rerun: the CLI passes a :class:`LiveRun` as ``progress_fn`` (brax style) and
closes it with :func:`live_training`.
"""


from __future__ import annotations

import contextlib
import math
from pathlib import Path
from typing import Callable, Iterator

import numpy as np

from mjx_imitation.errors import UsageError
from mjx_imitation.viz.blueprint import blueprint, run_summary
from mjx_imitation.viz.geometry import robot_geometry
from mjx_imitation.viz.log import _check_scale, _duration_col, _rr, entity_part
from mjx_imitation.viz.run_view import (
    DEFAULT_LANE_M, DEFAULT_RUN_ROBOT_SCALE, SIM_TIMELINE, UPDATE_TIMELINE, _log_curve_means,
    _log_run_walks, _log_walk, _run_viaset, _walk_outcome,
)
from mjx_imitation.viz.sinks import Sinks, recording, serving_line

CHECKPOINT_WALK_TIMELINE = "checkpoint_walk"
WALKS_MODES = ("checkpoints", "end")  # when LiveRun replays the best walks


def _curve_fields() -> tuple:
    """What ``run_results.curve`` reads of per_run: the trial fields and the cumulative falls."""
    from mjx_imitation import rundir

    return (*rundir.trial_fields(), "cumulative_falls")


class LiveRun:
    """The ``progress_fn`` of a launch that logs its learning curves to rerun after every update.

    Args:
      rec: the open RecordingStream (:func:`live_training` opens it).
      run_dir: the launch's run directory (its config.yaml is read at the first learning update,
        its metrics.json and checkpoint at :meth:`finish`; on ``--resume`` the curves so far are
        logged from metrics.json by :meth:`start`).
      name: the entity prefix (default: the directory's name, as ``view RUNDIR``).
      robot, robot_scale, lane_m, seconds: the best walks at :meth:`finish` (and at the
        checkpoints), as :func:`~mjx_imitation.viz.run_view.log_run` takes them.
      walks: "checkpoints" (the best walks also at every learning checkpoint, from the progress
        dict's ``checkpoint`` and ``theta``) or "end" (only at :meth:`finish`).
    """

    def __init__(self, rec, run_dir, *, name: str | None = None, robot: bool = True,
                 robot_scale: float = DEFAULT_RUN_ROBOT_SCALE, lane_m: float = DEFAULT_LANE_M,
                 seconds: float | None = None, walks: str = "checkpoints"):
        _check_scale(robot_scale)
        if walks not in WALKS_MODES:
            raise UsageError(f"walks must be one of {', '.join(WALKS_MODES)}, got {walks!r}")
        self.walks = walks
        self._walk_setup = None  # (setup, model, geometry), built at the first checkpoint walk
        self._checkpoint_walks = 0  # checkpoints whose walks were logged in this launch
        self.rec, self.run_dir = rec, Path(run_dir)
        self.root = "/" + entity_part(name or self.run_dir.resolve().name)
        self.robot, self.robot_scale, self.lane_m, self.seconds = robot, robot_scale, lane_m, seconds
        self._doc: dict | None = None  # metrics.json's per_run so far (the curves' input)
        self._styled: set = set()
        self._last = -1  # the last learning update logged
        self.summary: dict = {"input": str(run_dir), "kind": "run", "entity": self.root,
                              "updates": None, "timelines": [UPDATE_TIMELINE, SIM_TIMELINE],
                              "best": {}, "robot_scale": None, "warnings": []}

    def start(self, send_blueprint: bool = True) -> None:
        """The view's coordinates and blueprint; on a resumed run, its curves so far."""
        from mjx_imitation import rundir

        rr = _rr()
        self.rec.log(self.root, rr.ViewCoordinates.RIGHT_HAND_Z_UP, static=True)
        if send_blueprint:
            self.rec.send_blueprint(blueprint([run_summary(
                self.root, checkpoint_walks=self.robot and self.walks == "checkpoints")]))
        if (self.run_dir / rundir.METRICS_FILE).is_file():
            self._doc = rundir.read_metrics(self.run_dir)
            self._logged(_log_curve_means(self.rec, self.root, self._doc, styled=self._styled))

    def __call__(self, info: dict) -> None:
        """After update ``info["evaluated_update"]`` (train's progress dict, with ``per_run``): its
        point of every curve. The baseline's fit updates (phase "fit") are skipped."""
        if info.get("phase") != "learn":
            return
        from mjx_imitation import rundir

        if self._doc is None:
            self._doc = self._empty_doc()
        u = int(info["evaluated_update"])
        rows = self._doc["per_run"]
        for f in _curve_fields():
            values = rundir.as_stored(info["per_run"][f]).tolist()
            for r, v in enumerate(values):
                row = rows.setdefault(f, [[] for _ in values])[r]
                del row[u:]  # a resumed doc holds updates 0 .. u - 1 exactly; this keeps it so
                row.extend([math.nan] * (u - len(row)) + [v])
        self._logged(_log_curve_means(self.rec, self.root, self._doc, after=self._last,
                                      styled=self._styled))
        if (self.robot and self.walks == "checkpoints" and info.get("checkpoint")
                and info.get("theta") is not None):
            self._log_checkpoint_walks(u, np.asarray(info["theta"]))

    def _log_checkpoint_walks(self, u: int, theta) -> None:
        """Each group's best run so far (``run_results.best_runs`` of the curves up to update u) played
        from ``theta`` [runs, parameters] (the via-points after update u, checkpointed next) in
        MuJoCo C, as the k-th stretch of the checkpoint_walk timeline."""
        from mjx_imitation import rundir
        from mjx_imitation.rundir import results as run_results

        rr = _rr()
        if self._walk_setup is None:
            setup = rundir.Setup.of(rundir.RunDir(self.run_dir).read_config())
            self._walk_setup = (setup, setup.model, robot_geometry(setup.model))
        setup, model, geometry = self._walk_setup
        seconds = self.seconds if self.seconds is not None else setup.spec.seconds
        t0 = self._checkpoint_walks * (seconds + 1.0)  # the stretch of this checkpoint's walks
        root = f"{self.root}/checkpoint_walks"
        best = run_results.best_runs(self._doc)
        lines = []
        for gi, g in enumerate(self._doc["groups"]):
            r = best.get(g)
            if r is None:
                continue
            sim = _log_walk(self.rec, f"{root}/{entity_part(g)}", model, geometry,
                            _run_viaset(setup.layout, theta[r], g, r), g, gi, seconds,
                            setup.cfg.physics, self.robot_scale, self.lane_m,
                            CHECKPOINT_WALK_TIMELINE, t0=t0, static=not self._checkpoint_walks)
            d, fall_time_s = _walk_outcome(sim)
            lines.append(f"{g}: run {r} {d:.3f} m"
                         + (f", fell at {fall_time_s:.2f} s" if fall_time_s is not None else ""))
        text = (f"learning update {u + 1} (checkpoint), best walks replayed (MuJoCo C, "
                f"{seconds:.2f} s): " + "; ".join(lines))
        self.rec.send_columns(f"{root}/info", indexes=[_duration_col(CHECKPOINT_WALK_TIMELINE, [t0])],
                              columns=rr.TextLog.columns(text=[text]))
        self._checkpoint_walks += 1

    def finish(self) -> dict:
        """The final trial's points and the best walks, from the run directory as it is now (its
        metrics.json and latest checkpoint); returns a summary as ``log_run``'s (warnings say
        what is missing, e.g. no checkpoint yet)."""
        from mjx_imitation import rundir

        try:
            doc = rundir.read_metrics(self.run_dir)
        except rundir.RunDirError as err:
            self.summary["warnings"].append(f"no final trial nor best walks: {err}")
            return self.summary
        self._logged(_log_curve_means(self.rec, self.root, doc, after=self._last,
                                      styled=self._styled))
        self.summary.update(groups=list(doc["groups"]), final=doc["final"] is not None)
        if self.robot:
            _log_run_walks(self.rec, self.root, self.run_dir, doc, list(doc["groups"]),
                           self.robot_scale, self.lane_m, self.seconds, self.summary)
        return self.summary

    def _logged(self, last: int | None) -> None:
        if last is not None:
            self._last = max(self._last, last)
            self.summary["updates"] = self._last

    def _empty_doc(self) -> dict:
        """What ``run_results.curve`` reads of metrics.json, before the run has one: the config (M),
        the runs' groups and per_run rows to fill."""
        from mjx_imitation import rundir
        from mjx_imitation.learning import sweep

        cfg = rundir.RunDir(self.run_dir).read_config()
        runs = sweep.Runs.of(cfg)
        return {"config": cfg.to_dict(), "runs": [{"group": g} for g in runs.labels],
                "groups": list(runs.groups()),
                "per_run": {f: [[] for _ in range(runs.count)] for f in _curve_fields()},
                "final": None}


@contextlib.contextmanager
def live_training(sinks: Sinks, run_dir, *, say: Callable[[str], None] | None = None,
                  hold: Callable[[dict], None] | None = None, **live_kw) -> Iterator[LiveRun]:
    """A :class:`LiveRun` on a recording to ``sinks``, for the launch run inside the block.

    The .rrd (``sinks.save``) is written into a temporary beside it and renamed when the block
    ends, also when it ends by KeyboardInterrupt (Ctrl-C, or train's SIGTERM): a recording of the
    updates so far, with the walks of the checkpoint saved at the interrupt (a second Ctrl-C
    while they are simulated skips them; the .rrd is still closed whole). An error inside the
    block removes it. With ``serve``, ``say`` gets where to watch it when it opens, and
    ``hold(served)`` keeps the server up after a launch that ended normally (the CLI's waits for
    Ctrl-C). ``live_kw`` go to :class:`LiveRun`.
    """
    with recording(sinks, keep_on_interrupt=True) as stream:
        live = LiveRun(stream.rec, run_dir, **live_kw)
        if stream.served is not None and say is not None:
            say(serving_line(stream.served, "the training run"))
        live.start()
        try:
            yield live
        except KeyboardInterrupt:
            with contextlib.suppress(KeyboardInterrupt):
                live.finish()
            raise
        live.finish()
        if stream.served is not None and hold is not None:
            stream.rec.flush()
            hold(stream.served)
