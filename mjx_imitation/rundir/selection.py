"""A run directory's checkpoint as the commands read it, and which of its runs a ``--run``
selector or the default picks.

:func:`load_checkpoint` restores a run directory's latest checkpoint, or ``DIR/checkpoints/<step>``,
into a :class:`Checkpoint` (the run's config, parameter layout, runs, state, and the trial of exactly
the via-points it holds, :func:`checkpoint_metrics`); :func:`select_run` picks one of its runs for a
``--run`` selector (``w_S=0.6,seed=0``, ``baseline,seed=1``, ``control,w_S=0.6,seed=0``,
``index=<i>``; :func:`run_label` names a run that way) or, by default, the best one;
:func:`trial_seconds` is the length of the trials the run learned on. ``export`` and ``render``
read a run through here.
"""

from __future__ import annotations

import dataclasses
from pathlib import Path
from typing import Any

import numpy as np

from mjx_imitation.errors import ConfigError, InputFileError
from mjx_imitation.rundir import results as run_results
from mjx_imitation.rundir.layout import RunDir
from mjx_imitation.rundir.metrics import trial_fields
from mjx_imitation.rundir.restored import restore

__all__ = ["Checkpoint", "load_checkpoint", "checkpoint_metrics", "run_label", "select_run", "trial_seconds"]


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
      robust_choice: ([R] the final walks' E_M over the robustness set, [R] which of them may be
        chosen: those that did not fall in their final trial), as rundir.results.best_e_m gives
        them, when this is the final checkpoint and the run holds their replay; else None.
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
    robust_choice: tuple[np.ndarray, np.ndarray] | None = None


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
    from mjx_imitation import robot

    source = Path(source)
    run_dir, step = _resolve_source(source)
    rd = RunDir(run_dir)
    if not rd.checkpoint_dir.is_dir():
        raise ConfigError(f"{run_dir}: no checkpoint yet")
    run = restore(run_dir, step)  # a step not there: "DIR/checkpoints/<step>: no such checkpoint ..."
    setup, tree = run.setup, run.state
    F = setup.fit_updates
    fit_done, learn_done = min(run.step, F), max(0, run.step - F)
    doc = rd.read_metrics() if rd.metrics_path.is_file() else None
    metrics, msource = checkpoint_metrics(rd, setup, tree, run.step, doc=doc)
    choice = None
    if msource == "metrics.json final":  # the replay of exactly these (the final) via-points
        replay = doc.get("robustness") or rd.read_evaluation().get("robustness")
        e_m, eligible, _ = run_results.best_e_m(doc, replay)
        if eligible is not None:
            choice = (e_m, eligible)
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
        robust_choice=choice,
    )


def checkpoint_metrics(rd, setup, tree, step: int, doc: dict | None = None):
    """The trial of the via-points this checkpoint holds: ({trial field: [R]}, source) or
    (None, None) when they have not been played yet. ``doc``: the run's metrics.json when the
    caller has read it already (else it is read here, when there is one).

    Learning update u's via-points (checkpoint F + u) are measured by update u + 1 (metrics.json
    ``per_run[f][r][u]``), and the last ones by the final trial (``final``); see rundir.py.
    """
    u = setup.learning_update(step)
    U = setup.cfg.learning.num_updates
    if u < 0:
        return None, None  # inside the baseline's fit
    fields = trial_fields()
    if doc is None and rd.metrics_path.is_file():
        doc = rd.read_metrics()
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
    replayed (rundir.results.best_e_m), among those whose final trial did not fall (all, if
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
    what = "all runs" if selector is None else f"the runs matching --run {selector}"
    if ckpt.robust_choice is not None:  # among the walks that did not fall in their final trial
        e_m, stood = ckpt.robust_choice
        best = run_results.best_of(e_m, candidates, stood)
        among = "" if not any(stood[c] for c in candidates) else " that did not fall in their final trial"
        return best, (f"best E_M over the robustness set ({float(e_m[best]):.6g} m; final trial "
                      f"{float(ckpt.metrics['e_m'][best]):.6g} m at update {ckpt.learn_updates}) of {what}{among}")
    best = run_results.best_of(ckpt.metrics["e_m"], candidates)
    value = float(ckpt.metrics["e_m"][best])
    return best, f"best final E_M ({value:.6g} m at update {ckpt.learn_updates}) of {what}"


def trial_seconds(ckpt: Checkpoint) -> float:
    """The length (s) of the trials the run learned on (``trial.walking_steps`` of its walk)."""
    from mjx_imitation import playback

    return playback.default_seconds(ckpt.layout.base, ckpt.cfg.trial.walking_steps)
