"""Throughput benchmark: plain ``mjx.step``, via-point playback in MJX, and MuJoCo C, same work.

Physics steps per second (sps) counted as batch x physics steps / wall seconds, after a warm-up
call that compiles. All three run the stock walk from the same standing start:
  * ``mjx_step_sps``: ``jax.vmap(mjx.step)`` under ``lax.scan`` with constant controls - the
    ceiling for any MJX trainer at this batch;
  * ``playback_sps``: :func:`mjx_imitation.rollout.batched_rollout` (Hermite targets, servo speed
    limit, fall and NaN guard, link postures every control step);
  * ``mujoco_c_sps``: ``mujoco.rollout`` on all host cores with the same command sequence;
  * ``c_engine_sps``: the MuJoCo C training engine
    (:class:`mjx_imitation.learning.sweep_mujoco.MujocoUpdate` ``.evaluate``: servo commands,
    mujoco.rollout, observation and trial evaluation) on the same batch, threads and trial length:
    what training gets of ``mujoco_c_sps``.
"""

from __future__ import annotations

import time

import jax
import jax.numpy as jnp
import mujoco
import numpy as np
from mjx_imitation._mjx import mjx

from mjx_imitation import config as config_lib
from mjx_imitation import engine_mujoco, playback, resources, robot, rollout, viapoints, xla_cpu
from mjx_imitation.learning import sweep, sweep_mujoco
from mjx_imitation.progress import format_duration


def _time(fn, *args, repeats: int = 2) -> tuple[float, float]:
    """(seconds of the first call, which compiles; best seconds of ``repeats`` calls after it)."""
    t0 = time.perf_counter()
    out = fn(*args)
    jax.block_until_ready(out)
    first = time.perf_counter() - t0
    best = float("inf")
    for _ in range(repeats):
        t0 = time.perf_counter()
        out = fn(*args)
        jax.block_until_ready(out)
        best = min(best, time.perf_counter() - t0)
    return first, best


def run(batch: int = 128, seconds: float = 1.0, physics: robot.PhysicsConfig | None = None,
        mujoco_c: bool = True, progress=print, status=None, threads: int = 0, mjx_phases: bool = True) -> dict:
    """Measure the three throughputs; returns the ``bench`` JSON dict.

    ``progress`` gets the progress lines; ``status(done, phases, name, eta_s)``, if given, is
    called as each phase starts (the command line's bar: phases done of all, the phase's name,
    its guessed seconds or None).

    On CPU, a batch of 50 or more needs :func:`mjx_imitation.xla_cpu.avoid_lapack_deadlock`, or
    jaxlib's batched Cholesky can deadlock XLA's thread pool (docs/cpu_deadlock.md): it is called
    first, as ``train.train`` does (idempotent; ``lapack_split_avoided`` in the result says it is in
    force). The rest of :func:`mjx_imitation.xla_cpu.configure` (the XLA flag) is the command
    line's. A batch whose estimated memory exceeds the device's is refused before compiling
    (ConfigError: :func:`mjx_imitation.resources.check_rollouts`).
    """
    xla_cpu.avoid_lapack_deadlock()  # idempotent; CPU lowerings only
    physics = physics or robot.PhysicsConfig()
    model = robot.load_model(physics)
    spec = rollout.RolloutSpec.from_seconds(seconds, physics)
    resources.check_rollouts(batch, model, spec, f"bench --batch {batch}")
    mx = mjx.put_model(model)
    statics = rollout.RobotStatics.of(model)
    walk = playback.load_motion("walk", model)
    # Perturb each set a little, as the trainer does, so nothing can be shared across the batch.
    rng = np.random.default_rng(0)
    noise = rng.choice([-1.0, 0.0, 1.0], size=(batch,) + np.shape(walk.angles)) * np.radians(2.0)
    viasets = viapoints.ViaPointSet(
        times=jnp.broadcast_to(jnp.asarray(walk.times, jnp.float32), (batch, walk.num_viapoints)),
        angles=jnp.asarray(walk.angles + noise, jnp.float32),
        period=jnp.full((batch,), float(walk.period), jnp.float32),
        loop=walk.loop, velocity_rule=walk.velocity_rule, name=walk.name,
        steps_per_cycle=walk.steps_per_cycle,
    )
    physics_steps = spec.physics_steps

    threads = threads or engine_mujoco.default_threads()
    phases = (2 if mjx_phases else 0) + (2 if mujoco_c else 0)
    status = status or (lambda done, total, name, eta_s: None)
    progress(f"bench: batch {batch}, {seconds} s simulated = {physics_steps} physics steps each")
    start, commands = jax.jit(jax.vmap(lambda v: rollout.commands_for(v, spec)))(viasets)
    result = {
        "device": f"{jax.devices()[0].platform}:{jax.devices()[0].device_kind}",
        "batch": batch, "sim_seconds": spec.seconds, "physics_steps_per_rollout": physics_steps,
        "mjx_step_sps": None, "playback_sps": None, "playback_fraction_of_mjx_step": None,
        "mujoco_c_sps": None, "mujoco_c_threads": threads, "c_engine_sps": None,
        "c_engine_fraction_of_mujoco_c": None,
        "lapack_split_avoided": xla_cpu.lapack_deadlock_avoided(),
        "jax_version": jax.__version__, "mujoco_version": mujoco.__version__,
    }
    if mjx_phases:
        result.update(_bench_mjx(mx, statics, viasets, spec, batch, start, progress, status, phases))
    if mujoco_c:
        progress(f"  mujoco C rollout: {batch} rollouts twice on {threads} threads ...")
        status(phases - 2, phases, "mujoco C", None)
        layout, thetas = _perturbed_walks(model, walk, batch)
        c_start, c_commands = jax.jit(jax.vmap(lambda th: rollout.commands_for(layout.viaset(th), spec)))(thetas)
        raw = _bench_mujoco_c(model, np.asarray(c_start), np.asarray(c_commands), spec, threads)
        progress(f"  mujoco C rollout ({threads} threads): {raw:,.0f} steps/s")
        progress(f"  C training engine: the same {batch} trials (commands, rollout, evaluation) ...")
        status(phases - 1, phases, "C engine", None)
        engine_sps = _bench_c_engine(model, walk, spec, layout, thetas, threads)
        progress(f"  C training engine ({threads} threads): {engine_sps:,.0f} steps/s = "
                 f"{engine_sps / raw:.0%} of the raw rollout")
        result.update(mujoco_c_sps=raw, c_engine_sps=engine_sps, c_engine_fraction_of_mujoco_c=engine_sps / raw)
    return result


def _bench_mjx(mx, statics, viasets, spec, batch, start, progress, status, phases) -> dict:
    """The MJX playback and plain mjx.step at the batch: their steps/s."""
    physics_steps = spec.physics_steps
    progress("  playback: compiling the batched rollout, then timing it (3 calls) ...")
    status(0, phases, "playback", None)
    play_fn = jax.jit(lambda v: rollout.batched_rollout(mx, statics, v, spec).distance[:, -1])
    started = time.perf_counter()
    first_play, t_play = _time(play_fn, viasets)
    playback_total = time.perf_counter() - started
    playback_sps = batch * physics_steps / t_play
    progress(f"  playback: {t_play:.3f} s -> {playback_sps:,.0f} steps/s "
             f"(compile + first call {format_duration(first_play)})")
    # plain mjx.step compiles and runs about as long as the playback (a guess, marked ~)
    progress(f"  mjx.step: compiling and timing, ETA ~{format_duration(playback_total)} ...")
    status(1, phases, "mjx.step", playback_total)
    data0 = jax.jit(jax.vmap(lambda q: rollout.initial_data(mx, statics, q)))(start)

    def plain(d):
        def body(d, _):
            return jax.vmap(lambda x: mjx.step(mx, x))(d), None

        d, _ = jax.lax.scan(body, d, None, length=physics_steps)
        return d.qpos[:, 0]

    first_plain, t_plain = _time(jax.jit(plain), data0)
    mjx_step_sps = batch * physics_steps / t_plain
    progress(f"  mjx.step: {t_plain:.3f} s -> {mjx_step_sps:,.0f} steps/s "
             f"(compile + first call {format_duration(first_plain)})")
    return {"mjx_step_sps": mjx_step_sps, "playback_sps": playback_sps,
            "playback_fraction_of_mjx_step": playback_sps / mjx_step_sps}


def _perturbed_walks(model, walk, batch: int):
    """The training layout of the walk and ``batch`` parameter vectors perturbed by +-2 deg as the
    policy gradient perturbs them: (layout, thetas [batch, P] float32)."""
    layout = sweep.ParameterLayout.of(walk, model, playback.listed_joints("walk"))
    signs = np.random.default_rng(0).integers(-1, 2, size=(batch, layout.size))
    thetas = np.clip(layout.theta0() + signs * np.radians(2.0), layout.lower, layout.upper)
    return layout, thetas.astype(np.float32)


def _bench_c_engine(model, walk, spec, layout, thetas, threads: int) -> float:
    """Steps/s of the C training engine's evaluate on the parameter vectors ``thetas`` (best of 2
    calls after a warm-up that compiles its jitted steps)."""
    cfg = config_lib.load(None, [f"engine_threads={threads}"])
    target = engine_mujoco.play_mujoco(model, walk, spec)["link_postures"]
    with sweep_mujoco.MujocoUpdate(model, layout, spec, target, cfg, threads=threads) as update:
        _, best = _time(update.evaluate, thetas)
    return len(thetas) * spec.physics_steps / best


def _bench_mujoco_c(model, start, commands, spec, threads: int) -> float:
    """mujoco.rollout over the same batch: commands held for each control interval."""
    from mujoco import rollout as mj_rollout

    batch = start.shape[0]
    nstate = mujoco.mj_stateSize(model, mujoco.mjtState.mjSTATE_FULLPHYSICS)
    data = mujoco.MjData(model)
    init = np.zeros((batch, nstate))
    for b in range(batch):
        data.qpos[:] = robot.standing_qpos(model, start[b].astype(np.float64))
        data.qvel[:] = 0
        data.ctrl[:] = start[b]
        mujoco.mj_forward(model, data)
        mujoco.mj_getState(model, data, init[b], mujoco.mjtState.mjSTATE_FULLPHYSICS)
    control = np.repeat(commands.astype(np.float64), spec.physics_steps_per_control, axis=1)
    datas = [mujoco.MjData(model) for _ in range(threads)]
    with mj_rollout.Rollout(nthread=threads) as r:
        r.rollout([model] * batch, datas, init, control)  # warm-up
        best = float("inf")
        for _ in range(2):
            t0 = time.perf_counter()
            r.rollout([model] * batch, datas, init, control)
            best = min(best, time.perf_counter() - t0)
    return batch * spec.physics_steps / best
