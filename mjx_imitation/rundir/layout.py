"""The setup of a run (its model, walk, parameter layout, runs and trial spec, built once from a
config) and :class:`RunDir`, the run directory's files by name."""

from __future__ import annotations

import dataclasses
import json
import math
import zipfile
from pathlib import Path

import numpy as np

from mjx_imitation import config as config_lib
from mjx_imitation.rundir.checkpoints import Checkpointer, _first_line
from mjx_imitation.rundir.files import (CHECKPOINT_DIR, CONFIG_FILE, DEMONSTRATION_FILE, EVALUATION_FILE, LOCK_FILE,
                                        METRICS_FILE, RunDirError, RunLock, write_json_atomic)
from mjx_imitation.rundir.metrics import read_metrics


def _check_inside_servo_limits(motion, layout, model) -> None:
    """Learning starts from the motion's own curve and projects every step from there, so that
    curve must keep the servo's limits itself (ConfigError naming the first joint that does not)."""
    from mjx_imitation import robot
    from mjx_imitation.errors import ConfigError
    from mjx_imitation.learning import servo_limits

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
        from mjx_imitation import playback, robot, rollout
        from mjx_imitation.errors import ConfigError
        from mjx_imitation.learning import sweep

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
