"""The sweep on 1, 2 and 4 GPUs (whatever jax.devices() has): seconds per update, the whole sweep's
wall time, physics steps per second, and the scaling efficiency.

    python scripts/bench_multigpu.py [--config configs/paper.yaml] [--set KEY=VALUE ...]
        [--counts 1,2,4] [--updates 3] [--sweep] [--weak] [--merge PREVIOUS.json ...] [--json OUT]

For every device count n (``devices: n``, the run axis sharded over n devices by
mjx_imitation.devices; n = 1 is the plain one-device trainer):

1. with ``--sweep``: the whole sweep, exactly as ``mjx-imitation train --devices n`` runs it (the
   baseline's fit, then every learning update; checkpoints and metrics.json into a temporary
   directory, no report), wall time from the call to its return, compilation included; the
   per-update seconds of both phases come from its progress callback;
2. ``--updates`` learning updates of every run (after one that compiles, or none when the sweep
   already compiled the program: one train.Programs keeps it), timed like the trainer's loop does
   them (state to the devices, update, state and metrics back to the host).

The runs go in chunks of C = devices.chunk_size(R) runs per device and program call, the same C for
every n (so every n gives the same results, bit for bit): ``chunk_runs``, ``rounds_per_update``
(program calls one after another) and ``padded_runs`` (copies computed and dropped) are reported.

Scaling efficiency at n = t(1) / (n t(n)) for the update and for the sweep (speedup t(1) / t(n)):
strong scaling, the same sweep on more devices. ``--weak`` multiplies sweep.runs_per_weight by n
instead (the same runs per device; efficiency t(1) / t(n), ideally 1).
``--merge`` folds in results of earlier calls (one count per call when the sweep takes long), for
the same config and device kind. Prints the JSON; ``--json`` writes it too.

On CPU it runs with fake devices:
    XLA_FLAGS=--xla_force_host_platform_device_count=4 JAX_PLATFORMS=cpu python scripts/bench_multigpu.py \
        --config configs/quick.yaml --set trial.walking_steps=1 ... --sweep
"""

from __future__ import annotations

import argparse
import dataclasses
import json
import sys
import tempfile
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))

from mjx_imitation.cli import _common as cli_common  # noqa: E402

cli_common.quiet_imports()

import jax  # noqa: E402
import jax.numpy as jnp  # noqa: E402
import numpy as np  # noqa: E402

from mjx_imitation import config, devices, rundir, train  # noqa: E402
from mjx_imitation import demonstration as demo_lib  # noqa: E402
from mjx_imitation.learning import sweep  # noqa: E402


def _target(setup):
    """The demonstrated walk as the target sequence of one trial (the same for every device count:
    it depends on the demonstration, the motion and the trial, not on the runs)."""
    cfg, spec = setup.cfg, setup.spec
    with tempfile.TemporaryDirectory() as tmp:
        demo = train.prepare_demonstration(cfg, Path(tmp), setup.walk, lambda m: None)
    return demo_lib.target_sequence(demo.cycle, demo.robot_period_s, spec.num_control_steps, spec.control_dt)


def _time_updates(setup, target, n, updates, programs, compiled_before):
    """Seconds per learning update on n devices, timed as train.train's loop runs one."""
    cfg, runs, layout = setup.cfg, setup.runs, setup.layout
    placement = devices.placement_for(n)
    update = programs.update(setup, target, cfg.learning.num_policies, placement=placement)
    R = runs.count
    theta = np.tile(layout.theta0().astype(np.float32), (R, 1))
    falls = np.zeros(R, np.int32)
    params = runs.learning_params(cfg)

    def one(u):
        nonlocal theta, falls
        keys = sweep.run_keys(cfg.seed, runs, sweep.LEARN_PHASE, u)
        st, metrics = update(sweep.RunState(jnp.asarray(theta), jnp.asarray(falls)), params, keys)
        theta, falls = np.asarray(st.theta), np.asarray(st.cumulative_falls)
        for f in sweep.metric_fields():
            np.asarray(getattr(metrics, f))

    t0 = time.perf_counter()
    one(0)
    first = time.perf_counter() - t0
    times = []
    for u in range(1, updates + 1):
        t0 = time.perf_counter()
        one(u)
        times.append(time.perf_counter() - t0)
    return {"first_update_s": first, "first_update_compiled": not compiled_before,
            "update_s": float(np.median(times)) if times else None, "update_s_all": times}


def _sweep(cfg, n, programs, run_dir=None):
    """The whole sweep on n devices, as `mjx-imitation train --devices n` runs it."""
    per_phase = {"fit": [], "learn": []}
    with tempfile.TemporaryDirectory() as tmp:
        out = Path(run_dir) / f"devices_{n}" if run_dir else Path(tmp) / "run"
        t0 = time.perf_counter()
        train.train(cfg, out, overrides=[f"devices={n}"], log=lambda m: None, programs=programs,
                    progress_fn=lambda info: per_phase[info["phase"]].append(info["seconds"]))
        wall = time.perf_counter() - t0
    res = {"sweep_wall_s": wall}
    for phase, secs in per_phase.items():
        if secs:
            res[f"{phase}_first_update_s"] = secs[0]
            res[f"{phase}_update_s"] = float(np.median(secs[1:])) if len(secs) > 1 else None
    return res


def _efficiency(results: dict, weak: bool) -> None:
    one = results.get("1")
    if not one:
        return
    for key, r in results.items():
        n = int(key)
        for name in ("update_s", "sweep_wall_s", "learn_update_s"):
            base, t = one.get(name), r.get(name)
            if base and t:
                if not weak:
                    r[f"{name}_speedup"] = base / t
                r[f"{name}_efficiency"] = base / t if weak else base / (n * t)


def main() -> int:
    from mjx_imitation import xla_cpu

    xla_cpu.configure()  # the XLA:CPU LAPACK deadlock fix, before any JAX computation
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--config", default=str(ROOT / "configs" / "paper.yaml"))
    ap.add_argument("--set", action="append", default=[], metavar="KEY=VALUE")
    ap.add_argument("--counts", default="1,2,4", help="device counts, comma-separated (those > visible are skipped)")
    ap.add_argument("--updates", type=int, default=3, help="timed learning updates per count (after one more)")
    ap.add_argument("--sweep", action="store_true", help="also run and time the whole sweep per count")
    ap.add_argument("--weak", action="store_true", help="weak scaling: sweep.runs_per_weight x n on n devices")
    ap.add_argument("--run-dir", help="keep the sweeps' run directories here")
    ap.add_argument("--merge", action="append", default=[], metavar="JSON", help="earlier results to fold in")
    ap.add_argument("--json", help="write the results here")
    args = ap.parse_args()

    devices.initialize_distributed()
    cfg = config.load(args.config, args.set)
    visible = jax.devices()
    kind = f"{visible[0].platform}:{visible[0].device_kind}"
    counts = [int(c) for c in args.counts.split(",") if c.strip()]
    skipped = [n for n in counts if n > len(visible)]
    counts = [n for n in counts if n <= len(visible)]
    base = rundir.Setup.of(cfg)  # model, walk, layout, spec: the same for every n
    spec = base.spec
    target = None  # built once, at the first timed update (after the first sweep, as before)

    def sizes(setup):
        c, runs = setup.cfg, setup.runs
        R, M = runs.count, c.learning.num_policies
        nb = int(np.sum(runs.baseline))
        F = c.sweep.baseline_fit_updates if nb else 0
        per_update = R * (M + 1) * spec.physics_steps
        total = c.learning.num_updates * per_update + F * nb * (c.sweep.baseline_fit_policies + 1) * spec.physics_steps
        return R, per_update, total

    results: dict = {}
    for path in args.merge:
        prev = json.loads(Path(path).read_text())
        if (prev.get("config_resolved") != cfg.to_dict() or prev.get("device_kind") != kind
                or prev.get("scaling") != ("weak" if args.weak else "strong")):
            print(f"--merge {path}: another config, device kind or scaling, not merged", file=sys.stderr)
            continue
        results.update({k: v for k, v in prev["results"].items() if int(k) not in counts})

    for n in counts:
        cfg_n = config.load(cfg, {"sweep.runs_per_weight": cfg.sweep.runs_per_weight * n}) if args.weak else cfg
        # weak scaling changes only sweep.runs_per_weight: the runs, nothing else Setup.of builds
        setup = dataclasses.replace(base, cfg=cfg_n, runs=sweep.Runs.of(cfg_n)) if args.weak else base
        R, steps_update, steps_sweep = sizes(setup)
        placement = devices.placement_for(n)
        chunk = devices.chunk_size(R)  # runs per program call and device (the same for every n)
        padded = placement.padded(R, chunk) if placement else -(-R // chunk) * chunk
        r = {"devices": devices.describe(placement), "runs": R, "rollouts_per_update": steps_update // spec.physics_steps,
             "chunk_runs": chunk, "rounds_per_update": padded // (chunk * n), "padded_runs": padded - R,
             "physics_steps_per_update": steps_update, "sweep_physics_steps": steps_sweep}
        print(f"[{n} device(s)] {r['devices']}, {R} runs", file=sys.stderr, flush=True)
        # Fresh per count, so each sweep compiles as `mjx-imitation train` does; its timed updates reuse it.
        programs = train.Programs()
        if args.sweep:
            r.update(_sweep(cfg_n, n, programs, args.run_dir))
            r["sweep_sps"] = steps_sweep / r["sweep_wall_s"]
            print(f"  sweep {r['sweep_wall_s']:.1f} s", file=sys.stderr, flush=True)
        if args.updates > 0:
            if target is None:
                target = _target(base)
            r.update(_time_updates(setup, target, n, args.updates, programs, compiled_before=args.sweep))
            if r["update_s"]:
                r["update_sps"] = steps_update / r["update_s"]
                print(f"  update {r['update_s']:.3f} s = {r['update_sps']:,.0f} physics steps/s",
                      file=sys.stderr, flush=True)
        results[str(n)] = r
    results = dict(sorted(results.items(), key=lambda kv: int(kv[0])))
    _efficiency(results, args.weak)
    out = {
        "device_kind": kind, "visible_devices": len(visible), "processes": jax.process_count(),
        "jax_version": jax.__version__, "scaling": "weak" if args.weak else "strong",
        "config": args.config, "overrides": args.set, "config_resolved": cfg.to_dict(),
        "policies": cfg.learning.num_policies, "physics_steps_per_trial": spec.physics_steps,
        "skipped_counts": skipped, "results": results,
    }
    if devices.is_primary():
        cli_common.write_json(out, args.json)
    return 0


if __name__ == "__main__":
    sys.exit(main())
