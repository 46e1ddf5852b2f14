"""The repertoire and playing one motion: what ``mjx-imitation play`` does.

The repertoire is the set of via-point files in ``mjx_imitation/assets/motions/`` (package data): the
motions of the demonstrator's registry (``demonstrator.MOTIONS``: stand, walk, bow, wave_right,
wave_left) first, in its order, then the waves' second style (wave_left_sweep, wave_right_sweep),
and the via-point file of any registered motion that brings its own (``Motion.viapoints``). A
motion is named by its file stem or given as a path to any via-point file.
"""

from __future__ import annotations

import math
import time
from pathlib import Path
from typing import Callable

import jax
import numpy as np
from mjx_imitation._mjx import mjx

from mjx_imitation import engine_mujoco, robot, rollout, viapoint_files, viapoints
from mjx_imitation.errors import InputFileError

_SUFFIXES = (".yaml", ".yml", ".json")


def motion_path(motion: str | Path) -> Path:
    """A repertoire name (``walk``) or a via-point file path -> the file's path."""
    p = Path(motion)
    if p.suffix in _SUFFIXES or p.exists():
        if not p.exists():
            raise InputFileError(p, "no such via-point file")
        return p
    registered = _registered_files().get(str(motion))
    if registered is not None:
        return registered
    for suffix in _SUFFIXES:
        candidate = robot.MOTIONS_DIR / f"{motion}{suffix}"
        if candidate.exists():
            return candidate
    known = ", ".join(repertoire_names())
    raise InputFileError(p, f"not a via-point file and not a repertoire motion (known: {known})")


def motion_names() -> tuple[str, ...]:
    """The motions of the demonstrator's registry (the paper's: stand, walk, bow, wave_right,
    wave_left, and any registered since), in its order: what the CLI help lists."""
    from mjx_imitation.demonstrator.motions import motion_names as registered

    return registered()


def _registered_files() -> dict[str, Path]:
    """{name: via-point file} of the registered motions that bring their own file."""
    from mjx_imitation.demonstrator.motions import MOTIONS

    return {m.name: Path(m.viapoints) for m in MOTIONS if m.viapoints is not None}


def repertoire_names() -> list[str]:
    """Names of the repertoire's modules: the via-point files in assets/motions and those of the
    registered motions, the registry's motions first, in its order, then the others sorted."""
    names = {p.stem for s in _SUFFIXES for p in robot.MOTIONS_DIR.glob(f"*{s}")} | set(_registered_files())
    ordered = [n for n in motion_names() if n in names]
    return ordered + sorted(n for n in names if n not in ordered)


def listed_joints(motion: str | Path) -> list[str]:
    """The joints a motion's via-point file lists (its ``joints`` key, in file order): the
    joints the file sets, as opposed to those left at the default pose."""
    import yaml

    data = yaml.safe_load(motion_path(motion).read_text())
    return list(data.get("joints", []))


def load_motion(motion: str | Path, model=None) -> viapoints.ViaPointSet:
    """Load and validate a motion against the robot's joints and ranges (angles in radians)."""
    model = model if model is not None else robot.load_model()
    return viapoint_files.load(
        motion_path(motion), robot.JOINT_NAMES, robot.joint_ranges_deg(model), default_deg=None
    )


def default_seconds(viaset: viapoints.ViaPointSet, steps: int | None = None) -> float:
    """How long a motion plays when the user gives no --seconds.

    A walk (steps_per_cycle set) plays ``steps`` walking steps (10 by default); another cycle plays
    five periods; a non-periodic motion plays to its last via-point and holds it for 2 s.
    """
    if viaset.loop:
        period = float(viaset.period) - float(viaset.times[0])
        if viaset.steps_per_cycle:
            return (steps or 10) * period / viaset.steps_per_cycle
        return 5 * period
    return float(viaset.times[-1]) + 2.0


def file_trial_seconds(motion: str | Path) -> float | None:
    """The trial length (s) an exported via-point file records (``metadata.trial.seconds``: the
    trial its run learned on), or None for a file without one and for repertoire motions."""
    import yaml

    path = motion_path(motion)
    if path.parent == robot.MOTIONS_DIR:
        return None
    data = yaml.safe_load(path.read_text())
    trial = (data.get("metadata") or {}).get("trial") if isinstance(data, dict) else None
    seconds = trial.get("seconds") if isinstance(trial, dict) else None
    if isinstance(seconds, bool) or not isinstance(seconds, (int, float)) or not (0 < seconds < 1e6):
        return None
    return float(seconds)


def steps_taken(viaset: viapoints.ViaPointSet, seconds: float) -> int | None:
    """Walking steps completed in ``seconds`` of a walk; None for motions that are not walks."""
    if not (viaset.loop and viaset.steps_per_cycle):
        return None
    step_s = (float(viaset.period) - float(viaset.times[0])) / viaset.steps_per_cycle
    return int(math.floor(seconds / step_s + 1e-9))


class Programs:
    """The robot models and jitted MJX rollouts that :func:`play` uses, kept for the life of this
    object.

    Plays that share a Programs (a script or a test playing several files) reuse the model of a
    physics config and the compiled rollout of a (physics, rollout shape) instead of tracing and
    compiling it again; :func:`play` without one makes them for that call only.
    """

    def __init__(self):
        self._models: dict = {}
        self._mjx: dict = {}
        self._rollouts: dict = {}
        self._ran: set = set()  # (physics, spec, via-point shapes) whose rollout has compiled

    def model(self, physics: robot.PhysicsConfig):
        """The robot compiled with ``physics`` (an MjModel shared by this object: do not modify)."""
        if physics not in self._models:
            self._models[physics] = robot.load_model(physics)
        return self._models[physics]

    def jitted_rollout(self, physics: robot.PhysicsConfig, spec: rollout.RolloutSpec):
        """The jitted single rollout (via-point set -> Trajectory) for a physics config and a
        static rollout shape."""
        key = (physics, spec)
        if key not in self._rollouts:
            if physics not in self._mjx:
                model = self.model(physics)
                self._mjx[physics] = (mjx.put_model(model), rollout.RobotStatics.of(model))
            mx, statics = self._mjx[physics]
            self._rollouts[key] = jax.jit(lambda v: rollout.rollout(mx, statics, v, spec))
        return self._rollouts[key]

    def run_rollout(self, physics: robot.PhysicsConfig, spec: rollout.RolloutSpec, viaset,
                    progress: Callable[[str], None] | None = None):
        """The MJX rollout of ``viaset`` (:meth:`jitted_rollout`). When it compiles (the first run
        of this physics, rollout shape and via-point shapes), ``progress`` (if given) hears one
        line before and one after the compilation, with its time."""
        fn = self.jitted_rollout(physics, spec)
        shapes = tuple((np.shape(a), np.asarray(a).dtype.str) for a in jax.tree_util.tree_leaves(viaset))
        key = (physics, spec, jax.tree_util.tree_structure(viaset), shapes)
        if key not in self._ran and progress is not None:
            progress("compiling the MJX rollout (about a minute on CPU) ...")
            t0 = time.perf_counter()
            fn = fn.lower(viaset).compile()  # run what was compiled and timed: no second compile
            progress(f"compiled in {time.perf_counter() - t0:.1f} s")
        traj = fn(viaset)
        self._ran.add(key)
        return traj


def play(
    motion: str | Path,
    *,
    steps: int | None = None,
    seconds: float | None = None,
    engine: str = "mjx",
    physics: robot.PhysicsConfig | None = None,
    programs: Programs | None = None,
    progress: Callable[[str], None] | None = None,
) -> dict:
    """Play a motion once and summarise it (the ``play`` command's JSON).

    ``programs``: the models and compiled rollouts to reuse (:class:`Programs`), for a caller that
    plays several times; None makes them for this call.
    ``progress``: told, in one line each, when the MJX rollout starts compiling and how long it
    took (None: nothing is said; the mujoco engine compiles nothing).

    Returns a dict with ``motion, engine, sim_seconds, distance_m, heading_deg, fell, steps``
    (steps: walking steps taken before the end or the fall, None for motions that are not walks),
    plus ``fall_time_s`` (None if it did not fall), ``max_heading_drift_deg`` and ``lateral_m``.
    """
    physics = physics or robot.PhysicsConfig()
    programs = programs if programs is not None else Programs()
    model = programs.model(physics)
    viaset = load_motion(motion, model)
    if seconds is None and steps is None:
        seconds = file_trial_seconds(motion)  # an exported walk plays the trial it learned on
    sim_seconds = seconds if seconds is not None else default_seconds(viaset, steps)
    spec = rollout.RolloutSpec.from_seconds(sim_seconds, physics)
    if engine == "mjx":
        traj = jax.device_get(programs.run_rollout(physics, spec, viaset, progress))
        traj = {k: np.asarray(v) for k, v in traj._asdict().items()}
    elif engine == "mujoco":
        traj = engine_mujoco.play_mujoco(model, viaset, spec)
    else:
        raise ValueError(f"engine must be 'mjx' or 'mujoco', got {engine!r}")
    return summarize(viaset, traj, spec, engine)


def fall_end(fell) -> tuple[bool, int]:
    """Whether a trajectory fell, and the step its distance is read at.

    fell: [T] bool (rollout.Trajectory.fell). The step is the first fallen one, else the last
    (T - 1): the distance at the fall, since sliding after a fall does not count.
    """
    fell_steps = np.flatnonzero(fell)
    if fell_steps.size:
        return True, int(fell_steps[0])
    return False, len(fell) - 1


def summarize(viaset, traj: dict, spec: rollout.RolloutSpec, engine: str) -> dict:
    """The play JSON from a trajectory (dict of numpy arrays as in rollout.Trajectory)."""
    fell, end = fall_end(traj["fell"])
    fall_time = (end + 1) * spec.control_dt if fell else None
    heading0 = 0.0  # the robot is set down facing +x
    heading = np.degrees(np.unwrap(traj["heading"][: end + 1]) - heading0)
    walked_seconds = (end + 1) * spec.control_dt
    return {
        "motion": viaset.name,
        "engine": engine,
        "sim_seconds": round(spec.seconds, 6),
        "distance_m": float(traj["distance"][end]),
        "heading_deg": float(heading[-1]),
        "max_heading_drift_deg": float(np.max(np.abs(heading))),
        "lateral_m": float(traj["base_pos"][end, 1] - traj["base_pos"][0, 1]),
        "fell": fell,
        "fall_time_s": fall_time,
        "steps": steps_taken(viaset, walked_seconds),
    }
