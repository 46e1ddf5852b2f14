"""Export one run's learned via-points for a robot (``mjx-imitation export``).

``export(source, out, run=...)`` restores a run directory's checkpoint (``rundir.restore``), picks a
run (``--run`` selector, default the best final E_M), turns its parameters into the via-point set
exactly as the file will describe it, refuses a motion that breaks a limit
(:mod:`mjx_imitation.export.checks`), maps the angles to servo units
(:mod:`mjx_imitation.servo_map`) and writes JSON or CSV (:mod:`mjx_imitation.export.files`), with
the trial that measured exactly these via-points, their replay over the config's robustness set
(:mod:`mjx_imitation.robustness`) and over a longer horizon. The file formats: ``docs/export_format.md``.
"""

from __future__ import annotations

import dataclasses
import datetime
import math
from collections.abc import Sequence
from pathlib import Path
from typing import Any

import numpy as np

from mjx_imitation import __version__, robot, viapoints
from mjx_imitation.errors import ConfigError, InputFileError, MjxImitationError
from mjx_imitation.export.checks import (  # noqa: F401  (re-exported: the export's public API)
    DEFAULT_CHECK_STEP_MS, Violation, format_ms, check_motion, refusal_message,
)
from mjx_imitation.export.viaset import (  # noqa: F401  (re-exported)
    ANGLE_DECIMALS, CLAMP_TOLERANCE_DEG, export_angles_deg, exported_viaset,
)
from mjx_imitation.export.files import (  # noqa: F401
    FORMAT, TRAJECTORY, _csv_text, _json_text, _jsonable, _ms, read_csv,
)
from mjx_imitation.servo_map import DEFAULT_SERVO_MAP, ServoMap, _plain_number, load_servo_map  # noqa: F401

__all__ = [
    "FORMAT",
    "DEFAULT_SERVO_MAP",
    "ExportRefusedError",
    "ServoMap",
    "load_servo_map",
    "Checkpoint",
    "load_checkpoint",
    "run_label",
    "select_run",
    "export_angles_deg",
    "export_viaset",
    "exported_viaset",
    "Violation",
    "check_motion",
    "refusal_message",
    "export",
    "read_csv",
    "format_ms",
]


class ExportRefusedError(MjxImitationError, ValueError):
    """The motion breaks a joint range, the servo speed limit or a servo's range.

    Attributes:
      violations: the :class:`Violation` list (worst sample per joint and kind).
    """

    def __init__(self, message: str, violations: Sequence["Violation"] = ()):
        super().__init__(message)
        self.violations = tuple(violations)


# --------------------------------------------------------------------------------------------
# Checkpoints and runs
# --------------------------------------------------------------------------------------------


@dataclasses.dataclass(frozen=True, eq=False)
class Checkpoint:
    """One restored checkpoint of a training run directory.

    Attributes:
      run_dir, checkpoint_dir: the run directory and ``run_dir/checkpoints/<step>``.
      step: the checkpoint's step (baseline fit updates + learning updates done).
      cfg, layout, runs: the run's TrainConfig, sweep.ParameterLayout and sweep.Runs.
      state: the restored state tree (``state["theta"][run]``: learned parameters, rad).
      fit_updates, learn_updates: updates of each phase done at ``step``.
      metrics: field -> [R] values of the last learning update done (None before the first),
        from metrics.json when it holds that update, else from the checkpoint itself.
      metrics_source: "metrics.json", "checkpoint" or None.
      robust_e_m: [R] the final walks' E_M over the robustness set (rundir.results.robust_e_m)
        when this is the final checkpoint and metrics.json holds their replay, else None.
      joint_ranges_deg: the model's joint ranges (degrees), by joint name.
    """

    run_dir: Path
    checkpoint_dir: Path
    step: int
    cfg: Any
    layout: Any
    runs: Any
    state: dict
    fit_updates: int
    learn_updates: int
    metrics: dict | None
    metrics_source: str | None
    joint_ranges_deg: dict
    robust_e_m: np.ndarray | None = None


def _resolve_source(path: Path) -> tuple[Path, int | None]:
    if path.parent.name == "checkpoints" and path.name.isdigit() and (
        path.parent.parent / "config.yaml"
    ).is_file():
        return path.parent.parent, int(path.name)  # load_checkpoint says if the step is missing
    if not path.exists():
        raise InputFileError(path, "no such run directory or checkpoint")
    if (path / "config.yaml").is_file():
        return path, None
    if path.name == "checkpoints" and (path.parent / "config.yaml").is_file():
        return path.parent, None
    if path.parent.name == "checkpoints" and (path.parent.parent / "config.yaml").is_file():
        # a numeric name returned above
        raise InputFileError(path, "not a checkpoint (expected DIR/checkpoints/<step>)")
    raise InputFileError(
        path, "not a training run directory (no config.yaml) nor one of its checkpoints "
        "(DIR/checkpoints/<step>)"
    )


def load_checkpoint(source) -> Checkpoint:
    """Restore a run directory's latest checkpoint, or the checkpoint ``DIR/checkpoints/<step>``."""
    from mjx_imitation import rundir

    source = Path(source)
    run_dir, step = _resolve_source(source)
    rd = rundir.RunDir(run_dir)
    if not rd.checkpoint_dir.is_dir():
        raise ConfigError(f"{run_dir}: no checkpoint yet")
    run = rundir.restore(run_dir, step)  # a step not there: "DIR/checkpoints/<step>: no such checkpoint ..."
    setup, tree = run.setup, run.state
    F = setup.fit_updates
    fit_done, learn_done = min(run.step, F), max(0, run.step - F)
    metrics, msource = checkpoint_metrics(rd, setup, tree, run.step)
    robust = None
    if msource == "metrics.json final":  # the replay of exactly these (the final) via-points
        from mjx_imitation.rundir import results as run_results

        doc = rd.read_metrics()
        replay = doc.get("robustness") or rd.read_evaluation().get("robustness")
        robust = run_results.robust_e_m(doc, replay)
    return Checkpoint(
        run_dir=run_dir,
        checkpoint_dir=rd.checkpoint_dir / str(run.step),
        step=run.step,
        cfg=setup.cfg,
        layout=setup.layout,
        runs=setup.runs,
        state=tree,
        fit_updates=fit_done,
        learn_updates=learn_done,
        metrics=metrics,
        metrics_source=msource,
        joint_ranges_deg=robot.joint_ranges_deg(setup.model),
        robust_e_m=robust,
    )


def checkpoint_metrics(rd, setup, tree, step: int):
    """The trial of the via-points this checkpoint holds: ({trial field: [R]}, source) or
    (None, None) when they have not been played yet.

    Learning update u's via-points (checkpoint F + u) are measured by update u + 1 (metrics.json
    ``per_run[f][r][u]``), and the last ones by the final trial (``final``); see rundir.py.
    """
    from mjx_imitation import rundir

    u = setup.learning_update(step)
    U = setup.cfg.learning.num_updates
    if u < 0:
        return None, None  # inside the baseline's fit
    fields = rundir.trial_fields()
    doc = rd.read_metrics() if rd.metrics_path.is_file() else None
    if u == U:
        if doc is not None and doc["final"] is not None:
            return {f: _nan_array(doc["final"]["per_run"][f]) for f in fields}, "metrics.json final"
        if int(tree["final_done"]):
            return {f: np.asarray(tree["final"][f], np.float64) for f in fields}, "checkpoint final"
        return None, None
    if doc is not None and doc["completed_updates"] > u:
        return {f: _nan_array([row[u] for row in doc["per_run"][f]]) for f in fields}, "metrics.json"
    return None, None


def _nan_array(values) -> np.ndarray:
    return np.array([np.nan if v is None else float(v) for v in values], np.float64)


def run_label(runs, i: int) -> str:
    """``w_S=0.6,seed=0`` / ``baseline,seed=1`` / ``control,w_S=0.6,seed=0``: how --run names run ``i``."""
    if runs.control[i]:
        return f"control,{runs.labels[i].split(' ', 1)[1]},seed={int(runs.seed[i])}"
    return f"{runs.labels[i]},seed={int(runs.seed[i])}"


def _selector_error(text: str, item: str) -> ConfigError:
    return ConfigError(
        f"--run {text}: cannot read {item!r} (expected w_S=<weight> or baseline, optionally control, "
        "and seed=<n>, e.g. w_S=0.6,seed=0, baseline,seed=1 or control,w_S=0.6,seed=0; or index=<i>)"
    )


def _parse_selector(text: str) -> dict:
    sel: dict[str, Any] = {}
    items = [s.strip() for s in str(text).split(",")]
    if not any(items):
        raise _selector_error(text, text)
    for item in items:
        key, _, value = item.partition("=")
        key = key.strip().lower()
        value = value.strip()
        if item.lower() == "control":
            sel["control"] = True
        elif item.lower() == "baseline":
            if "w_s" in sel:
                raise ConfigError(f"--run {text}: give w_S=<weight> or baseline, not both")
            sel["baseline"] = True
        elif key in ("w_s", "ws") and value:
            if sel.get("baseline"):
                raise ConfigError(f"--run {text}: give w_S=<weight> or baseline, not both")
            try:
                sel["w_s"] = float(value)
            except ValueError:
                raise _selector_error(text, item) from None
        elif key in ("seed", "index") and value:
            try:
                sel[key] = int(value)
            except ValueError:
                raise _selector_error(text, item) from None
        else:
            raise _selector_error(text, item)
    return sel


def select_run(ckpt: Checkpoint, selector: str | None = None) -> tuple[int, str]:
    """(run index, how it was chosen) for ``--run selector`` (None: the best of all runs): of
    several candidates, the highest E_M over the robustness set where the final walks were
    replayed (rundir.results.robust_e_m), among those whose final trial did not fall (all, if
    every one fell), else the highest E_M of the checkpoint's trial."""
    runs = ckpt.runs
    candidates = list(range(runs.count))
    if selector is not None:
        sel = _parse_selector(selector)
        cand = []
        for i in candidates:
            if "index" in sel and i != sel["index"]:
                continue
            if sel.get("baseline") and not runs.baseline[i]:
                continue
            if bool(sel.get("control")) != bool(runs.control[i]) and "index" not in sel:
                continue
            weight = runs.control_w_s[i] if runs.control[i] else runs.w_s[i]
            if "w_s" in sel and (runs.baseline[i] or abs(float(weight) - sel["w_s"]) > 1e-6):
                continue
            if "seed" in sel and int(runs.seed[i]) != sel["seed"]:
                continue
            cand.append(i)
        if not cand:
            listed = ", ".join(f"{run_label(runs, i)} (index={i})" for i in range(runs.count))
            raise ConfigError(f"--run {selector}: no such run in {ckpt.run_dir}; its runs: {listed}")
        candidates = cand
    if len(candidates) == 1:
        return candidates[0], ("the only run" if selector is None else f"--run {selector}")
    if ckpt.metrics is None:
        raise ConfigError(
            f"{ckpt.checkpoint_dir}: the via-points of this checkpoint have not been played yet, so "
            f"there is no E_M to choose a run by; name one with --run "
            f"(e.g. --run {run_label(runs, candidates[0])})"
        )
    from mjx_imitation.rundir import results as run_results

    what = "all runs" if selector is None else f"the runs matching --run {selector}"
    if ckpt.robust_e_m is not None:  # among the walks that did not fall in their final trial
        stood = ~(np.asarray(ckpt.metrics["fell"]) > 0.5)
        best = run_results.best_of(ckpt.robust_e_m, candidates, stood)
        among = "" if not any(stood[c] for c in candidates) else " that did not fall in their final trial"
        return best, (f"best E_M over the robustness set ({float(ckpt.robust_e_m[best]):.6g} m; final trial "
                      f"{float(ckpt.metrics['e_m'][best]):.6g} m at update {ckpt.learn_updates}) of {what}{among}")
    best = run_results.best_of(ckpt.metrics["e_m"], candidates)
    value = float(ckpt.metrics["e_m"][best])
    return best, f"best final E_M ({value:.6g} m at update {ckpt.learn_updates}) of {what}"


# --------------------------------------------------------------------------------------------
# The exported motion
# --------------------------------------------------------------------------------------------



def export_viaset(ckpt: Checkpoint, run: int) -> tuple[viapoints.ViaPointSet, np.ndarray, np.ndarray, Any]:
    """(the set exactly as the export file describes it, degrees [K, J], times ms [K], period ms).

    The set equals what ``viapoint_files.load`` returns for the exported JSON.
    """
    runs = ckpt.runs
    name = f"{Path(ckpt.cfg.motion).stem}-{runs.labels[run]}-seed{int(runs.seed[run])}"
    return exported_viaset(ckpt.layout, ckpt.state["theta"][run], ckpt.joint_ranges_deg, name)


# The longer horizon every export also plays: a walk that learned on short trials may fall later.
HORIZON_MIN_SECONDS = 5.0
HORIZON_MIN_STEPS = 10


def trial_seconds(ckpt: Checkpoint) -> float:
    """The length (s) of the trials the run learned on (``trial.walking_steps`` of its walk)."""
    from mjx_imitation import playback

    return playback.default_seconds(ckpt.layout.base, ckpt.cfg.trial.walking_steps)


def horizon_seconds(ckpt: Checkpoint) -> float:
    """The export's longer horizon (s): at least HORIZON_MIN_STEPS walking steps and
    HORIZON_MIN_SECONDS, and never shorter than the trial."""
    from mjx_imitation import playback

    steps = max(HORIZON_MIN_STEPS, ckpt.cfg.trial.walking_steps)
    return max(HORIZON_MIN_SECONDS, playback.default_seconds(ckpt.layout.base, steps))


def play_horizon(physics, viaset, seconds: float) -> dict:
    """``metadata.horizon``: the walk played for ``seconds`` in MuJoCo C from the standing start:
    {seconds, fell, fall_time_s (None without a fall), distance_m (at the fall or the end)}."""
    from mjx_imitation import engine_mujoco, playback, rollout

    spec = rollout.RolloutSpec.from_seconds(seconds, physics)
    traj = engine_mujoco.play_mujoco(robot.load_model(physics), viaset, spec)
    fell, end = playback.fall_end(traj["fell"])
    return {"seconds": round(spec.seconds, 6), "fell": fell,
            "fall_time_s": round((end + 1) * spec.control_dt, 6) if fell else None,
            "distance_m": round(float(traj["distance"][end]), 6)}


def _format_for(out: Path, fmt: str | None) -> str:
    suffix = out.suffix.lower()
    if fmt is None:
        if suffix not in (".json", ".csv"):
            raise ConfigError(f"--format: not given, and --out {out} ends in neither .json nor .csv")
        fmt = suffix[1:]
    if fmt not in ("json", "csv"):
        raise ConfigError(f"--format: expected json or csv, got {fmt!r}")
    if fmt == "json" and suffix != ".json":
        raise ConfigError(
            f"--out {out}: a JSON export must end in .json (then it is a via-point file that "
            "mjx-imitation play reads)"
        )
    return fmt


def export(
    source,
    out,
    *,
    fmt: str | None = None,
    run: str | None = None,
    servo_map=None,
    check_step_ms: float = DEFAULT_CHECK_STEP_MS,
    allow_saturation: bool = False,
) -> dict:
    """Write the via-points of one run of a checkpoint to ``out`` (formats: module docstring).

    Args:
      source: a run directory, ``DIR/checkpoints`` or ``DIR/checkpoints/<step>``.
      out: the file to write (``.json`` for JSON).
      fmt: "json" or "csv"; None: from ``out``'s suffix.
      run: a ``--run`` selector (None: the best final E_M).
      servo_map: a servo map path or :class:`ServoMap` (None: configs/servo_map.yaml).
      check_step_ms: the sampling step of the limit checks (ms), in (0, 10].
      allow_saturation: export a curve that moves joints faster than the servo's speed limit.
        The simulation that measured the run limits every servo command to that speed, so what
        was measured is the saturated motion, and a servo that saturates the same way plays it;
        the file's ``checks.servo_speed_saturated`` lists where (the violations' descriptions).
        Joint and servo ranges are still refused.

    Returns a summary dict (out, format, run, selected_by, step, update, viapoints, joints,
    period_ms, max_speed_deg_s, speed_limit_deg_s, e_m, saturated_joints).

    Raises:
      ExportRefusedError: the motion breaks a joint range, the servo speed limit (unless
        ``allow_saturation``) or a servo range (nothing is written).
      ConfigError / InputFileError: bad arguments, source or servo map.
    """
    out = Path(out)
    fmt = _format_for(out, fmt)
    step_ms = float(check_step_ms)
    if not (math.isfinite(step_ms) and 0 < step_ms <= 10):
        raise ConfigError(f"--check-step-ms: must be in (0, 10] ms, got {check_step_ms!r}")
    smap = servo_map if isinstance(servo_map, ServoMap) else load_servo_map(servo_map)
    ckpt = load_checkpoint(source)
    index, how = select_run(ckpt, run)
    label = run_label(ckpt.runs, index)
    viaset, deg, times_ms, period_ms = export_viaset(ckpt, index)

    violations, checks = check_motion(viaset, ckpt.joint_ranges_deg, smap, step_ms)
    saturated = [v for v in violations if v.kind == "servo speed"] if allow_saturation else []
    violations = [v for v in violations if v not in saturated]
    if violations:
        raise ExportRefusedError(refusal_message(str(source), label, violations, step_ms), violations)
    if allow_saturation:
        checks["servo_speed_saturated"] = [v.describe() for v in saturated]

    from mjx_imitation import robustness, rundir

    seconds = trial_seconds(ckpt)
    grid = robustness.replay(ckpt.cfg.physics, viaset, seconds, ckpt.cfg.robustness,
                             threads=ckpt.cfg.engine_threads,
                             memory_bytes=int(ckpt.cfg.engine_memory_gb * 1024**3))
    horizon = play_horizon(ckpt.cfg.physics, viaset, horizon_seconds(ckpt))
    units = smap.to_units(deg)
    servo_info = smap.describe()
    metadata = {
        "format": FORMAT,
        "units": {"time": "ms", "angles": "deg", "servo": smap.units},
        "trajectory": TRAJECTORY[viaset.velocity_rule],
        "servo": {**servo_info, "viapoints": [[_plain_number(u) for u in row] for row in units]},
        "checks": checks,
        "provenance": _provenance(ckpt, index, how),
        "trial": {"seconds": seconds, "walking_steps": ckpt.cfg.trial.walking_steps},
        "robustness": grid.to_json(),
        "horizon": horizon,
    }
    if fmt == "json":
        text = _json_text(viaset, deg, times_ms, period_ms, metadata)
    else:
        text = _csv_text(viaset, deg, times_ms, period_ms, units, servo_info, metadata)
    out.parent.mkdir(parents=True, exist_ok=True)
    rundir.write_text_atomic(out, text)  # whole or not at all: no partial <out>.tmp left behind
    speeds = checks["max_speed_deg_s"]
    fastest = max(speeds, key=speeds.get)
    e_m = None if ckpt.metrics is None else _jsonable(float(ckpt.metrics["e_m"][index]))
    return {
        "out": str(out),
        "format": fmt,
        "run": label,
        "run_index": index,
        "selected_by": how,
        "step": ckpt.step,
        "update": ckpt.learn_updates,
        "viapoints": viaset.num_viapoints,
        "joints": viaset.num_joints,
        "period_ms": period_ms,
        "max_speed_deg_s": speeds[fastest],
        "max_speed_joint": fastest,
        "speed_limit_deg_s": checks["servo_speed_limit_deg_s"],
        "e_m": e_m,
        "distance_m": None if ckpt.metrics is None else _jsonable(float(ckpt.metrics["distance"][index])),
        "fell": None if ckpt.metrics is None else bool(ckpt.metrics["fell"][index] > 0.5),
        "metrics_source": ckpt.metrics_source,
        "trial_seconds": seconds,
        "horizon": horizon,
        "robustness_fall_fraction": grid.fall_fraction,
        "robustness_points": int(grid.fell.size),
        "robustness_summary": grid.summary(),
        "saturated_joints": [v.joint for v in saturated],
    }


def _provenance(ckpt: Checkpoint, run: int, how: str) -> dict:
    runs = ckpt.runs
    metrics = None
    if ckpt.metrics is not None:
        metrics = {
            "source": ckpt.metrics_source,
            "update": ckpt.learn_updates,
            "note": "the trial of exactly the exported via-points (learning update `update`; "
            "the final trial when update = num_updates)",
            **{f: _jsonable(round(float(v[run]), 6)) for f, v in ckpt.metrics.items()},
        }
    return {
        "exported_by": f"mjx_imitation {__version__}",
        "exported_at": datetime.datetime.now(datetime.timezone.utc).isoformat(timespec="seconds"),
        "source": str(ckpt.run_dir.resolve()),
        "checkpoint": str(ckpt.checkpoint_dir.resolve()),
        "checkpoint_step": ckpt.step,
        "update": ckpt.learn_updates,
        "num_updates": ckpt.cfg.learning.num_updates,
        "baseline_fit_updates": ckpt.fit_updates,
        "run": {
            "label": run_label(runs, run),
            "index": run,
            "group": runs.labels[run],
            "w_s": round(float(runs.w_s[run]), 6),  # float32 in Runs
            "w_d": round(float(runs.w_d[run]), 6),
            "seed": int(runs.seed[run]),
            "baseline": bool(runs.baseline[run]),
            "control": bool(runs.control[run]),
        },
        "selected_by": how,
        "training_seed": ckpt.cfg.seed,
        "motion": ckpt.cfg.motion,
        "learned_parameters": ckpt.layout.size,
        "metrics": metrics,
        "config_file": str((ckpt.run_dir / "config.yaml").resolve()),
        "config": ckpt.cfg.to_dict(),
    }
