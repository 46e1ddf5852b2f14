"""Any batch on CPU. A batch of 128 MJX rollouts runs to the end, and every LAPACK call in
its program is small enough that jaxlib runs it inline (docs/cpu_deadlock.md). The fix is
applied by entry points; importing the package changes nothing in the process environment.

The rollouts run in a subprocess: avoid_lapack_deadlock changes the process's CPU lowerings, and a
deadlock must fail the test, not hang it. The child arms a faulthandler watchdog once the program
is compiled, so a run that does not finish in RUN_LIMIT_S ends the child with its stacks.
"""

from __future__ import annotations

import json
import math
import os
import re
import subprocess
import sys
import textwrap

import numpy as np

BATCH = 128
RUN_LIMIT_S = 60  # the 0.2 s rollouts run in about 1 s on 2 cores; a deadlock never ends
COMPILE_LIMIT_S = 600  # the whole child, compiling included (slow on a loaded 2-core machine)
INLINE_FLOP = 200_000  # jaxlib 0.10's kMinWorkPerTask (lapack_kernels.cc)

_CHILD = textwrap.dedent(
    """
    import faulthandler, json, sys, time
    import jax, jax.numpy as jnp, numpy as np
    from mjx_imitation import playback, robot, rollout, viapoints, xla_cpu
    from mjx_imitation._mjx import mjx

    batch, run_limit = int(sys.argv[1]), float(sys.argv[2])
    physics = robot.PhysicsConfig()
    model = robot.load_model(physics)
    mx, statics = mjx.put_model(model), rollout.RobotStatics.of(model)
    spec = rollout.RolloutSpec.from_seconds(0.2, physics)
    walk = playback.load_motion("walk", model)
    # batch/2 different perturbations, each twice (rollout i and i + batch/2).
    half = np.random.default_rng(0).choice([-1.0, 0.0, 1.0], size=(batch // 2,) + walk.angles.shape)
    angles = walk.angles + np.radians(2.0) * np.concatenate([half, half])
    viasets = viapoints.ViaPointSet(
        times=jnp.broadcast_to(jnp.asarray(walk.times, jnp.float32), (batch, walk.num_viapoints)),
        angles=jnp.asarray(angles, jnp.float32),
        period=jnp.full((batch,), float(walk.period), jnp.float32),
        loop=walk.loop, velocity_rule=walk.velocity_rule, name=walk.name,
        steps_per_cycle=walk.steps_per_cycle,
    )

    def program():  # a new function each time, so each is lowered anew
        return jax.jit(lambda v: rollout.batched_rollout(mx, statics, v, spec))

    before = program().lower(viasets).as_text()
    xla_cpu.avoid_lapack_deadlock()
    lowered = program().lower(viasets)
    compiled = lowered.compile()
    faulthandler.dump_traceback_later(run_limit, exit=True)
    t0 = time.perf_counter()
    traj = jax.block_until_ready(compiled(viasets))
    seconds = time.perf_counter() - t0
    faulthandler.cancel_dump_traceback_later()
    print(json.dumps({
        "before": before, "after": lowered.as_text(), "run_seconds": seconds,
        "distance": np.asarray(traj.distance).tolist(), "fell": np.asarray(traj.fell).tolist(),
    }))
    """
)

_CALL = re.compile(r"custom_call @lapack_[sdcz](\w+?)_ffi\(.* : \(([^)]*)\) ->")
_TENSOR = re.compile(r"tensor<((?:\d+x)+)\w+>")
_SIDE = re.compile(r"side = (\d+) : ui8")


def lapack_calls(stablehlo: str) -> list[tuple[str, int, int]]:
    """(routine, batch, jaxlib's FLOP estimate per matrix) of every LAPACK call in the text."""
    calls = []
    for line in stablehlo.splitlines():
        match = _CALL.search(line)
        if match is None:
            continue
        routine = match.group(1)
        shapes = [[int(d) for d in m.group(1).rstrip("x").split("x")] for m in _TENSOR.finditer(match.group(2))]
        if routine == "potrf":
            n = shapes[0][-1]
            cost = n**3 // 3
        elif routine == "trsm":
            m, k = shapes[1][-2:]
            left = _SIDE.search(line).group(1) == str(ord("L"))
            cost = m * k * (m if left else k)
        elif routine == "getrf":
            m, k = shapes[0][-2:]
            cost = m * k * min(m, k)
        else:
            raise AssertionError(f"unexpected LAPACK call {routine} in the rollout program")
        calls.append((routine, math.prod(shapes[0][:-2]), cost))
    return calls


def test_batch_of_128_rollouts_runs_with_inline_lapack_calls():
    env = dict(os.environ, JAX_PLATFORMS="cpu", TF_CPP_MIN_LOG_LEVEL="2")
    proc = subprocess.run(
        [sys.executable, "-c", _CHILD, str(BATCH), str(RUN_LIMIT_S)],
        capture_output=True, text=True, env=env, timeout=COMPILE_LIMIT_S,
    )
    assert proc.returncode == 0, (
        f"the batch of {BATCH} did not finish within {RUN_LIMIT_S} s (deadlock?):\n{proc.stderr[-6000:]}"
    )
    out = json.loads(proc.stdout.splitlines()[-1])

    # Without the fix, the program holds LAPACK calls that jaxlib would split over the thread pool
    # (the deadlock's precondition); with it, none.
    before, after = lapack_calls(out["before"]), lapack_calls(out["after"])
    assert {r for r, _, _ in before} >= {"potrf", "trsm"}
    assert any(b * c >= INLINE_FLOP for _, b, c in before)
    split = [(r, b, c) for r, b, c in after if b * c >= INLINE_FLOP]
    assert not split, f"LAPACK calls jaxlib would still split: {split}"
    assert {r for r, _, _ in after} == {r for r, _, _ in before}

    distance, fell = out["distance"], out["fell"]
    assert len(distance) == BATCH and all(math.isfinite(x) for row in distance for x in row)
    # Rollout i and i + BATCH/2 play the same via-points. XLA's code is not exactly the same for
    # every batch position (measured: pairs 56..63 differ by 1.6e-8 m, with or without the fix),
    # while two different perturbations differ by 3.8e-4 m or more: a chunk put back in the wrong
    # place would show here.
    half = BATCH // 2
    gap = max(abs(a - b) for ra, rb in zip(distance[:half], distance[half:]) for a, b in zip(ra, rb))
    assert gap < 1e-6, f"rollouts with the same via-points differ by {gap} m"
    assert fell[:half] == fell[half:]
    assert out["run_seconds"] < RUN_LIMIT_S


_LINALG_CHILD = textwrap.dedent(
    """
    import sys
    import jax, jax.numpy as jnp, numpy as np
    from mjx_imitation import xla_cpu
    if sys.argv[2] == "chunked":
        xla_cpu.avoid_lapack_deadlock()
        assert xla_cpu.lapack_deadlock_avoided()
    n, out = 23, {}
    for shape in [(7,), (512,), (3, 130)]:
        a = jax.random.normal(jax.random.key(0), shape + (n, n), jnp.float32)
        m = a @ jnp.swapaxes(a, -1, -2) / n + jnp.eye(n)
        v = jax.random.normal(jax.random.key(1), shape + (n, 1), jnp.float32)
        key = "x".join(map(str, shape)) or "single"
        out["chol_" + key] = jnp.linalg.cholesky(m)
        out["cho_solve_" + key] = jax.scipy.linalg.cho_solve(jax.scipy.linalg.cho_factor(m), v)
        out["solve_" + key] = jnp.linalg.solve(m, v)
        out["grad_" + key] = jax.grad(lambda x: jnp.linalg.cholesky(x).sum())(m)
    np.savez(sys.argv[1], **{k: np.asarray(x) for k, x in out.items()})
    """
)


def test_chunked_lapack_calls_are_bitwise_the_unchunked_ones(tmp_path):
    """Batches of 512 and 3 x 130 23x23 matrices get split (49 per potrf call); the results are
    bitwise those of one LAPACK call over the batch, run here with PJRT_NPROC=1 (a one-thread
    pool, so jaxlib runs it inline and it cannot hang)."""
    results = {}
    for mode, extra in (("unchunked", {"PJRT_NPROC": "1"}), ("chunked", {})):
        env = dict(os.environ, JAX_PLATFORMS="cpu", TF_CPP_MIN_LOG_LEVEL="2", **extra)
        path = tmp_path / f"{mode}.npz"
        proc = subprocess.run([sys.executable, "-c", _LINALG_CHILD, str(path), mode],
                              capture_output=True, text=True, env=env, timeout=300)
        assert proc.returncode == 0, proc.stderr[-4000:]
        results[mode] = dict(np.load(path))
    assert results["chunked"].keys() == results["unchunked"].keys()
    for key, value in results["unchunked"].items():
        assert np.all(np.isfinite(value)), key
        np.testing.assert_array_equal(results["chunked"][key], value, err_msg=key)


_IMPORT_CHILD = textwrap.dedent(
    """
    import importlib, json, os, pkgutil
    before = dict(os.environ)
    import mjx_imitation
    package_clean = dict(os.environ) == before
    import jax, mujoco  # noqa: F401  (jax's own import sets TF_CPP_MIN_LOG_LEVEL: not ours)
    base = dict(os.environ)
    names = [m.name for m in pkgutil.walk_packages(mjx_imitation.__path__, "mjx_imitation.")
             if not m.name.endswith("__main__")]
    for name in names:
        importlib.import_module(name)
    changed = sorted(k for k in set(base) | set(os.environ) if base.get(k) != os.environ.get(k))
    print(json.dumps({"package_clean": package_clean, "changed": changed, "modules": len(names)}))
    """
)


def test_importing_the_package_leaves_the_environment_alone():
    env = {k: v for k, v in os.environ.items() if k != "XLA_FLAGS"}
    env["JAX_PLATFORMS"] = "cpu"
    proc = subprocess.run([sys.executable, "-c", _IMPORT_CHILD], capture_output=True, text=True, env=env,
                          timeout=300)
    assert proc.returncode == 0, proc.stderr[-4000:]
    out = json.loads(proc.stdout.splitlines()[-1])
    assert out["package_clean"], "import mjx_imitation changed os.environ"
    assert out["modules"] > 10
    assert out["changed"] == [], f"importing mjx_imitation modules changed {out['changed']}"


_CONFIGURE_CHILD = textwrap.dedent(
    """
    import json, os
    from mjx_imitation import xla_cpu
    os.environ.pop("XLA_FLAGS", None)
    xla_cpu.configure()
    added = os.environ.get("XLA_FLAGS")
    os.environ["XLA_FLAGS"] = ("--xla_force_host_platform_device_count=2 --xla_cpu_multi_thread_eigen=true"
                               " --xla_gpu_deterministic_ops=false")
    xla_cpu.configure()  # a second call: the user's choice of the flags stays
    kept = os.environ["XLA_FLAGS"]
    print(json.dumps({"added": added, "kept": kept, "in_force": xla_cpu.lapack_deadlock_avoided()}))
    """
)


def test_configure_applies_the_fix_and_leaves_a_users_flags():
    env = dict(os.environ, JAX_PLATFORMS="cpu")
    proc = subprocess.run([sys.executable, "-c", _CONFIGURE_CHILD], capture_output=True, text=True, env=env,
                          timeout=300)
    assert proc.returncode == 0, proc.stderr[-4000:]
    out = json.loads(proc.stdout.splitlines()[-1])
    assert out == {
        "added": "--xla_cpu_multi_thread_eigen=false --xla_gpu_deterministic_ops=true",
        "kept": "--xla_force_host_platform_device_count=2 --xla_cpu_multi_thread_eigen=true"
                " --xla_gpu_deterministic_ops=false",
        "in_force": True,
    }
