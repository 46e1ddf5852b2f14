"""Logging one training run DIR to rerun: the learning curves per group and each group's best walk
replayed on the robot.

Entity layout of a training run DIR, read through :mod:`mjx_imitation.rundir` (timelines
``update``: learning update u = 0 .. U, the final via-points' trial at u = U, as in report.md;
and ``sim_time``: seconds of the replayed walk)::

  /<name>/curves/<curve>/<group>         Scalars per update: the group's mean over its runs of
                                         the report's curves (run_results.CURVES): distance (m),
                                         falls_per_trial (perturbed trials, updates 0 .. u),
                                         e_m (m) and similarity (S_m), one series per group
  /<name>/walks/<group>/robot            Transform3D (static): the group's lane and the scale
  /<name>/walks/<group>/robot/bodies/... as for a recording (:mod:`mjx_imitation.viz.recording_view`):
                                         the best run's final via-points replayed on sim_time,
                                         and its first pose at update 0 (so the robots keep
                                         their limbs on the update timeline)
  /<name>/walks/<group>/distance         Scalars per control step: forward distance (m)
  /<name>/walks/<group>/info             TextLog: which run, its final trial, the replayed result

The best run of a group is the one ``export`` picks (``run_results.best_runs``: the highest E_M
over the robustness set of the final walks that did not fall in their final trial, once they are
replayed; else the highest final E_M); its via-points are the latest checkpoint's (``rundir.restore``), the final
ones once the run is done.
"""

from __future__ import annotations

import dataclasses
from pathlib import Path

import numpy as np

from mjx_imitation.errors import ConfigError
from mjx_imitation.viz.geometry import _color, robot_geometry, simulate_poses
from mjx_imitation.viz.log import (
    _check_scale, _duration_col, _log_robot_poses, _log_robot_static, _rr, _send_scalars,
    _stream, entity_part,
)

UPDATE_TIMELINE = "update"
SIM_TIMELINE = "sim_time"
DEFAULT_RUN_ROBOT_SCALE = 1.0
DEFAULT_LANE_M = 0.4  # between the groups' robots in a run view, metres before scaling


def _curve_name(key: str) -> str:
    from mjx_imitation.rundir import results as run_results

    c = next(c for c in run_results.CURVES if c.key == key)
    return f"{c.key}: {c.ylabel}"


def log_run(run_dir, rec=None, *, name: str | None = None, robot: bool = True,
            robot_scale: float = DEFAULT_RUN_ROBOT_SCALE, lane_m: float = DEFAULT_LANE_M,
            seconds: float | None = None) -> dict:
    """Log a training run: learning curves per group and each group's best walk on the robot.

    The run is read through :mod:`mjx_imitation.rundir` (metrics.json by ``read_metrics``, the
    via-points by ``restore``); the curves and the best runs are the report's
    (:func:`mjx_imitation.rundir.results.curve`, :func:`mjx_imitation.rundir.results.best_runs`).

    Args:
      run_dir: a ``mjx-imitation train`` run directory (metrics.json; checkpoints for the walks).
      rec: the RecordingStream (default: rerun's global one).
      name: the entity prefix (default: the directory's name).
      robot: replay each group's best walk (needs a checkpoint; skipped with a warning if none).
      robot_scale: drawing scale of the robots (default 1: true size).
      lane_m: the groups' robots stand this far apart sideways (metres before scaling).
      seconds: how long each walk plays (default: one trial, ``trial.walking_steps`` steps).
    Returns:
      a summary dict (entity, groups, updates: the last learning update on the curves, best:
      {group: {run, seed, update, final trial and replayed distance/fall}}, warnings).
    Raises:
      rundir.RunDirError: the directory or its metrics.json is missing or malformed.
    """
    from mjx_imitation import rundir
    from mjx_imitation.rundir import results as run_results

    rr = _rr()
    rec = _stream(rec)
    _check_scale(robot_scale)
    run_dir = Path(run_dir)
    if not run_dir.is_dir():
        raise rundir.RunDirError(run_dir, "no such directory")
    doc = rundir.read_metrics(run_dir)
    root = "/" + entity_part(name or run_dir.resolve().name)
    groups = list(doc["groups"])
    summary: dict = {"input": str(run_dir), "kind": "run", "entity": root, "groups": groups,
                     "updates": None, "final": doc["final"] is not None,
                     "timelines": [UPDATE_TIMELINE, SIM_TIMELINE], "curves": [c.key for c in run_results.CURVES],
                     "best": {}, "robot_scale": None, "warnings": []}
    rec.log(root, rr.ViewCoordinates.RIGHT_HAND_Z_UP, static=True)
    summary["updates"] = _log_curve_means(rec, root, doc)
    if summary["updates"] is None:
        summary["warnings"].append("no learning update completed yet: no curves")
    if robot:
        _log_run_walks(rec, root, run_dir, doc, groups, robot_scale, lane_m, seconds, summary)
    return summary


def _curve_path(root: str, key: str, group: str) -> str:
    return f"{root}/curves/{key}/{entity_part(group)}"


def _log_curve_means(rec, root: str, doc: dict, *, after: int = -1,
                     styled: set | None = None) -> int | None:
    """Log each group's mean of the report's curves (``run_results.curve``, ``report.stats.band``) of ``doc``
    (a metrics.json document, or one as complete: config, runs, groups, per_run, final) at the
    learning updates u > ``after``, on the ``update`` timeline; returns the last update logged of
    any curve (None: none). A series' style (its name and colour) is logged once: ``styled`` holds
    the paths already styled (updated here; None: style every series logged now)."""
    from mjx_imitation.rundir import results as run_results
    from mjx_imitation.report.stats import band

    rr = _rr()
    groups = list(doc["groups"])
    labels = np.array([r["group"] for r in doc["runs"]])
    last = None
    for c in run_results.CURVES:
        x, values = run_results.curve(doc, c.key)
        keep = x > after
        if not keep.any():
            continue
        x, values = x[keep], values[:, keep]
        last = max(last if last is not None else -1, int(x[-1]))
        for gi, g in enumerate(groups):
            sel = labels == g
            if not sel.any():
                continue
            mean, _, _ = band(values[sel], c.lower, c.upper)
            path = _curve_path(root, c.key, g)
            if styled is None or path not in styled:
                rec.log(path, rr.SeriesLines(names=[g], colors=[_color(gi)]), static=True)
                if styled is not None:
                    styled.add(path)
            _send_scalars(rec, path, UPDATE_TIMELINE, x, mean, sequence=True)
    return last


def _log_run_walks(rec, root, run_dir, doc, groups, scale, lane_m, seconds, summary) -> None:
    from mjx_imitation import rundir
    from mjx_imitation.rundir import results as run_results

    rr = _rr()
    try:
        run = rundir.restore(run_dir)
    except (rundir.RunDirError, ConfigError) as err:
        summary["warnings"].append(f"best walks not shown: {err}")
        return
    setup, u = run.setup, run.learning_update
    final = doc["final"]
    if final is None:
        summary["warnings"].append(
            f"the run has no final trial yet: the walks are the via-points of the latest checkpoint "
            f"(learning update {u}), each group's run chosen by the E_M of the last measured update")
    elif u != final["update"]:
        summary["warnings"].append(f"the latest checkpoint is learning update {u}, not the final "
                                   f"{final['update']}: its via-points are replayed")
    physics = setup.cfg.physics
    model = setup.model
    geometry = robot_geometry(model)
    seconds = seconds if seconds is not None else setup.spec.seconds
    theta = np.asarray(run.state["theta"])
    layout = setup.layout
    measured = final["per_run"] if final is not None and u == final["update"] else None
    best = run_results.best_runs(doc)
    for gi, g in enumerate(groups):
        r = best.get(g)
        if r is None:
            continue
        base = f"{root}/walks/{entity_part(g)}"
        sim = _log_walk(rec, base, model, geometry, _run_viaset(layout, theta[r], g, r), g, gi,
                        seconds, physics, scale, lane_m, SIM_TIMELINE)
        # On the update timeline the robot stands in its first pose (with its limbs), so the 3D
        # view is not empty beside the learning curves; it walks on sim_time.
        first = {k: v[:1] for k, v in sim.items()}
        _log_robot_poses(rec, f"{base}/robot", model, [0], first, UPDATE_TIMELINE, sequence=True)
        distance_m, fall_time_s = _walk_outcome(sim)
        run_row = doc["runs"][r]
        info = {"run": int(r), "seed": int(run_row["seed"]), "w_s": run_row["w_s"], "update": u,
                "distance_m": distance_m, "fell": fall_time_s is not None, "fall_time_s": fall_time_s}
        if measured is not None:
            info["final_trial"] = {f: measured[f][r] for f in ("distance", "fell", "e_m", "similarity")}
        rob = (doc.get("robustness") or {}).get("per_run")
        if rob is not None and measured is not None:
            info["robustness"] = {k: rob[k][r] for k in rob}
        engine = doc.get("engine", "mjx")
        text = (f"{g}: best run {r} (seed {info['seed']}), via-points of learning update {u}"
                + ("" if measured is None else
                   f"; its final trial ({engine}): " + ", ".join(
                       f"{k} {_num(v)}" for k, v in info["final_trial"].items()))
                + ("" if "robustness" not in info else
                   f"; robustness set ({doc['robustness']['conditions']} conditions): falls "
                   f"{info['robustness']['fall_fraction']:.1%}, D {info['robustness']['distance_mean_m']:.3f} ± "
                   f"{info['robustness']['distance_se_m']:.3f} m")
                + f"; replayed here (MuJoCo C) {seconds:.2f} s: distance {info['distance_m']:.3f} m"
                + (f", fell at {info['fall_time_s']:.2f} s" if info["fell"] else ", no fall"))
        rec.send_columns(f"{base}/info", indexes=[_duration_col(SIM_TIMELINE, [0.0]),
                                                  rr.TimeColumn(UPDATE_TIMELINE, sequence=[0])],
                         columns=rr.TextLog.columns(text=[text]))
        summary["best"][g] = info
    summary["robot_scale"] = float(scale)
    summary["walk_seconds"] = float(seconds)


def _run_viaset(layout, theta_run, group: str, run: int):
    """The via-point set of one run's parameters ``theta_run`` [P] (rad), named after it."""
    return dataclasses.replace(layout.base, angles=layout.angles_of(theta_run),
                               name=f"{layout.base.name} ({group}, run {run})")


def _log_walk(rec, base: str, model, geometry, viaset, group: str, lane: int, seconds: float,
              physics, scale: float, lane_m: float, timeline: str, t0: float = 0.0,
              static: bool = True) -> dict:
    """Play ``viaset`` for ``seconds`` in MuJoCo C (:func:`simulate_poses`) and log the walk: the
    robot's poses under ``base/robot`` and its forward distance (m) at ``base/distance``, on
    ``timeline`` from ``t0`` s; with ``static``, also the lane (``lane`` x ``lane_m``, scaled),
    the robot's bodies and the series' name and colour. Returns the simulation."""
    rr = _rr()
    sim = simulate_poses(model, viaset, seconds, physics)
    robot_root = f"{base}/robot"
    if static:
        rec.log(robot_root, rr.Transform3D(translation=[0.0, -lane * lane_m * scale, 0.0],
                                           scale=float(scale)), static=True)
        _log_robot_static(rec, robot_root, model, geometry)
        rec.log(f"{base}/distance", rr.SeriesLines(names=[group], colors=[_color(lane)]), static=True)
    t = t0 + np.asarray(sim["time"], np.float64)
    _log_robot_poses(rec, robot_root, model, t, sim, timeline)
    _send_scalars(rec, f"{base}/distance", timeline, t, sim["distance"])
    return sim


def _walk_outcome(sim: dict) -> tuple[float, float | None]:
    """(distance m at the fall, or at the end; the fall's time s, or None) of a simulated walk."""
    fell_at = np.flatnonzero(sim["fell"])
    if fell_at.size:
        return float(sim["distance"][fell_at[0]]), float(sim["time"][fell_at[0]])
    return float(sim["distance"][-1]), None


def _num(v) -> str:
    return "n/a" if v is None else f"{float(v):.3f}"
