"""Trainer throughput: updates of a sweep, timed, next to the raw engine at the same batch.

    python scripts/bench_train.py [--config configs/paper.yaml] [--set engine=mujoco] [--updates 3]
                                  [--fit] [--full] [--json OUT]

It builds exactly what `mjx-imitation train` builds (demonstration, layout, the update of the
config's engine: `engine: auto` is MuJoCo C on a CPU, MJX on a GPU), runs `--updates` learning
updates of every run (after one warm-up update that compiles), and reports seconds per update and
physics steps per second; `--fit` also times the baseline's fit update. `--full` runs the whole
sweep (the baseline's fit updates on its runs, then all learning updates on every run) and times it
end to end. The ceiling: for MJX, plain `jax.vmap(mjx.step)` under `lax.scan` at batch R x (M + 1)
with the same trial length; for MuJoCo C, raw `mujoco.rollout` on the same threads. Checkpoints and
metrics files are not written (that is the trainer's I/O, not its compute).
"""

from __future__ import annotations

import argparse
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

from mjx_imitation import bench, config, engine_mujoco, engines, rollout, rundir, train  # noqa: E402
from mjx_imitation import demonstration as demo_lib  # noqa: E402
from mjx_imitation._mjx import mjx  # noqa: E402
from mjx_imitation.learning import sweep  # noqa: E402


def _full_sweep(cfg, run_dir) -> float:
    t0 = time.perf_counter()
    train.train(cfg, Path(run_dir), log=print)
    return time.perf_counter() - t0


def _full_only(cfg, args) -> int:
    with tempfile.TemporaryDirectory() as tmp:
        wall = _full_sweep(cfg, args.run_dir or Path(tmp) / "run")
    result = {"device": f"{jax.devices()[0].platform}:{jax.devices()[0].device_kind}",
              "config": args.config, "overrides": args.set, "sweep_wall_s": wall}
    cli_common.write_json(result, args.json)
    return 0


def main() -> int:
    from mjx_imitation import xla_cpu

    xla_cpu.configure()  # the XLA:CPU LAPACK deadlock fix, before any JAX computation
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--config", default=str(ROOT / "configs" / "paper.yaml"))
    ap.add_argument("--set", action="append", default=[], metavar="KEY=VALUE")
    ap.add_argument("--updates", type=int, default=3, help="timed learning updates (after a warm-up)")
    ap.add_argument("--full", action="store_true", help="also run and time the whole sweep")
    ap.add_argument("--only-full", action="store_true", help="only run and time the whole sweep")
    ap.add_argument("--run-dir", help="keep the --full run here (default: a temporary directory)")
    ap.add_argument("--no-mujoco-c", action="store_true")
    ap.add_argument("--fit", action="store_true", help="also time the baseline's fit update")
    ap.add_argument("--json", help="write the results here")
    args = ap.parse_args()

    cfg, why = engines.resolved_config(config.load(args.config, args.set))
    print(engines.describe(cfg, why))
    if args.only_full:
        return _full_only(cfg, args)
    setup = rundir.Setup.of(cfg)
    model, layout, runs, spec = setup.model, setup.layout, setup.runs, setup.spec
    with tempfile.TemporaryDirectory() as tmp:
        demo = train.prepare_demonstration(cfg, Path(tmp), setup.walk, print)
    target = demo_lib.target_sequence(demo.cycle, demo.robot_period_s, spec.num_control_steps, spec.control_dt)
    mx = mjx.put_model(model)
    statics = rollout.RobotStatics.of(model)
    programs = train.Programs()
    update = programs.update(setup, target, cfg.learning.num_policies)

    R, M = runs.count, cfg.learning.num_policies
    batch = R * (M + 1)
    steps_per_update = batch * spec.physics_steps
    state = sweep.RunState(jnp.tile(jnp.asarray(layout.theta0(), jnp.float32), (R, 1)), jnp.zeros(R, jnp.int32))
    params = runs.learning_params(cfg)
    print(f"{R} runs x {M + 1} trials = {batch} rollouts of {spec.physics_steps} physics steps per update")

    t0 = time.perf_counter()
    state, metrics = update(state, params, sweep.run_keys(cfg.seed, runs, sweep.LEARN_PHASE, 0))
    jax.block_until_ready(metrics)
    compile_s = time.perf_counter() - t0
    print(f"compile + first update: {compile_s:.1f} s")
    times = []
    keys = [jax.block_until_ready(sweep.run_keys(cfg.seed, runs, sweep.LEARN_PHASE, u)) for u in range(1, args.updates + 1)]
    for u in range(1, args.updates + 1):
        t0 = time.perf_counter()
        state, metrics = update(state, params, keys[u - 1])
        jax.block_until_ready(metrics)
        times.append(time.perf_counter() - t0)
        print(f"update {u}: {times[-1]:.3f} s")
    per_update = float(np.median(times))
    trainer_sps = steps_per_update / per_update

    if cfg.engine == "mujoco":  # the ceiling: raw mujoco.rollout on the same threads and trials
        threads = update.engine.threads
        thetas = np.asarray(update._ask(jnp.asarray(state.theta), jnp.asarray(keys[-1]))[0]).reshape(batch, -1)
        n = min(batch, 2000)
        st, cmds = jax.jit(jax.vmap(lambda th: rollout.commands_for(layout.viaset(th), spec)))(thetas[:n])
        ceiling_sps = bench._bench_mujoco_c(model, np.asarray(st), np.asarray(cmds), spec, threads)
        ceiling = f"raw mujoco.rollout ({threads} threads, batch {n})"
    else:  # the ceiling: plain vmapped mjx.step at the same batch and trial length
        start, _ = jax.jit(jax.vmap(lambda th: rollout.commands_for(layout.viaset(th), spec)))(
            jnp.tile(jnp.asarray(layout.theta0(), jnp.float32), (batch, 1)))
        data0 = jax.jit(jax.vmap(lambda q: rollout.initial_data(mx, statics, q)))(start)

        def plain(d):
            def body(d, _):
                return jax.vmap(lambda x: mjx.step(mx, x))(d), None

            d, _ = jax.lax.scan(body, d, None, length=spec.physics_steps)
            return d.qpos[:, 0]

        _, plain_s = bench._time(jax.jit(plain), data0, repeats=1)
        ceiling_sps = steps_per_update / plain_s
        ceiling = f"plain mjx.step at batch {batch}"
    mjx_step_sps = ceiling_sps if cfg.engine == "mjx" else None
    print(f"{ceiling}: {ceiling_sps:,.0f} steps/s; the trainer reaches {trainer_sps / ceiling_sps:.1%} of it")
    fit_s = None
    if args.fit and cfg.sweep.baseline:
        fit = programs.update(setup, target, cfg.sweep.baseline_fit_policies,
                              eta_deg=cfg.sweep.baseline_fit_eta_deg or None)
        fit_runs = runs.subset(np.flatnonzero(runs.baseline))
        fstate = sweep.RunState(jnp.tile(jnp.asarray(layout.theta0(), jnp.float32), (fit_runs.count, 1)),
                                jnp.zeros(fit_runs.count, jnp.int32))
        fparams = fit_runs.fit_params(cfg)
        fit(fstate, fparams, sweep.run_keys(cfg.seed, fit_runs, sweep.FIT_PHASE, 0))  # compiles
        t0 = time.perf_counter()
        jax.block_until_ready(fit(fstate, fparams, sweep.run_keys(cfg.seed, fit_runs, sweep.FIT_PHASE, 1)))
        fit_s = time.perf_counter() - t0
        print(f"baseline fit update ({fit_runs.count} runs x {cfg.sweep.baseline_fit_policies + 1} trials): {fit_s:.2f} s")
    programs.close()

    F = cfg.sweep.baseline_fit_updates if cfg.sweep.baseline else 0
    nb = int(np.sum(runs.baseline))
    Mf = cfg.sweep.baseline_fit_policies
    sweep_steps = cfg.learning.num_updates * steps_per_update + F * nb * (Mf + 1) * spec.physics_steps
    result = {
        "device": f"{jax.devices()[0].platform}:{jax.devices()[0].device_kind}",
        "config": args.config, "overrides": args.set,
        "runs": R, "policies": M, "rollouts_per_update": batch, "physics_steps_per_trial": spec.physics_steps,
        "engine": cfg.engine, "engine_threads": update.engine.threads if cfg.engine == "mujoco" else None,
        "compile_and_first_update_s": compile_s, "update_s": per_update, "update_s_all": times,
        "fit_update_s": fit_s,
        "trainer_sps": trainer_sps, "ceiling": ceiling, "ceiling_sps": ceiling_sps,
        "trainer_fraction_of_ceiling": trainer_sps / ceiling_sps, "mjx_step_sps": mjx_step_sps,
        "sweep_physics_steps": sweep_steps,
        # The fit's batch (nb x (Mf + 1)) is of the same order as the learning batch: same rate assumed.
        "sweep_estimated_s": sweep_steps / trainer_sps,
    }
    if not args.no_mujoco_c and cfg.engine == "mjx":
        n = min(batch, 2000)
        st, cmds = jax.jit(jax.vmap(lambda th: rollout.commands_for(layout.viaset(th), spec)))(
            jnp.tile(jnp.asarray(layout.theta0(), jnp.float32), (n, 1)))
        threads = engine_mujoco.default_threads()
        result["mujoco_c_sps"] = bench._bench_mujoco_c(model, np.asarray(st), np.asarray(cmds), spec, threads)
        result["mujoco_c_threads"] = threads
        print(f"mujoco.rollout ({threads} threads, batch {n}): {result['mujoco_c_sps']:,.0f} steps/s")
    if args.full:
        with tempfile.TemporaryDirectory() as tmp:
            result["sweep_wall_s"] = _full_sweep(cfg, args.run_dir or Path(tmp) / "run")
        print(f"whole sweep: {result['sweep_wall_s']:.1f} s")
    cli_common.write_json(result, args.json)
    return 0


if __name__ == "__main__":
    sys.exit(main())
