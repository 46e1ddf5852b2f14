"""metrics.json: the checkpointed state's fields, the document built from it (schema below), its
validator and reader."""

from __future__ import annotations

import json
from pathlib import Path
from typing import TYPE_CHECKING

import numpy as np

from mjx_imitation.rundir.files import METRICS_FILE, SCHEMA_VERSION, RunDirError

if TYPE_CHECKING:
    from mjx_imitation.rundir.layout import Setup


def metric_fields() -> tuple:
    from mjx_imitation.learning import sweep

    return sweep.metric_fields()


def trial_fields() -> tuple:
    from mjx_imitation.learning import sweep

    return sweep.trial_fields()


def empty_state(setup: Setup) -> dict:
    """The checkpointed state of a run before its first update.

    theta [R, P] rad, cumulative_falls [R], metrics {field: [U, R]}, final {trial field: [R]},
    final_done [] (1 once the final trial is in), theta_history [K, R, P] (rad, at
    setup.history_updates()), step [] (orbax step = updates done). The baseline's fit entries
    exist only when there is a baseline (orbax cannot save zero-size arrays).
    """
    runs, layout, cfg = setup.runs, setup.layout, setup.cfg
    R = runs.count
    nb = int(np.sum(runs.baseline))
    F = setup.fit_updates
    U = cfg.learning.num_updates
    theta0 = np.tile(layout.theta0().astype(np.float32), (R, 1))
    tree = {
        "theta": theta0,
        "cumulative_falls": np.zeros(R, np.int32),
        "metrics": {f: np.zeros((U, R), np.float32) for f in metric_fields()},
        "final": {f: np.zeros(R, np.float32) for f in trial_fields()},
        "final_done": np.zeros((), np.int32),
        # entry 0 is update 0: the stock via-points (the baseline's rows are replaced after its fit)
        "theta_history": np.repeat(theta0[None], len(setup.history_updates()), axis=0),
        "step": np.zeros((), np.int32),
    }
    if F:
        tree["fit_theta"] = theta0[np.flatnonzero(runs.baseline)].copy()
        tree["fit_falls"] = np.zeros(nb, np.int32)
        tree["fit_metrics"] = {f: np.zeros((F, nb), np.float32) for f in metric_fields()}
    return tree


def as_stored(values) -> np.ndarray:
    """Metric values as metrics.json stores them: float64 of the (float32) state, rounded to 6
    decimals (NaN stays NaN, written as null). Shape kept."""
    return np.asarray(values, np.float64).round(6)


def build_metrics(setup: Setup, state: dict, demo_summary: dict, timing: dict,
                  robustness: dict | None = None) -> dict:
    """The metrics.json document of a state tree (:func:`empty_state`); ``robustness``: the final
    walks' replay over the robustness set (robustness.run_replays), once measured."""
    cfg, runs, layout = setup.cfg, setup.runs, setup.layout
    F, U = setup.fit_updates, cfg.learning.num_updates
    step = int(state["step"])
    done_fit, done_learn = min(step, F), max(0, step - F)
    fields = metric_fields()

    def rows(arrays, n):
        return {f: as_stored(arrays[f][:n]).T.tolist() for f in fields}

    history = setup.history_updates()
    kept = [i for i, u in enumerate(history) if u <= done_learn and step >= F]
    final = None
    if int(state["final_done"]):
        final = {"update": U, "checkpoint_step": setup.checkpoint_step(U),
                 "per_run": {f: as_stored(state["final"][f]).tolist()
                             for f in trial_fields()}}
    update_s = timing.get("update_s") or []
    import jax

    return {
        "schema_version": SCHEMA_VERSION,
        "engine": cfg.engine,
        "config": cfg.to_dict(),
        "completed_updates": done_learn,
        "num_updates": U,
        "runs": [
            {"index": i, "group": runs.labels[i], "w_s": float(runs.w_s[i]), "w_d": float(runs.w_d[i]),
             "seed": int(runs.seed[i]), "baseline": bool(runs.baseline[i]), "control": bool(runs.control[i]),
             "control_w_s": float(runs.control_w_s[i])}
            for i in range(runs.count)
        ],
        "groups": runs.groups(),
        "fields": list(fields),
        "per_run": rows(state["metrics"], done_learn),
        "final": final,
        "viapoints": {
            "updates": [history[i] for i in kept],
            "checkpoint_steps": [setup.checkpoint_step(history[i]) for i in kept],
            "theta_deg": [np.degrees(np.asarray(state["theta_history"][i], np.float64)).round(4).tolist()
                          for i in kept],
        },
        "baseline_fit": {
            "completed_updates": done_fit,
            "num_updates": F,
            "runs": [int(i) for i in np.flatnonzero(runs.baseline)],
            "per_run": rows(state["fit_metrics"], done_fit) if F else {f: [] for f in fields},
        },
        "parameters": list(layout.names),
        "robustness": robustness,
        "demonstration": demo_summary,
        "trial": {"seconds": setup.spec.seconds, "control_steps": setup.spec.num_control_steps,
                  "physics_steps": setup.spec.physics_steps},
        "timing": {
            "first_update_of_phase_s": timing.get("first_update_s", {}),
            "mean_update_s": float(np.mean(update_s)) if update_s else None,
            "device": f"{jax.devices()[0].platform}:{jax.devices()[0].device_kind}",
            "devices": timing.get("devices"),
            "engine_threads": timing.get("engine_threads"),
            "wall_s": timing.get("wall_s"),
            "resumed": timing.get("resumed", 0),
        },
    }


def _fail(path, what):
    raise RunDirError(path, what)


def _check_rows(path, name, rows, num_runs, length=None):
    if not isinstance(rows, list) or len(rows) != num_runs:
        _fail(path, f"{name} must list {num_runs} runs, got "
                    f"{len(rows) if isinstance(rows, list) else type(rows).__name__}")
    for i, row in enumerate(rows):
        if not isinstance(row, list):
            _fail(path, f"{name}[{i}] must be a list of numbers")
        if length is not None and len(row) != length:
            _fail(path, f"{name}[{i}] has {len(row)} values, expected {length}")
        for v in row:
            if v is not None and (isinstance(v, bool) or not isinstance(v, (int, float))):
                _fail(path, f"{name}[{i}] holds {v!r}, expected numbers or null")


def validate_metrics(doc, path="metrics.json") -> dict:
    """Check a metrics.json document against the schema; returns it. Raises RunDirError."""
    if not isinstance(doc, dict):
        _fail(path, "expected a JSON object at the top level")
    version = doc.get("schema_version")
    if version != SCHEMA_VERSION:
        _fail(path, f"schema_version {version!r}: this version of mjx-imitation reads version "
                    f"{SCHEMA_VERSION} (re-run the training or use the version that wrote it)")
    for key in ("runs", "groups", "per_run", "completed_updates", "num_updates", "fields", "viapoints"):
        if key not in doc:
            _fail(path, f"missing the key {key!r}")
    runs = doc["runs"]
    if not isinstance(runs, list) or not runs or not all(isinstance(r, dict) and "group" in r for r in runs):
        _fail(path, "'runs' must be a non-empty list of objects with a 'group'")
    n = doc["completed_updates"]
    if isinstance(n, bool) or not isinstance(n, int) or n < 0:
        _fail(path, f"'completed_updates' must be an integer >= 0, got {n!r}")
    per_run = doc["per_run"]
    if not isinstance(per_run, dict):
        _fail(path, "'per_run' must be an object of fields")
    for f in metric_fields():
        if f not in per_run:
            _fail(path, f"per_run lacks the field {f!r}")
        _check_rows(path, f"per_run.{f}", per_run[f], len(runs), n)
    final = doc.get("final")
    if final is not None:
        if not isinstance(final, dict) or not isinstance(final.get("per_run"), dict):
            _fail(path, "'final' must be null or an object with 'per_run'")
        for f in trial_fields():
            values = final["per_run"].get(f)
            if not isinstance(values, list) or len(values) != len(runs):
                _fail(path, f"final.per_run.{f} must list {len(runs)} values")
    fit = doc.get("baseline_fit")
    if fit is not None:
        if not isinstance(fit, dict):
            _fail(path, "'baseline_fit' must be an object")
        fit_rows = fit.get("runs", [])
        if not isinstance(fit_rows, list) or not all(isinstance(i, int) and 0 <= i < len(runs) for i in fit_rows):
            _fail(path, "baseline_fit.runs must list run indices")
        for f, rows in (fit.get("per_run") or {}).items():
            if fit_rows:
                _check_rows(path, f"baseline_fit.per_run.{f}", rows, len(fit_rows))
    return doc


def read_metrics(path) -> dict:
    """metrics.json, validated (:func:`validate_metrics`)."""
    path = Path(path)
    if path.is_dir():
        path = path / METRICS_FILE
    try:
        doc = json.loads(path.read_text())
    except FileNotFoundError:
        raise RunDirError(path, "no such file (has the run completed an update?)") from None
    except (OSError, UnicodeDecodeError) as err:
        raise RunDirError(path, f"cannot be read: {err}") from None
    except json.JSONDecodeError as err:
        raise RunDirError(path, f"not valid JSON: {err.msg}", err.lineno) from None
    except Exception as err:  # noqa: BLE001 (nesting too deep, an integer too long, ...)
        from mjx_imitation import resources

        raise RunDirError(path, f"not valid JSON: {resources.parse_failure(err)}") from None
    return validate_metrics(doc, path)
