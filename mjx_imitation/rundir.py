"""The run directory: the one module that reads and writes a training run.

A run directory DIR holds

  config.yaml              the resolved TrainConfig (what the run computes)
  demonstration.csv        the procedural demonstrator's recording (when demo.path = demonstrator)
  demonstration.labels.json  its ground-truth labels
  demonstration.npz        the folded demonstrated walking cycle (demonstration.WalkDemonstration)
  checkpoints/<step>/      orbax checkpoints of the whole learning state (see :func:`empty_state`)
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
:func:`read_metrics` is the one validator of metrics.json, raising :class:`RunDirError`.

A corrupt checkpoint (a file missing, zeroed or with flipped bytes: orbax/tensorstore errors, or
a state whose SHA-256 differs from the one written beside it) is skipped for the newest intact
one, with an :class:`~mjx_imitation.errors.InputWarning` naming it and why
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

from __future__ import annotations

import contextlib
import dataclasses
import hashlib
import json
import math
import os
import re
import signal
import sys
import threading
import warnings
import zipfile
from pathlib import Path

import numpy as np

from mjx_imitation import config as config_lib
from mjx_imitation.errors import InputFileError, InputWarning

SCHEMA_VERSION = 2
CONFIG_FILE = "config.yaml"
METRICS_FILE = "metrics.json"
EVALUATION_FILE = "evaluation.json"
DEMONSTRATION_FILE = "demonstration.npz"
CHECKPOINT_DIR = "checkpoints"
DIGEST_FILE = "state.sha256"  # in checkpoints/<step>/, beside orbax's files
LOCK_FILE = ".lock"


class RunDirError(InputFileError):
    """A run directory (or one of its files) is missing, malformed or inconsistent."""


class CorruptCheckpointError(RunDirError):
    """One checkpoint cannot be restored intact. Attributes: step, and (InputFileError's) reason."""

    def __init__(self, path, step: int, reason: str):
        super().__init__(path, reason)
        self.step = int(step)


class RunDirLockedError(RunDirError):
    """The run directory is in use: another launch holds DIR/.lock (the message names its pid)."""


# ----------------------------------------------------------------------------------------------
# the setup of a run


def _check_inside_servo_limits(motion, layout, model) -> None:
    """Learning starts from the motion's own curve and projects every step from there, so that
    curve must keep the servo's limits itself (ConfigError naming the first joint that does not)."""
    import math

    from mjx_imitation import robot, servo_limits
    from mjx_imitation.errors import ConfigError

    limits = servo_limits.limits_of(model)
    viaset = layout.viaset(layout.theta0())
    ok = np.asarray(servo_limits.feasible(viaset, limits))
    if ok.all():
        return
    ext = servo_limits.extremes(viaset)
    j = int(np.flatnonzero(~ok)[0])
    name = robot.JOINT_NAMES[j]
    raise ConfigError(
        f"motion: {motion!r} does not keep the servo's limits at {name} (speed up to "
        f"{math.degrees(float(ext.max_speed[j])):.1f} deg/s of {math.degrees(float(limits.max_speed[j])):.1f}, "
        f"angle {math.degrees(float(ext.min_angle[j])):.2f} to {math.degrees(float(ext.max_angle[j])):.2f} deg of "
        f"{math.degrees(float(limits.lower[j])):.2f} to {math.degrees(float(limits.upper[j])):.2f}); learning "
        "starts inside them: fix the motion or set learning.servo_limits=false")


@dataclasses.dataclass(frozen=True, eq=False)
class Setup:
    """What a config builds, once: the robot model, the walk, the learned parameters and the runs.

    cfg: the TrainConfig; model: mujoco.MjModel with cfg.physics; walk: the motion's ViaPointSet;
    layout: sweep.ParameterLayout; runs: sweep.Runs; spec: rollout.RolloutSpec of one trial.
    """

    cfg: config_lib.TrainConfig
    model: object
    walk: object
    layout: object
    runs: object
    spec: object

    @classmethod
    def of(cls, cfg: config_lib.TrainConfig) -> "Setup":
        from mjx_imitation import playback, robot, rollout, sweep
        from mjx_imitation.errors import ConfigError

        model = robot.load_model(cfg.physics)
        walk = playback.load_motion(cfg.motion, model)
        if not (walk.loop and walk.steps_per_cycle):
            raise ConfigError(f"motion: {cfg.motion!r} is not a walking cycle (needs loop and steps_per_cycle)")
        layout = sweep.ParameterLayout.of(walk, model, playback.listed_joints(cfg.motion), cfg.learning.joints,
                                          cfg.learning.viapoints)
        spec = rollout.RolloutSpec.from_seconds(playback.default_seconds(walk, cfg.trial.walking_steps),
                                                cfg.physics)
        if cfg.learning.servo_limits:
            _check_inside_servo_limits(cfg.motion, layout, model)
        return cls(cfg, model, walk, layout, sweep.Runs.of(cfg), spec)

    @property
    def fit_updates(self) -> int:
        """F: the baseline's fit updates (0 without a baseline)."""
        return self.cfg.sweep.baseline_fit_updates if np.any(self.runs.baseline) else 0

    @property
    def total_updates(self) -> int:
        return self.fit_updates + self.cfg.learning.num_updates

    def checkpoint_step(self, learning_update: int) -> int:
        return self.fit_updates + int(learning_update)

    def learning_update(self, checkpoint_step: int) -> int:
        return int(checkpoint_step) - self.fit_updates

    def history_updates(self) -> list[int]:
        """The learning updates whose via-points metrics.json keeps: 0, every checkpoint, U."""
        U, every = self.cfg.learning.num_updates, self.cfg.checkpoint_every
        F = self.fit_updates
        marks = {0, U} | {s - F for s in range(every, F + U + 1, every) if s >= F}
        return sorted(marks)


def metric_fields() -> tuple:
    from mjx_imitation import sweep

    return sweep.UpdateMetrics._fields


def trial_fields() -> tuple:
    from mjx_imitation import sweep

    return sweep.TRIAL_FIELDS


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


# ----------------------------------------------------------------------------------------------
# files


def finite_or_null(x):
    """JSON has no NaN: non-finite floats become null (recursively through dicts and lists)."""
    if isinstance(x, float):
        return x if math.isfinite(x) else None
    if isinstance(x, dict):
        return {k: finite_or_null(v) for k, v in x.items()}
    if isinstance(x, (list, tuple)):
        return [finite_or_null(v) for v in x]
    return x


def write_text_atomic(path, text: str) -> None:
    """Write ``text`` (UTF-8) so a reader never sees half a file: :func:`write_bytes_atomic`."""
    write_bytes_atomic(path, text.encode("utf-8"))


def write_bytes_atomic(path, data: bytes) -> None:
    """Write ``data`` so a reader never sees half a file: the temporary ``<name>.tmp`` beside it,
    flushed to disk (fsync), then renamed over ``path``.

    The temporary is removed if writing fails (an OSError, re-raised, or an interrupt); nothing
    is made but the file, and an old file of that name stays whole. The one atomic writer:
    metrics.json, state.sha256, the report, export's files, the segmentation plot and the command
    line's outputs (``cli._common.write_text_atomic``) all go through it.
    """
    path = Path(path)
    tmp = path.with_name(path.name + ".tmp")
    try:
        with open(tmp, "wb") as f:
            f.write(data)
            f.flush()
            os.fsync(f.fileno())
        os.replace(tmp, path)
    except BaseException:
        tmp.unlink(missing_ok=True)
        raise


def write_json_atomic(path, obj) -> None:
    """Write JSON atomically (:func:`write_text_atomic`); non-finite floats become null."""
    write_text_atomic(path, json.dumps(finite_or_null(obj), allow_nan=False) + "\n")


class RunDir:
    """Paths and files of one run directory (nothing is created until asked)."""

    def __init__(self, path):
        self.path = Path(path)

    config_path = property(lambda self: self.path / CONFIG_FILE)
    metrics_path = property(lambda self: self.path / METRICS_FILE)
    demonstration_path = property(lambda self: self.path / DEMONSTRATION_FILE)
    checkpoint_dir = property(lambda self: self.path / CHECKPOINT_DIR)

    def is_run(self) -> bool:
        return self.config_path.exists()

    def read_config(self) -> config_lib.TrainConfig:
        """The run's config. A config.yaml without ``engine`` or ``learning.servo_limits`` was
        written before those keys existed: that run played its trials in MJX without the
        servo-limit projection, and is read so (resuming it computes what it computed)."""
        if not self.is_run():
            raise RunDirError(self.path, f"not a training run directory (no {CONFIG_FILE})")
        cfg = config_lib.load(self.config_path)
        text = self.config_path.read_text()
        if "\nengine:" not in "\n" + text:
            cfg = dataclasses.replace(cfg, engine="mjx")
        if "servo_limits:" not in text:
            cfg = dataclasses.replace(cfg, learning=dataclasses.replace(cfg.learning, servo_limits=False))
        return cfg

    def write_config(self, cfg: config_lib.TrainConfig) -> None:
        self.path.mkdir(parents=True, exist_ok=True)
        self.config_path.write_text(config_lib.dump(cfg))

    def load_demonstration(self):
        """The folded demonstration (demonstration.npz); RunDirError if missing, truncated or corrupt."""
        from mjx_imitation import demonstration

        path = self.demonstration_path
        try:
            return demonstration.WalkDemonstration.load(path)
        except FileNotFoundError:
            raise RunDirError(path, "no such file") from None
        except (OSError, EOFError, ValueError, KeyError, zipfile.BadZipFile) as err:
            raise RunDirError(path, f"truncated or corrupt ({type(err).__name__}: {_first_line(err)})") from None

    def lock(self) -> "RunLock":
        """An exclusive lock on DIR/.lock for one launch (a context manager; DIR must exist)."""
        return RunLock(self.path / LOCK_FILE)

    def checkpointer(self) -> "Checkpointer":
        return Checkpointer(self.checkpoint_dir)

    def read_metrics(self) -> dict:
        return read_metrics(self.metrics_path)

    def write_metrics(self, doc: dict) -> None:
        write_json_atomic(self.metrics_path, doc)

    def read_evaluation(self) -> dict:
        """DIR/evaluation.json ({} when there is none); RunDirError when it is not a JSON object."""
        path = self.path / EVALUATION_FILE
        if not path.exists():
            return {}
        try:
            doc = json.loads(path.read_text(encoding="utf-8"))
        except (OSError, UnicodeDecodeError, ValueError) as err:
            raise RunDirError(f"{path}: not readable as JSON ({err})") from None
        if not isinstance(doc, dict):
            raise RunDirError(f"{path}: expected a JSON object, got {type(doc).__name__}")
        return doc

    def write_evaluation(self, doc: dict) -> None:
        write_json_atomic(self.path / EVALUATION_FILE, doc)


class RunLock:
    """``fcntl.flock`` on DIR/.lock, held from :meth:`acquire` to :meth:`release` (or as a context
    manager). The file holds the holder's pid; the lock ends with the process however it ends."""

    def __init__(self, path):
        self.path = Path(path)
        self._fd = None

    def acquire(self) -> "RunLock":
        import fcntl

        fd = os.open(self.path, os.O_RDWR | os.O_CREAT, 0o644)
        try:
            fcntl.flock(fd, fcntl.LOCK_EX | fcntl.LOCK_NB)
        except BlockingIOError:
            holder = os.read(fd, 32).decode("ascii", "replace").strip() or "unknown"
            os.close(fd)
            raise RunDirLockedError(self.path.parent, f"in use by another launch (pid {holder}, holding "
                                    f"{LOCK_FILE}); wait for it to end or choose another --out") from None
        os.ftruncate(fd, 0)
        os.write(fd, f"{os.getpid()}\n".encode())
        self._fd = fd
        return self

    def release(self) -> None:
        if self._fd is not None:
            import fcntl

            fcntl.flock(self._fd, fcntl.LOCK_UN)
            os.close(self._fd)
            self._fd = None

    def __enter__(self):
        return self.acquire()

    def __exit__(self, *exc):
        self.release()


@contextlib.contextmanager
def _signals_held(signums=(signal.SIGINT, signal.SIGTERM)):
    """Hold SIGINT and SIGTERM for the block (in the main thread, where Python runs handlers),
    then deliver each one that came to the handler that was in place before."""
    if threading.current_thread() is not threading.main_thread():
        yield
        return
    pending = []
    held = {}
    for s in signums:
        if signal.getsignal(s) is not None:  # None: a handler Python cannot put back
            held[s] = signal.signal(s, lambda signum, frame: pending.append(signum))
    try:
        yield
    finally:
        for s, handler in held.items():
            signal.signal(s, handler)
        for s in dict.fromkeys(pending):
            signal.raise_signal(s)


def _drop_closed_loop_callbacks() -> None:
    """After orbax fails a restore, the tensorstore reads still in flight call back into orbax's
    closed asyncio loop, and each prints a RuntimeError('Event loop is closed') traceback through
    sys.unraisablehook, after the one-line warning. They are harmless: from the first corrupt
    checkpoint on, those (and only those) are dropped."""
    previous = sys.unraisablehook
    if getattr(previous, "drops_closed_loop", False):
        return

    def hook(unraisable):
        exc = unraisable.exc_value
        if not (isinstance(exc, RuntimeError) and str(exc) == "Event loop is closed"):
            previous(unraisable)

    hook.drops_closed_loop = True
    sys.unraisablehook = hook


def _first_line(err, limit: int = 160) -> str:
    """An exception's message cut to one short line (tensorstore appends its whole spec)."""
    text = (str(err).strip().splitlines() or [type(err).__name__])[0]
    text = re.split(r" \[tensorstore_spec", text)[0]
    text = re.sub(r'Error opening "\w+" driver: ', "", text)
    text = re.sub(r' in OCDBT database at local file "[^"]*"', "", text)
    return text if len(text) <= limit else text[:limit - 3] + "..."


def state_digest(tree) -> str:
    """SHA-256 (hex) of a state tree: every leaf's key path, dtype, shape and bytes, keys sorted."""
    h = hashlib.sha256()

    def walk(node, key):
        if isinstance(node, dict):
            for k in sorted(node):
                walk(node[k], f"{key}/{k}")
            return
        a = np.ascontiguousarray(np.asarray(node))
        h.update(f"{key}:{a.dtype.str}:{a.shape};".encode())
        h.update(a.tobytes())

    walk(tree, "")
    return h.hexdigest()


class Checkpointer:
    """orbax CheckpointManager over the learning state (:func:`empty_state`), two kept.

    Each saved step also gets ``state.sha256`` (:func:`state_digest`), so a restore detects bytes
    that changed without orbax noticing; steps without it (older runs) are checked by orbax alone.
    """

    # What orbax/tensorstore raise for a checkpoint with missing, zeroed or flipped files
    # (NOT_FOUND, DATA_LOSS, OUT_OF_RANGE, FAILED_PRECONDITION are ValueErrors; bad JSON too).
    CORRUPT = (ValueError, OSError, KeyError, TypeError, EOFError)

    def __init__(self, directory: Path):
        import orbax.checkpoint as ocp

        from mjx_imitation import devices

        self._ocp = ocp
        self.directory = Path(directory).resolve()
        self._options = ocp.CheckpointManagerOptions(**{
            "max_to_keep": 2, "create": True, "enable_async_checkpointing": False,
            **devices.checkpoint_options(directory)})
        self.manager = ocp.CheckpointManager(self.directory, options=self._options)

    def latest(self):
        return self.manager.latest_step()

    def all_steps(self) -> list[int]:
        return sorted(self.manager.all_steps())

    def save(self, step: int, tree) -> None:
        """Write checkpoint ``step`` and its state.sha256; Ctrl-C or SIGTERM arriving meanwhile is
        held until both are written (an interrupted orbax save leaves a half-made step)."""
        with _signals_held():
            self.manager.save(step, args=self._ocp.args.StandardSave(tree))
            self.manager.wait_until_finished()
            step_dir = self.directory / str(step)
            if step_dir.is_dir():  # orbax's finished step (absent only for another step-name format)
                write_text_atomic(step_dir / DIGEST_FILE, state_digest(as_numpy(tree)) + "\n")

    def restore(self, step: int, like):
        return self.manager.restore(step, args=self._ocp.args.StandardRestore(like))

    def restore_intact(self, step: int, like) -> dict:
        """The state of checkpoint ``step`` as numpy arrays, checked: CorruptCheckpointError when
        orbax cannot read it, its digest differs from state.sha256 or its ``step`` entry is wrong."""
        where = self.directory / str(step)
        try:
            tree = as_numpy(self.restore(step, like))
        except self.CORRUPT as err:
            _drop_closed_loop_callbacks()
            # A failed restore can leave the manager's item handlers set up for the broken step
            # (a missing item makes it expect several): a fresh manager reads the next one.
            self.manager.close()
            self.manager = self._ocp.CheckpointManager(self.directory, options=self._options)
            raise CorruptCheckpointError(where, step, f"cannot be restored ({type(err).__name__}: "
                                                      f"{_first_line(err)})") from None
        digest = where / DIGEST_FILE
        if digest.is_file():
            try:
                want = digest.read_text().strip()
            except (OSError, UnicodeDecodeError) as err:
                raise CorruptCheckpointError(where, step, f"{DIGEST_FILE} cannot be read ({err})") from None
            if state_digest(tree) != want:
                raise CorruptCheckpointError(where, step, f"its state differs from its {DIGEST_FILE} "
                                                          "(changed bytes)")
        if "step" in tree and int(np.asarray(tree["step"])) != int(step):
            raise CorruptCheckpointError(where, step, f"holds step {int(np.asarray(tree['step']))}, "
                                                      f"not {step}")
        return tree

    def set_aside(self, step: int) -> Path:
        """Move checkpoint ``step`` (a corrupt one) out of orbax's way, to DIR/corrupt_checkpoints/,
        so a resumed run can write that step again; nothing is deleted. Returns where it went."""
        src = self.directory / str(step)
        dest_dir = self.directory.parent / "corrupt_checkpoints"
        dest_dir.mkdir(exist_ok=True)
        dest, n = dest_dir / str(step), 1
        while dest.exists():
            n += 1
            dest = dest_dir / f"{step}.{n}"
        os.replace(src, dest)
        self.manager.reload()
        return dest

    def restore_latest_intact(self, like, warn: bool = True) -> tuple[int | None, dict | None, list]:
        """The newest checkpoint that restores intact: (step, state, skipped), skipped = the newer
        CorruptCheckpointErrors (each also an InputWarning unless ``warn`` is False); (None, None,
        []) without any checkpoint. RunDirError when every checkpoint is corrupt."""
        skipped = []
        for step in reversed(self.all_steps()):
            try:
                tree = self.restore_intact(step, like)
            except CorruptCheckpointError as err:
                skipped.append(err)
                continue
            if warn:
                for err in skipped:
                    warnings.warn(InputWarning(f"{err.path}: corrupt checkpoint skipped for checkpoint "
                                               f"{step}: {err.reason}"), stacklevel=2)
            return step, tree, skipped
        if skipped:
            raise RunDirError(self.directory, "no intact checkpoint: " + "; ".join(
                f"{e.step}: {e.reason}" for e in skipped))
        return None, None, []

    def close(self):
        self.manager.close()

    def __enter__(self):
        return self

    def __exit__(self, *exc):
        self.close()


# ----------------------------------------------------------------------------------------------
# metrics.json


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


# ----------------------------------------------------------------------------------------------
# a run restored in one call


@dataclasses.dataclass(frozen=True, eq=False)
class RestoredRun:
    """A run directory restored: setup, the state of one checkpoint and its step."""

    setup: Setup
    state: dict
    step: int

    @property
    def cfg(self):
        return self.setup.cfg

    @property
    def learning_update(self) -> int:
        """The learning update of the restored checkpoint (negative inside the baseline's fit)."""
        return self.setup.learning_update(self.step)


def as_numpy(tree):
    """A restored state tree with every leaf a numpy array (nested dicts as they are)."""
    if isinstance(tree, dict):
        return {k: as_numpy(v) for k, v in tree.items()}
    return np.asarray(tree)


def restore(path, step: int | None = None) -> RestoredRun:
    """Restore a run directory's checkpoint with its config, in one call.

    step None: the newest intact checkpoint (a corrupt newer one is skipped with an InputWarning
    naming it); a given step that is corrupt is a :class:`CorruptCheckpointError`, one that is not
    there a :class:`RunDirError` naming ``DIR/checkpoints/<step>`` and the steps there are. No
    checkpoint at all (step None) is a RunDirError "no checkpoint yet". A read makes nothing (no
    ``DIR/checkpoints`` where there was none).
    """
    rd = RunDir(path)
    setup = Setup.of(rd.read_config())
    # orbax's manager makes its directory: it is opened only where there is one.
    there = rd.checkpoint_dir.is_dir()
    with rd.checkpointer() if there else contextlib.nullcontext() as ckpt:
        available = ckpt.all_steps() if there else []
        if step is not None:
            chosen = int(step)
            if chosen not in available:
                raise RunDirError(rd.checkpoint_dir / str(chosen), "no such checkpoint (the run's "
                                  f"checkpoints: {', '.join(map(str, available)) or 'none'})")
            tree = ckpt.restore_intact(chosen, empty_state(setup))
        elif not available:
            raise RunDirError(rd.path, "no checkpoint yet")
        else:
            chosen, tree, _ = ckpt.restore_latest_intact(empty_state(setup))
    return RestoredRun(setup, tree, chosen)
