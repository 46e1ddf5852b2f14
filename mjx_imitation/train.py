"""Config-driven training launches: the run loop (brax-style ``train(..., progress_fn)``).

``train(config, out_dir)`` resolves and validates the config, prepares the demonstration (its
walking cycle, tau_m and alpha_m), builds the batched update of :mod:`mjx_imitation.learning.sweep`
once, and steps it: first the conventional baseline's fit (its runs only), then the learning phase
for every run, then one more trial of the final via-points (``final`` in metrics.json), so what is
checkpointed, exported and reported is what was measured. One jitted call per update, a
``progress_fn`` callback and a ``log`` line after each (with the ETA; before the first update of a
phase, a line saying what compiles, and after it how long that took), an orbax checkpoint every
``checkpoint_every`` updates (orbax writes into a temporary directory and renames it when complete,
so a run killed at any moment leaves only restorable checkpoints), and metrics.json rewritten with
every checkpoint.
The run directory's files and their schema belong to :mod:`mjx_imitation.rundir`.

Determinism: the PRNG key of every update is a pure function of (seed, run, phase, update index)
(sweep.run_keys) and the state is checkpointed whole, so a run killed and resumed ends with the
same result as one that was never interrupted.
"""

from __future__ import annotations

import contextlib
import os
import shutil
import time
from pathlib import Path
from typing import Callable

import jax
import jax.numpy as jnp
import numpy as np

from mjx_imitation import config as config_lib
from mjx_imitation import demonstration as demo_lib
from mjx_imitation import devices, engine_mujoco, engines, resources, robustness, rollout, rundir
from mjx_imitation._mjx import mjx
from mjx_imitation.errors import ConfigError, OutputError
from mjx_imitation.learning import servo_limits, sweep, sweep_mujoco
from mjx_imitation.progress import compiled_line, update_line


class Programs:
    """Compiled update programs, kept for the life of this object.

    A launch compiles its update (and the baseline's fit) once; launches that share a Programs
    (a notebook, the tests, a resume in the same process) reuse the compiled code instead of
    recompiling. The key is everything that defines the program; the devices do not (one program
    serves every device set, compiled once per device it runs on: devices.ChunkProgram).
    """

    def __init__(self):
        self._programs: dict = {}

    def __len__(self) -> int:
        return len(self._programs)

    def close(self) -> None:
        """Stop the MuJoCo C engines' threads (the MJX programs need no closing)."""
        for program in self._programs.values():
            if isinstance(program, sweep_mujoco.MujocoUpdate):
                program.close()
        self._programs.clear()

    def update(self, setup: rundir.Setup, target, num_policies: int, eta_deg: float | None = None,
               placement=None):
        cfg = setup.cfg
        target_np = np.asarray(target)
        key = (cfg.engine, cfg.engine_threads, cfg.engine_memory_gb, cfg.physics, cfg.motion, setup.spec,
               cfg.learning, cfg.evaluation, cfg.chunks, setup.layout.names, num_policies, eta_deg,
               target_np.shape, target_np.tobytes())
        if key not in self._programs and cfg.engine == "mujoco":
            self._programs[key] = sweep_mujoco.MujocoUpdate(
                setup.model, setup.layout, setup.spec, target, cfg, num_policies, eta_deg=eta_deg,
                threads=cfg.engine_threads, memory_bytes=_memory_bytes(cfg))
        if key not in self._programs:
            mx = mjx.put_model(setup.model, device=devices.model_device())  # None: one process
            statics = rollout.RobotStatics.of(setup.model)
            self._programs[key] = sweep.make_update(mx, statics, setup.layout, setup.spec, target, cfg,
                                                    num_policies, eta_deg=eta_deg,
                                                    limits=servo_limits.limits_of(setup.model))
        return self._programs[key].on(placement)


def _memory_bytes(cfg: config_lib.TrainConfig) -> int:
    return int(cfg.engine_memory_gb * 1024**3)


def _check_demo(cfg: config_lib.TrainConfig) -> None:
    if cfg.demo.path != "demonstrator" and not Path(cfg.demo.path).exists():
        raise ConfigError(f"demo.path: no such recording: {cfg.demo.path}")


def _new_entries(path: Path) -> list[str]:
    """What DIR holds besides a lock file (a left-over lock does not make a directory a run's)."""
    return sorted(n for n in os.listdir(path) if n != rundir.LOCK_FILE)


@contextlib.contextmanager
def _launch_dir(cfg, run_dir: rundir.RunDir, resume: bool):
    """The run directory of a launch, locked for its duration; yields whether it resumes.

    Only a run directory, an empty directory or a new path is used: anything else is refused
    untouched. A launch that fails (or is interrupted) before its first checkpoint leaves the
    directory as it found it: what it made there (config.yaml, the demonstration, the lock file;
    the directory itself when it made it) is removed again.
    """
    out = run_dir.path
    if out.exists() and not out.is_dir():
        raise OutputError(f"{out}: exists and is not a directory (--out names a run directory)")
    entries = _new_entries(out) if out.is_dir() and not run_dir.is_run() else []
    if entries:
        shown = ", ".join(entries[:4]) + (", ..." if len(entries) > 4 else "")
        raise ConfigError(f"{out}: not empty and not a training run (no {rundir.CONFIG_FILE}; holds "
                          f"{shown}); choose a new or empty directory for --out")
    top_made = next((p for p in [out, *out.parents] if p.parent.exists()), out) if not out.exists() else None
    before = set(os.listdir(out)) if out.is_dir() else set()
    lock = run_dir.lock()
    try:
        out.mkdir(parents=True, exist_ok=True)
        lock.acquire()
    except BaseException as err:
        if top_made is not None:
            shutil.rmtree(top_made, ignore_errors=True)
        if isinstance(err, OSError):
            raise OutputError(f"{out}: cannot use as the run directory: {err.strerror or err}") from None
        raise
    fresh = not run_dir.is_run()
    try:
        yield _prepare_out_dir(cfg, run_dir, resume)
    except BaseException:
        lock.release()
        checkpointed = run_dir.checkpoint_dir.is_dir() and any(
            p.name.isdigit() for p in run_dir.checkpoint_dir.iterdir())
        if fresh and not checkpointed:
            if top_made is not None:
                shutil.rmtree(top_made, ignore_errors=True)
            else:
                for name in set(os.listdir(out)) - before:
                    made = out / name
                    if made.is_dir() and not made.is_symlink():
                        shutil.rmtree(made, ignore_errors=True)
                    else:
                        made.unlink(missing_ok=True)
        raise
    lock.release()


def _prepare_out_dir(cfg, run_dir: rundir.RunDir, resume: bool) -> bool:
    """Returns True when resuming an existing run. Raises on a config mismatch."""
    out = run_dir.path
    if run_dir.is_run():
        if not resume:
            raise ConfigError(f"{out}: already holds a run (config.yaml); pass --resume to continue it "
                              "or choose another --out")
        old = run_dir.read_config().to_dict()
        new = cfg.to_dict()
        # `devices` changes where the runs are computed, not what they compute: it may differ.
        diff = sorted(k for k in _diff_keys(old, new) if k not in _WHERE_KEYS)
        if diff:
            raise ConfigError(f"{out}: cannot resume, the config differs from the stored one at: "
                              + ", ".join(diff))
        return True
    run_dir.write_config(cfg)
    return False


# Keys that change where or in what pieces a run is computed, not what it computes: a resume may
# change them (the engine itself may not: MJX in float32 and MuJoCo C in float64 differ in the
# last bits, and a resumed run must end as the uninterrupted one would).
_WHERE_KEYS = ("devices", "engine_threads", "engine_memory_gb")


def _diff_keys(a, b, prefix=""):
    if isinstance(a, dict) and isinstance(b, dict):
        for k in sorted(set(a) | set(b)):
            yield from _diff_keys(a.get(k), b.get(k), f"{prefix}.{k}" if prefix else k)
    elif a != b:
        yield prefix


def prepare_demonstration(cfg, out: Path, walk, progress: Callable[[str], None]) -> demo_lib.WalkDemonstration:
    """The folded demonstrated walking cycle, made once per run directory and reused on resume."""
    cached = rundir.RunDir(out).demonstration_path
    if cached.exists():
        try:
            return rundir.RunDir(out).load_demonstration()
        except rundir.RunDirError as err:  # e.g. truncated by a full disk: rebuilt from the recording
            progress(f"warning: {err}; rebuilding it from the recording")
    from mjx_imitation import mocap

    if cfg.demo.path == "demonstrator":
        path = demo_lib.procedural_recording(Path(out) / "demonstration.csv", seed=cfg.seed)
        progress(f"demonstration: the procedural demonstrator walking at normal speed -> {path}")
    else:
        path = Path(cfg.demo.path)
    recording = mocap.read(path, cfg.demo.format)
    demo = demo_lib.from_recording(recording, walk, cfg.physics)
    demo.save(cached)
    progress(f"demonstration: walking {demo.start_s:.2f}-{demo.end_s:.2f} s, tau_m = {demo.period_s:.3f} s, "
             f"alpha_m = {demo.phase_frac:.3f} of the robot cycle")
    return demo


def _no_log(msg: str) -> None:
    """train's default ``log``: nothing (the command line prints the lines: cli/train.py)."""


def _plural(n: int, word: str) -> str:
    return f"{n} {word}" if n == 1 else f"{n} {word}s"


class _Loop:
    """The state of one launch while it runs: the setup, the programs and the committed state."""

    def __init__(self, setup: rundir.Setup, run_dir: rundir.RunDir, demo, update, fit_update, placement):
        self.setup, self.run_dir, self.demo = setup, run_dir, demo
        self.update, self.fit_update = update, fit_update
        runs, cfg = setup.runs, setup.cfg
        self.base_rows = np.flatnonzero(runs.baseline)
        self.fit_runs = runs.subset(self.base_rows)
        self.learn_params = runs.learning_params(cfg)
        self.fit_params = self.fit_runs.fit_params(cfg)
        self.history = setup.history_updates()
        self.timing = {"first_update_s": {}, "update_s": [], "devices": devices.describe(placement),
                       "engine_threads": getattr(getattr(update, "engine", None), "threads", None)}
        # This launch's update times after the first of each phase (which includes its compilation):
        # what the ETAs are made of.
        self.later_s: dict[str, list[float]] = {"fit": [], "learn": []}
        self._compiles: dict[str, int] = {}  # compilations of a phase's program before its first update
        self.robustness: dict | None = None  # metrics.json's robustness, once the final walks are replayed
        # this launch's start; the timing of the launches before a resume (None: not a resume)
        self.started, self.earlier = time.perf_counter(), None
        self.metrics_step: int | None = None  # the step of the metrics.json this launch last wrote

    def _phase_of(self, step: int) -> str:
        return "fit" if step < self.setup.fit_updates else "learn"

    def _program(self, name: str):
        return self.fit_update if name == "fit" else self.update

    def compile_notice(self, step: int) -> str | None:
        """The line to show before update ``step`` when it will compile its phase's program (the
        first update of the phase in this launch, its program not compiled yet), else None."""
        name = self._phase_of(step)
        if name in self.timing["first_update_s"]:
            return None
        compiled = _compilations(self._program(name))
        self._compiles[name] = compiled
        if compiled:  # already compiled by an earlier launch sharing the Programs
            return None
        setup, cfg = self.setup, self.setup.cfg
        if name == "fit":
            what, runs, trials = "the baseline's fit update", self.fit_runs.count, cfg.sweep.baseline_fit_policies + 1
        else:
            what, runs, trials = "the learning update", setup.runs.count, cfg.learning.num_policies + 1
        if cfg.engine == "mujoco":
            hint = "a few seconds, "
        else:
            hint = "0.5-3 min on CPU, " if jax.default_backend() == "cpu" else ""
        return (f"compiling {what} ({_plural(runs, 'run')} x {_plural(trials, 'trial')} of "
                f"{_plural(cfg.trial.walking_steps, 'step')}; {hint}once per launch) ...")

    def step(self, tree: dict, step: int) -> tuple[dict, dict]:
        """Update ``step`` (0-based, over fit then learning), written into a copy of ``tree``.

        The copy is committed by the caller in one assignment, so an interrupt at any moment
        leaves the state at a whole number of updates (what gets saved). Returns (new tree, info).
        """
        setup, cfg = self.setup, self.setup.cfg
        F, U = setup.fit_updates, cfg.learning.num_updates
        t0 = time.perf_counter()
        new = jax.tree_util.tree_map(np.copy, tree)
        if step < F:
            phase, u, runs = sweep.FIT_PHASE, step, self.fit_runs
            keys = sweep.run_keys(cfg.seed, runs, sweep.FIT_PHASE, u)
            metrics = _apply_update(self.fit_update, new, "fit_", u, self.fit_params, keys)
            if u == F - 1:  # the fitted via-points are where the baseline's learning starts
                new["theta"][self.base_rows] = new["fit_theta"]
        else:
            phase, u, runs = sweep.LEARN_PHASE, step - F, setup.runs
            keys = sweep.run_keys(cfg.seed, runs, sweep.LEARN_PHASE, u)
            metrics = _apply_update(self.update, new, "", u, self.learn_params, keys)
        new["step"] = np.asarray(step + 1, np.int32)
        learned = step + 1 - F  # learning updates done after this one
        if learned >= 0 and learned in self.history:
            new["theta_history"][self.history.index(learned)] = new["theta"]
        if step + 1 == F + U:
            self._final_trial(new)
        dt = time.perf_counter() - t0
        name = self._phase_of(step)
        first = name not in self.timing["first_update_s"]
        if first:
            self.timing["first_update_s"][name] = dt
        else:
            self.timing["update_s"].append(dt)
            self.later_s[name].append(dt)
        info = _progress_info(phase, u, F if phase == sweep.FIT_PHASE else U, dt, metrics, runs)
        before = self._compiles.get(name)
        info["compiled"] = bool(first and before is not None
                                and _compilations(self._program(name)) > before)
        info["phase_eta_s"], info["launch_eta_s"] = self._etas(name, u + 1)
        return new, info

    def _etas(self, name: str, done: int) -> tuple[float | None, float | None]:
        """Seconds left in the phase and in the launch after ``done`` updates of phase ``name``,
        from the mean of this launch's updates after the first of each phase (which include no
        compilation); None where nothing was measured yet. The final trial counts as one more
        learning update (it runs the same program). The learning phase, not yet begun during the
        fit, is estimated from the fit's seconds per trial and its compilation time (a rough guess:
        the launch ETA of a fit line is marked '~')."""
        cfg, F, U = self.setup.cfg, self.setup.fit_updates, self.setup.cfg.learning.num_updates

        def learn_units(done_learning: int) -> int:  # learning updates left, plus the final trial
            return U - done_learning + 1 if done_learning < U else 0

        if name == "learn":
            later = self.later_s["learn"]
            if not later:
                return None, None
            left = learn_units(done) * float(np.mean(later))
            return left, left
        later = self.later_s["fit"]
        if not later:
            return None, None
        mean = float(np.mean(later))
        phase_left = (F - done) * mean
        fit_trials = self.fit_runs.count * (cfg.sweep.baseline_fit_policies + 1)
        learn_trials = self.setup.runs.count * (cfg.learning.num_policies + 1)
        learn_update = mean * learn_trials / max(fit_trials, 1)
        compile_s = 0.0 if _compilations(self.update) else max(self.timing["first_update_s"]["fit"] - mean, 0.0)
        return phase_left, phase_left + learn_units(0) * learn_update + (compile_s if U else 0.0)

    def _final_trial(self, tree: dict) -> None:
        """The final via-points' own trial: the update program once more, its step discarded (the
        same compiled program measures every update's via-points, so `final` is measured exactly
        as `per_run` is)."""
        cfg = self.setup.cfg
        keys = sweep.run_keys(cfg.seed, self.setup.runs, sweep.LEARN_PHASE, cfg.learning.num_updates)
        state = sweep.RunState(jnp.asarray(tree["theta"]), jnp.asarray(tree["cumulative_falls"]))
        _, metrics = self.update(state, self.learn_params, keys)
        for f in sweep.trial_fields():
            tree["final"][f] = np.asarray(getattr(metrics, f), np.float32)
        tree["final_done"] = np.asarray(1, np.int32)

    def write_metrics(self, tree: dict) -> dict:
        # the step whose metrics.json is on disk is recorded only once the write is done, so that
        # an interrupt inside it leaves the file to be written again (see _run's KeyboardInterrupt)
        # wall time from launch to now, compile included, summed over the launches of the run
        before = self.earlier or {}
        self.timing["wall_s"] = float(before.get("wall_s") or 0.0) + time.perf_counter() - self.started
        self.timing["resumed"] = 0 if self.earlier is None else int(before.get("resumed") or 0) + 1
        doc = rundir.build_metrics(self.setup, tree, self.demo.summary(), self.timing, self.robustness)
        self.run_dir.write_metrics(doc)
        self.metrics_step = int(tree["step"])
        return doc


def train(source=None, out_dir=None, *, overrides=(), resume: bool = False,
          progress_fn: Callable[[dict], None] | None = None, log: Callable[[str], None] = _no_log,
          programs: Programs | None = None) -> dict:
    """Run (or resume) a training launch; returns the metrics dict written to metrics.json.

    Args:
      source: a config path, dict or TrainConfig (None: defaults = the paper's settings).
      out_dir: the run directory.
      overrides: ``["learning.num_policies=10", ...]`` or ``{"learning.num_policies": 10}``.
      resume: continue the run in out_dir from its latest checkpoint.
      progress_fn: called after every update with a dict (phase, update, of, evaluated_update,
        seconds, groups -> means of the evaluated via-points' distance, falls, E_M, S_m;
        per_run: field -> [runs of the phase] of the trial fields and cumulative_falls, as
        metrics.json's per_run[field][run][evaluated_update] before rounding;
        compiled: whether this update compiled its phase's program; phase_eta_s, launch_eta_s:
        seconds left, None until an update after the phase's first has been timed; checkpoint:
        whether this update is checkpointed right after the call; theta: [runs, parameters] the
        learning runs' via-point parameters after it, numpy, read-only to the callback).
      log: where text progress goes, one line per call: the header, a compile notice before the
        first update of each phase and its time after it, one line per update (with the ETA),
        the final trial (default: nothing; ``print``: every line; ``mjx_imitation.cli.train.quiet_log``:
        only warnings).
      programs: a :class:`Programs` to share compiled updates between launches (default: new).
    The report is not written here: ``mjx-imitation train`` and ``report.write_report`` do it.
    A KeyboardInterrupt inside (Ctrl-C; ``mjx-imitation train`` raises one for SIGTERM too) saves
    the last finished update's checkpoint and metrics.json, then goes on up: ``resume=True``
    continues the run to the same result. train installs no signal handler.
    """
    if out_dir is None:
        raise ConfigError("train: an output directory is required (--out DIR)")
    from mjx_imitation import xla_cpu

    xla_cpu.avoid_lapack_deadlock()  # idempotent; CPU lowerings only (docs/cpu_deadlock.md)
    cfg, engine_why = engines.resolved_config(config_lib.load(source, overrides))
    _check_demo(cfg)
    # The devices (jax.distributed first, when the environment asks): a ConfigError before compiling.
    placement = devices.placement_for(cfg.devices)
    # Several processes: process 0 writes out_dir, the others a scratch copy (devices.py).
    run_dir = rundir.RunDir(out_dir if devices.is_primary() else devices.scratch_dir(out_dir))
    setup = rundir.Setup.of(cfg)
    # a launch that cannot fit is refused before compiling
    if cfg.engine == "mujoco":
        engine_mujoco.chunk_trials(setup.model, setup.spec, _memory_bytes(cfg))
    resources.check_launch(setup, None if cfg.engine == "mujoco" else placement)
    own = programs is None
    programs = programs if programs is not None else Programs()
    try:
        with _launch_dir(cfg, run_dir, resume) as resuming:
            log(engines.describe(cfg, engine_why))
            return _run(setup, run_dir, resuming, placement, progress_fn, log, programs)
    finally:
        if own:
            programs.close()


def _run(setup: rundir.Setup, run_dir: rundir.RunDir, resuming: bool, placement, progress_fn, log,
         programs) -> dict:
    """The launch in its prepared, locked run directory (:func:`train`)."""
    cfg = setup.cfg
    started = time.perf_counter()
    earlier = _earlier_timing(run_dir) if resuming else None
    demo = prepare_demonstration(cfg, run_dir.path, setup.walk, log)
    target = demo_lib.target_sequence(demo.cycle, demo.robot_period_s, setup.spec.num_control_steps,
                                      setup.spec.control_dt)
    target = devices.broadcast_from_primary(target)  # every process computes with process 0's
    update = programs.update(setup, target, cfg.learning.num_policies, placement=placement)
    fit_update = programs.update(setup, target, cfg.sweep.baseline_fit_policies,
                                 eta_deg=cfg.sweep.baseline_fit_eta_deg or None, placement=placement)
    loop = _Loop(setup, run_dir, demo, update, fit_update, placement)
    loop.started, loop.earlier = started, earlier

    F, U, total = setup.fit_updates, cfg.learning.num_updates, setup.total_updates
    state_tree = rundir.empty_state(setup)
    ckpt = run_dir.checkpointer()
    step = 0
    if resuming and ckpt.latest() is not None:
        found, state_tree, corrupt = ckpt.restore_latest_intact(state_tree, warn=False)
        for err in corrupt:  # moved aside, so that this run can write those steps again
            log(f"warning: {err.path}: corrupt checkpoint skipped for checkpoint {found}: {err.reason}; "
                f"moved to {ckpt.set_aside(err.step)}")
        step = int(state_tree["step"])
        log(f"resumed {run_dir.path} at checkpoint {step} of {total} (learning update {max(step - F, 0)} of {U})")
    if jax.process_count() > 1:  # every process starts from process 0's state (its checkpoint)
        state_tree = devices.broadcast_from_primary(state_tree)
        step = int(state_tree["step"])
    runs = setup.runs
    M = cfg.learning.num_policies
    log(f"training: {_plural(runs.count, 'run')} ({', '.join(runs.groups())}), M = {M}, "
        f"{_plural(setup.layout.size, 'parameter')}, {_plural(cfg.trial.walking_steps, 'step')} "
        f"({setup.spec.seconds:.1f} s) per trial, {_plural(U, 'update')} = {U * runs.count * (M + 1)} trials"
        + (f", after the baseline's fit: {_plural(F, 'update')} of {cfg.sweep.baseline_fit_policies} trials"
           if F else ""))

    try:
        while step < total:
            notice = loop.compile_notice(step)
            if notice:
                log(notice)
            new, info = loop.step(state_tree, step)
            state_tree, step = new, step + 1
            if info["compiled"]:
                log(compiled_line(info))
            log(update_line(info))
            if info["phase"] == "learn" and info["update"] == 1:
                line = _stock_fall_line(loop, state_tree)
                if line:
                    log(line)
            checkpoint = step % cfg.checkpoint_every == 0 or step == total
            if progress_fn is not None:
                # the via-points after this update, and whether they are checkpointed next
                progress_fn({**info, "checkpoint": checkpoint, "theta": state_tree["theta"]})
            if checkpoint:
                ckpt.save(step, state_tree)
                loop.write_metrics(state_tree)
        # the robustness replay and the last metrics.json too: an interrupt there says where the
        # run stands as well (its last checkpoint is saved; a resume redoes what follows it)
        if int(state_tree["final_done"]) and cfg.evaluate_robustness:
            t0 = time.perf_counter()
            loop.robustness = robustness.run_replays(setup, state_tree["theta"])
            log(f"robustness set: every run's final walk over {loop.robustness['conditions']} conditions "
                f"(MuJoCo C, {time.perf_counter() - t0:.1f} s); the stock walk falls in "
                f"{loop.robustness['stock']['fall_fraction']:.1%}")
        doc = loop.write_metrics(state_tree)
    except KeyboardInterrupt:
        step = int(state_tree["step"])  # the last committed update
        # The interrupt may land between the checkpoint's save and its metrics.json: each is
        # written when it does not yet hold this step.
        if step and ckpt.latest() != step:
            ckpt.save(step, state_tree)
        if step and loop.metrics_step != step:
            loop.write_metrics(state_tree)
        ckpt.close()
        log(f"interrupted at checkpoint {step} of {total}; saved: resume with --resume")
        raise
    ckpt.close()
    if doc["final"] is not None:
        log(_final_line(doc, runs))
    return doc


# Where a fall rate of the stock walk's perturbed trials lets falls carry information: below it a
# sweep sees too few falls to compare stability, above it most trials are falls.
INFORMATIVE_FALLS = (0.05, 0.30)


def _stock_fall_line(loop: "_Loop", tree: dict) -> str | None:
    """The line after learning update 0: how often the perturbed trials of the stock walk fell
    (every run but the baseline's starts from it), against INFORMATIVE_FALLS."""
    setup = loop.setup
    rows = np.flatnonzero(~setup.runs.baseline)
    if not rows.size:
        return None
    M = setup.cfg.learning.num_policies
    falls = int(np.sum(tree["metrics"]["trials_falls"][0][rows]))
    n = M * rows.size
    rate = falls / n
    lo, hi = INFORMATIVE_FALLS
    verdict = ("inside" if lo <= rate <= hi else "outside") + f" the {lo:.0%}-{hi:.0%} where falls carry information"
    return (f"stock walk under epsilon = {setup.cfg.learning.epsilon_deg:g} deg: {falls} of {n} perturbed trials "
            f"fell at update 0 ({rate:.1%}; {verdict})")


def _earlier_timing(run_dir: rundir.RunDir) -> dict:
    """metrics.json's timing of the launches before a resume ({} when there is none to read; a
    run written before wall_s was recorded counts its wall time from this launch on)."""
    try:
        return dict(rundir.read_metrics(run_dir.path).get("timing") or {})
    except rundir.RunDirError:
        return {}


def _apply_update(update_fn, tree: dict, prefix: str, u: int, params: sweep.RunParams, keys):
    """One update of a phase's runs, written into ``tree`` (state keys ``theta``/
    ``cumulative_falls``/``metrics``, or ``fit_theta``/``fit_falls``/``fit_metrics`` for the
    baseline's fit: ``prefix`` ""/"fit_"). Returns the update's metrics."""
    falls_key = f"{prefix}falls" if prefix else "cumulative_falls"
    st = sweep.RunState(jnp.asarray(tree[f"{prefix}theta"]), jnp.asarray(tree[falls_key]))
    st, metrics = update_fn(st, params, keys)
    tree[f"{prefix}theta"] = np.asarray(st.theta)
    tree[falls_key] = np.asarray(st.cumulative_falls)
    for f in sweep.metric_fields():
        tree[f"{prefix}metrics"][f][u] = np.asarray(getattr(metrics, f), np.float32)
    return metrics


def _group_means(values: dict, runs: sweep.Runs) -> dict:
    labels = np.asarray(runs.labels)
    out = {}
    for g in runs.groups():
        sel = labels == g
        out[g] = {k: float(np.mean(np.asarray(v, np.float64)[sel])) for k, v in values.items()}
    return out


def _progress_info(phase, u, of, seconds, metrics, runs: sweep.Runs) -> dict:
    m = {
        "distance_m": metrics.distance, "similarity": metrics.similarity, "e_m": metrics.e_m,
        "fell": metrics.fell, "cumulative_falls": metrics.cumulative_falls,
    }
    per_run = {f: np.asarray(getattr(metrics, f)) for f in (*sweep.trial_fields(), "cumulative_falls")}
    return {"phase": "fit" if phase == sweep.FIT_PHASE else "learn", "update": u + 1, "of": of,
            "evaluated_update": u, "seconds": seconds, "groups": _group_means(m, runs),
            "per_run": per_run}


def _compilations(update) -> int:
    """How many programs an update (sweep.make_update's) has compiled so far (0: none yet)."""
    program = getattr(update, "program", None)
    return len(program) if program is not None else 0


def _final_line(doc: dict, runs: sweep.Runs) -> str:
    final = doc["final"]["per_run"]
    groups = _group_means({"distance": final["distance"], "fell": final["fell"],
                           "similarity": final["similarity"]}, runs)
    parts = [f"{g}: D {v['distance']:.3f} S {v['similarity']:.3f} fell {v['fell']:.0%}" for g, v in groups.items()]
    if len(parts) > 4:
        parts = parts[:2] + ["..."] + parts[-2:]
    return f"[final] via-points of update {doc['final']['update']}:  " + " | ".join(parts)
