"""Config-driven training launches: the run loop, orbax checkpoints, metrics.json, the report.

``train(config, out_dir)`` resolves and validates the config, prepares the demonstration (its
walking cycle, tau_m and alpha_m), builds the batched update of :mod:`mjx_imitation.sweep` once,
and steps it: first the conventional baseline's fit (its runs only, E = S_m), then the learning
phase for every run. One jitted call per update, a ``progress_fn`` callback after each, an orbax
checkpoint every ``checkpoint_every`` updates (orbax writes into a temporary directory and renames
it when complete, so a run killed at any moment leaves only restorable checkpoints), and
metrics.json rewritten with every checkpoint.

Determinism: the PRNG key of every update is a pure function of (seed, run, phase, update index)
(sweep.run_keys) and the state is checkpointed whole, so a run killed and resumed ends with the
same result as one that was never interrupted.

Layout of DIR: config.yaml (resolved), demonstration.csv/.labels.json (when the procedural
demonstrator is used), demonstration.npz (the folded walking cycle), checkpoints/<step>/,
metrics.json, report.md and figures (report module).
"""

from __future__ import annotations

import json
import math
import time
from pathlib import Path
from typing import Callable

import jax
import jax.numpy as jnp
import numpy as np

from mjx_imitation import config as config_lib
from mjx_imitation import demonstration as demo_lib
from mjx_imitation import devices, playback, robot, rollout, sweep
from mjx_imitation._mjx import mjx
from mjx_imitation.errors import ConfigError

FIT_PHASE, LEARN_PHASE = 0, 1
METRIC_FIELDS = sweep.UpdateMetrics._fields


def _check_demo(cfg: config_lib.TrainConfig) -> None:
    if cfg.demo.path != "demonstrator" and not Path(cfg.demo.path).exists():
        raise ConfigError(f"demo.path: no such recording: {cfg.demo.path}")


def _prepare_out_dir(cfg, out: Path, resume: bool) -> bool:
    """Returns True when resuming an existing run. Raises on a config mismatch."""
    stored = out / "config.yaml"
    if stored.exists():
        if not resume:
            raise ConfigError(f"{out}: already holds a run (config.yaml); pass --resume to continue it "
                              "or choose another --out")
        old = config_lib.load(stored).to_dict()
        new = cfg.to_dict()
        # `devices` changes where the runs are computed, not what they compute: it may differ.
        diff = sorted(k for k in _diff_keys(old, new) if k != "devices")
        if diff:
            raise ConfigError(f"{out}: cannot resume, the config differs from the stored one at: "
                              + ", ".join(diff))
        return True
    out.mkdir(parents=True, exist_ok=True)
    stored.write_text(config_lib.dump(cfg))
    return False


def _diff_keys(a, b, prefix=""):
    if isinstance(a, dict) and isinstance(b, dict):
        for k in sorted(set(a) | set(b)):
            yield from _diff_keys(a.get(k), b.get(k), f"{prefix}.{k}" if prefix else k)
    elif a != b:
        yield prefix


def prepare_demonstration(cfg, out: Path, walk, progress: Callable[[str], None]) -> demo_lib.WalkDemonstration:
    """The folded demonstrated walking cycle, made once per run directory and reused on resume."""
    cached = out / "demonstration.npz"
    if cached.exists():
        return demo_lib.WalkDemonstration.load(cached)
    from mjx_imitation import mocap

    if cfg.demo.path == "demonstrator":
        path = demo_lib.procedural_recording(out / "demonstration.csv", seed=cfg.seed)
        progress(f"demonstration: the procedural demonstrator walking at normal speed -> {path}")
    else:
        path = Path(cfg.demo.path)
    recording = mocap.read(path, cfg.demo.format)
    demo = demo_lib.from_recording(recording, walk, cfg.physics)
    demo.save(cached)
    progress(f"demonstration: walking {demo.start_s:.2f}-{demo.end_s:.2f} s, tau_m = {demo.period_s:.3f} s, "
             f"alpha_m = {demo.phase_frac:.3f} of the robot cycle")
    return demo


class Checkpointer:
    """orbax CheckpointManager over {theta, cumulative_falls, fit_theta, metrics arrays}."""

    def __init__(self, directory: Path):
        import orbax.checkpoint as ocp

        self._ocp = ocp
        self.manager = ocp.CheckpointManager(
            directory.resolve(),
            options=ocp.CheckpointManagerOptions(**{
                "max_to_keep": 2, "create": True, "enable_async_checkpointing": False,
                **devices.checkpoint_options(directory)}),
        )

    def latest(self):
        return self.manager.latest_step()

    def save(self, step: int, tree) -> None:
        self.manager.save(step, args=self._ocp.args.StandardSave(tree))
        self.manager.wait_until_finished()

    def restore(self, step: int, like):
        return self.manager.restore(step, args=self._ocp.args.StandardRestore(like))

    def close(self):
        self.manager.close()


def _default_progress(msg: str) -> None:
    print(msg, flush=True)


def train(source=None, out_dir=None, *, overrides=(), resume: bool = False,
          progress_fn: Callable[[dict], None] | None = None, log: Callable[[str], None] = _default_progress,
          write_report: bool = True) -> dict:
    """Run (or resume) a training launch; returns the metrics dict written to metrics.json.

    Args:
      source: a config path, dict or TrainConfig (None: defaults = the paper's settings).
      out_dir: the run directory.
      overrides: ``["learning.num_policies=10", ...]`` or ``{"learning.num_policies": 10}``.
      resume: continue the run in out_dir from its latest checkpoint.
      progress_fn: called after every update with a dict (phase, update, of, seconds, groups ->
        means of the current via-points' distance, falls, E_M, S_m).
      log: where text progress goes.
    """
    if out_dir is None:
        raise ConfigError("train: an output directory is required (--out DIR)")
    cfg = config_lib.load(source, overrides)
    _check_demo(cfg)
    # The devices (jax.distributed first, when the environment asks): a ConfigError before compiling.
    placement = devices.placement_for(cfg.devices)
    # Several processes: process 0 writes out_dir, the others a scratch copy (devices.py).
    out = Path(out_dir) if devices.is_primary() else devices.scratch_dir(out_dir)
    write_report = write_report and devices.is_primary()
    resuming = _prepare_out_dir(cfg, out, resume)

    physics = cfg.physics
    model = robot.load_model(physics)
    walk = playback.load_motion(cfg.motion, model)
    if not (walk.loop and walk.steps_per_cycle):
        raise ConfigError(f"motion: {cfg.motion!r} is not a walking cycle (needs loop and steps_per_cycle)")
    listed = playback.listed_joints(cfg.motion)
    layout = sweep.ParameterLayout.of(walk, model, listed, cfg.learning.joints, cfg.learning.viapoints)
    runs = sweep.Runs.of(cfg)
    spec = rollout.RolloutSpec.from_seconds(playback.default_seconds(walk, cfg.trial.walking_steps), physics)
    demo = prepare_demonstration(cfg, out, walk, log)
    target = demo_lib.target_sequence(demo.cycle, demo.robot_period_s, spec.num_control_steps, spec.control_dt)
    target = devices.broadcast_from_primary(target)  # every process computes with process 0's

    update = compiled_update(cfg, model, layout, spec, target, cfg.learning.num_policies, placement)
    fit_update = compiled_update(cfg, model, layout, spec, target, cfg.sweep.baseline_fit_policies, placement)

    R = runs.count
    base_rows = np.flatnonzero(runs.baseline)
    F = cfg.sweep.baseline_fit_updates if base_rows.size else 0
    U = cfg.learning.num_updates
    state_tree = empty_state(cfg, runs, layout)
    ckpt = Checkpointer(out / "checkpoints")
    step = 0
    if resuming and ckpt.latest() is not None:
        state_tree = jax.tree_util.tree_map(np.asarray, ckpt.restore(ckpt.latest(), state_tree))
        step = int(state_tree["step"])
        log(f"resumed {out} at update {step} of {F + U}")
    if jax.process_count() > 1:  # every process starts from process 0's state (its checkpoint)
        state_tree = devices.broadcast_from_primary(state_tree)
        step = int(state_tree["step"])
    total = F + U
    log(f"training: {R} runs ({', '.join(runs.groups())}), M = {cfg.learning.num_policies}, "
        f"{layout.size} parameters, {cfg.trial.walking_steps} steps ({spec.seconds:.1f} s) per trial, "
        f"{U} updates = {U * R * (cfg.learning.num_policies + 1)} trials"
        + (f", after the baseline's fit: {F} updates of {cfg.sweep.baseline_fit_policies} trials" if F else ""))

    # The first update of each phase compiles (its batch differs): timed apart from the rest.
    timing = {"first_update_s": {}, "update_s": [], "devices": devices.describe(placement)}
    w_learn = jnp.asarray(runs.w_s)
    pen_learn = jnp.ones(R, jnp.float32)
    w_fit = jnp.ones(len(base_rows), jnp.float32)
    pen_fit = jnp.zeros(len(base_rows), jnp.float32)
    fit_runs = _subset_runs(runs, base_rows)
    try:
        while step < total:
            t0 = time.perf_counter()
            # The update is written into a copy and committed in one assignment, so an interrupt
            # at any moment leaves state_tree at a whole number of updates (what gets saved).
            new = jax.tree_util.tree_map(np.copy, state_tree)
            if step < F:
                phase, u = FIT_PHASE, step
                keys = sweep.run_keys(cfg.seed, fit_runs, FIT_PHASE, u)
                metrics = _apply_update(fit_update, new, "fit_", u, w_fit, pen_fit, keys)
                if u == F - 1:  # the fitted via-points are where the baseline's learning starts
                    new["theta"][base_rows] = new["fit_theta"]
            else:
                phase, u = LEARN_PHASE, step - F
                keys = sweep.run_keys(cfg.seed, runs, LEARN_PHASE, u)
                metrics = _apply_update(update, new, "", u, w_learn, pen_learn, keys)
            new["step"] = np.asarray(step + 1, np.int32)
            state_tree, step = new, step + 1
            dt = time.perf_counter() - t0
            phase_name = "fit" if phase == FIT_PHASE else "learn"
            if phase_name not in timing["first_update_s"]:
                timing["first_update_s"][phase_name] = dt
            else:
                timing["update_s"].append(dt)
            info = _progress_info(phase, u, F if phase == FIT_PHASE else U, dt, metrics,
                                  fit_runs if phase == FIT_PHASE else runs)
            log(_progress_line(info))
            if progress_fn is not None:
                progress_fn(info)
            if step % cfg.checkpoint_every == 0 or step == total:
                ckpt.save(step, state_tree)
                _write_metrics(out, cfg, runs, layout, demo, state_tree, step, F, timing, spec)
    except KeyboardInterrupt:
        step = int(state_tree["step"])  # the last committed update
        if step and ckpt.latest() != step:
            ckpt.save(step, state_tree)
            _write_metrics(out, cfg, runs, layout, demo, state_tree, step, F, timing, spec)
        ckpt.close()
        log(f"interrupted at update {step} of {total}; checkpoint saved: resume with --resume")
        raise
    ckpt.close()
    metrics_json = _write_metrics(out, cfg, runs, layout, demo, state_tree, step, F, timing, spec)
    if write_report:
        try:
            from mjx_imitation import report
        except ImportError:
            report = None
        if report is not None:
            report.write_report(out)
            log(f"report: {out / 'report.md'}")
    return metrics_json


def _apply_update(update_fn, tree: dict, prefix: str, u: int, w_s, penalty_on, keys):
    """One update of a phase's runs, written into ``tree`` (state keys ``theta``/
    ``cumulative_falls``/``metrics``, or ``fit_theta``/``fit_falls``/``fit_metrics`` for the
    baseline's fit: ``prefix`` ""/"fit_"). Returns the update's metrics."""
    falls_key = f"{prefix}falls" if prefix else "cumulative_falls"
    st = sweep.RunState(jnp.asarray(tree[f"{prefix}theta"]), jnp.asarray(tree[falls_key]))
    st, metrics = update_fn(st, w_s, penalty_on, keys)
    tree[f"{prefix}theta"] = np.asarray(st.theta)
    tree[falls_key] = np.asarray(st.cumulative_falls)
    for f in METRIC_FIELDS:
        tree[f"{prefix}metrics"][f][u] = np.asarray(getattr(metrics, f), np.float32)
    return metrics


_UPDATES: dict = {}


def compiled_update(cfg, model, layout, spec, target, num_policies, placement=None):
    """sweep.make_update, memoised on everything that defines the program, so launches in one
    process (a notebook, the tests, a resume) share compiled code instead of recompiling."""
    target_np = np.asarray(target)
    key = (cfg.physics, cfg.motion, spec, cfg.learning, cfg.evaluation, layout.names, num_policies,
           target_np.shape, hash(target_np.tobytes()), None if placement is None else placement.key)
    if key not in _UPDATES:
        mx = mjx.put_model(model, device=devices.model_device())  # None: one process
        statics = rollout.RobotStatics.of(model)
        _UPDATES[key] = sweep.make_update(mx, statics, layout, spec, target, cfg, num_policies,
                                          placement=placement)
    return _UPDATES[key]


def _subset_runs(runs: sweep.Runs, rows) -> sweep.Runs:
    rows = np.asarray(rows, int)
    return sweep.Runs(tuple(runs.labels[i] for i in rows), runs.w_s[rows], runs.seed[rows], runs.baseline[rows])


def _progress_info(phase, u, of, seconds, metrics, runs: sweep.Runs) -> dict:
    groups = {}
    m = {f: np.asarray(getattr(metrics, f), np.float64) for f in METRIC_FIELDS}
    labels = np.asarray(runs.labels)
    for g in runs.groups():
        sel = labels == g
        groups[g] = {
            "distance_m": float(m["distance"][sel].mean()),
            "similarity": float(m["similarity"][sel].mean()),
            "e_m": float(m["e_m"][sel].mean()),
            "cumulative_falls": float(m["cumulative_falls"][sel].mean()),
        }
    return {"phase": "fit" if phase == FIT_PHASE else "learn", "update": u + 1, "of": of,
            "seconds": seconds, "groups": groups}


def _progress_line(info: dict) -> str:
    head = f"[{info['phase']} {info['update']:>3}/{info['of']}] {info['seconds']:6.2f} s"
    parts = [f"{g}: D {v['distance_m']:.3f} S {v['similarity']:.3f} falls {v['cumulative_falls']:.0f}"
             for g, v in info["groups"].items()]
    if len(parts) > 4:
        parts = parts[:2] + ["..."] + parts[-2:]
    return head + "  " + " | ".join(parts)


def _write_metrics(out: Path, cfg, runs: sweep.Runs, layout, demo, state_tree, step: int, F: int,
                   timing: dict, spec) -> dict:
    done_fit = min(step, F)
    done_learn = max(0, step - F)

    def rows(arrays, n):
        return {f: np.asarray(arrays[f][:n]).T.round(6).tolist() for f in METRIC_FIELDS}

    upd = timing["update_s"]
    result = {
        "config": cfg.to_dict(),
        "completed_updates": done_learn,
        "num_updates": cfg.learning.num_updates,
        "runs": [
            {"index": i, "group": runs.labels[i], "w_s": float(runs.w_s[i]), "seed": int(runs.seed[i]),
             "baseline": bool(runs.baseline[i])}
            for i in range(runs.count)
        ],
        "groups": runs.groups(),
        "fields": list(METRIC_FIELDS),
        "per_run": rows(state_tree["metrics"], done_learn),
        "baseline_fit": {
            "completed_updates": done_fit,
            "num_updates": F,
            "runs": [int(i) for i in np.flatnonzero(runs.baseline)],
            "per_run": rows(state_tree["fit_metrics"], done_fit) if F else {f: [] for f in METRIC_FIELDS},
        },
        "parameters": list(layout.names),
        "demonstration": demo.summary(),
        "trial": {"seconds": spec.seconds, "control_steps": spec.num_control_steps,
                  "physics_steps": spec.physics_steps},
        "timing": {
            "first_update_of_phase_s": timing["first_update_s"],
            "mean_update_s": float(np.mean(upd)) if upd else None,
            "device": f"{jax.devices()[0].platform}:{jax.devices()[0].device_kind}",
            "devices": timing.get("devices"),
        },
    }
    tmp = out / "metrics.json.tmp"
    tmp.write_text(json.dumps(_finite_or_null(result), allow_nan=False) + "\n")
    tmp.replace(out / "metrics.json")  # atomic: readers never see a half-written file
    return result


def _finite_or_null(x):
    """JSON has no NaN: non-finite floats become null."""
    if isinstance(x, float):
        return x if math.isfinite(x) else None
    if isinstance(x, dict):
        return {k: _finite_or_null(v) for k, v in x.items()}
    if isinstance(x, (list, tuple)):
        return [_finite_or_null(v) for v in x]
    return x


def load_run(out_dir):
    """(config, layout, runs, state tree) of a run directory's latest checkpoint."""
    out = Path(out_dir)
    if not (out / "config.yaml").exists():
        raise ConfigError(f"{out}: not a training run directory (no config.yaml)")
    cfg = config_lib.load(out / "config.yaml")
    model = robot.load_model(cfg.physics)
    walk = playback.load_motion(cfg.motion, model)
    layout = sweep.ParameterLayout.of(walk, model, playback.listed_joints(cfg.motion), cfg.learning.joints,
                                      cfg.learning.viapoints)
    runs = sweep.Runs.of(cfg)
    ckpt = Checkpointer(out / "checkpoints")
    step = ckpt.latest()
    if step is None:
        ckpt.close()
        raise ConfigError(f"{out}: no checkpoint yet")
    tree = ckpt.restore(step, empty_state(cfg, runs, layout))
    ckpt.close()
    return cfg, layout, runs, jax.tree_util.tree_map(np.asarray, tree)


def empty_state(cfg, runs: sweep.Runs, layout) -> dict:
    """The checkpointed state of a run at update 0. The baseline's fit entries exist only when
    there is a baseline (orbax cannot save zero-size arrays)."""
    R = runs.count
    nb = int(np.sum(runs.baseline))
    F = cfg.sweep.baseline_fit_updates if nb else 0
    U = cfg.learning.num_updates
    theta0 = np.tile(layout.theta0().astype(np.float32), (R, 1))
    tree = {
        "theta": theta0,
        "cumulative_falls": np.zeros(R, np.int32),
        "metrics": {f: np.zeros((U, R), np.float32) for f in METRIC_FIELDS},
        "step": np.zeros((), np.int32),
    }
    if F:
        tree["fit_theta"] = theta0[np.flatnonzero(runs.baseline)].copy()
        tree["fit_falls"] = np.zeros(nb, np.int32)
        tree["fit_metrics"] = {f: np.zeros((F, nb), np.float32) for f in METRIC_FIELDS}
    return tree
