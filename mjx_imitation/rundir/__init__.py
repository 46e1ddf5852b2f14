"""The run directory: the one package that reads and writes a training run.

A run directory DIR holds

  config.yaml              the resolved TrainConfig (what the run computes)
  demonstration.csv        the procedural demonstrator's recording (when demo.path = demonstrator)
  demonstration.labels.json  its ground-truth labels
  demonstration.npz        the folded demonstrated walking cycle (demonstration.WalkDemonstration)
  checkpoints/<step>/      orbax checkpoints of the whole learning state (see :func:`empty_state`)
  checkpoints/<step>/files.sha256  the SHA-256 of each of that checkpoint's files, checked first
  checkpoints/<step>/state.sha256  the SHA-256 of that checkpoint's state, checked on restore
  metrics.json             everything measured (schema below), rewritten atomically at each checkpoint
  evaluation.json          what ``mjx-imitation evaluate`` computed of the finished run for the
                           report (the robustness replay when training did not store it, the
                           reachable S_m): {"robustness": {...}, "reachable": {...}}
  .lock                    held (flock) by the launch running in DIR; holds its pid
  report.md, fig*.png      the report (``report`` module; written by the command line, not by train)

Everything else reaches a run through here: :class:`Setup` (model, walk, parameter layout, runs,
trial spec) is built once from a config; :func:`restore` gives a run back in one call (its config,
setup, metrics and the state of a checkpoint), the way brax's ``checkpoint.load`` does;
:func:`read_metrics` is the one validator of metrics.json, raising :class:`RunDirError`;
:func:`load_checkpoint` gives the commands (export, render) a run's checkpoint as a
:class:`Checkpoint`, and :func:`select_run` picks one of its runs for a ``--run`` selector or the
best one (:mod:`~mjx_imitation.rundir.selection`).

A corrupt checkpoint (a file missing, zeroed or with flipped bytes: a SHA-256 that differs from
files.sha256, orbax/tensorstore errors, or a state whose SHA-256 differs from state.sha256) is
skipped for the newest intact one, with an :class:`~mjx_imitation.errors.InputWarning` naming it and why
(:meth:`Checkpointer.restore_latest_intact`); :func:`restore` and ``train --resume`` go through it.

Update numbering, the same everywhere: learning update u (u = 0 .. U) names the via-points after u
learning updates. ``per_run[field][run][u]`` for u < U is the trial of update u's via-points (the
set update u + 1 starts from); ``final.per_run[field][run]`` is the trial of update U's via-points,
the learned result. The checkpoint of learning update u is orbax step F + u, F the number of
baseline-fit updates (0 without a baseline); ``checkpoint_step`` / ``learning_update`` convert.

metrics.json schema (``SCHEMA_VERSION``):
  config, completed_updates, num_updates, runs[i] {index, group, w_s, w_d, seed, baseline, control,
  control_w_s}, groups, fields, per_run {field: [R][completed_updates]}, final {update, per_run
  {trial field: [R]}} (null until the last update is done), viapoints {updates [K], theta_deg
  [K][R][P]}, baseline_fit {completed_updates, num_updates, runs, per_run}, parameters [P],
  demonstration, trial, timing, schema_version.
"""

from mjx_imitation.rundir.checkpoints import Checkpointer, as_numpy, state_digest
from mjx_imitation.rundir.files import (CHECKPOINT_DIR, CONFIG_FILE, DEMONSTRATION_FILE, DIGEST_FILE, EVALUATION_FILE,
                                        FILES_DIGEST_FILE, LOCK_FILE, METRICS_FILE, SCHEMA_VERSION,
                                        CorruptCheckpointError, RunDirError, RunDirLockedError, RunLock, finite_or_null,
                                        write_bytes_atomic, write_json_atomic, write_text_atomic)
from mjx_imitation.rundir.layout import RunDir, Setup
from mjx_imitation.rundir.metrics import (as_stored, build_metrics, empty_state, metric_fields, read_metrics,
                                          trial_fields, validate_metrics)
from mjx_imitation.rundir.restored import RestoredRun, restore
from mjx_imitation.rundir.selection import (Checkpoint, checkpoint_metrics, load_checkpoint, run_label, select_run,
                                            trial_seconds)

__all__ = ["Checkpointer", "state_digest", "CHECKPOINT_DIR", "CONFIG_FILE", "DEMONSTRATION_FILE", "DIGEST_FILE",
           "EVALUATION_FILE", "FILES_DIGEST_FILE", "LOCK_FILE", "METRICS_FILE", "SCHEMA_VERSION",
           "CorruptCheckpointError", "RunDirError", "RunDirLockedError", "RunLock", "finite_or_null",
           "write_bytes_atomic", "write_json_atomic", "write_text_atomic", "RunDir", "Setup", "as_stored",
           "build_metrics", "empty_state", "metric_fields",
           "read_metrics", "trial_fields", "validate_metrics", "RestoredRun", "as_numpy", "restore",
           "Checkpoint", "checkpoint_metrics", "load_checkpoint", "run_label", "select_run", "trial_seconds"]
