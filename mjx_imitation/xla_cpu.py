"""XLA:CPU: keep jaxlib's batched LAPACK kernels from deadlocking the intra-op pool.

The cause (``docs/cpu_deadlock.md``): jaxlib 0.10's LAPACK FFI kernels (``potrf`` Cholesky,
``trsm`` triangular solve, ``getrf`` LU, ...) split a batch of matrices into chunks once
``batch * cost_per_matrix >= 200,000`` FLOP (jaxlib's ``GetLapackBatchChunkSize``), schedule the
chunks on the XLA:CPU intra-op thread pool and block in ``absl::BlockingCounter::Wait`` until they
are done. XLA's thunk executor runs independent thunks on that same pool, so when every pool thread
is such a waiting kernel (on 2 cores: two independent batched Cholesky factorisations, e.g. MJX's
Newton solver and its implicitfast integrator) nobody is left to run the chunks, and the process
hangs for good. For MJX's 23x23 Cholesky (23^3/3 = 4,055 FLOP) that is any batch of 50 or more.

The fix, :func:`avoid_lapack_deadlock`: on CPU, a batched call whose batch would be split is
lowered instead as a loop (``lax.map``) over chunks small enough that jaxlib runs each inline, on
the calling thread. Every matrix still goes through the same LAPACK routine with the same inputs,
so results are bitwise those of the unchunked call; nothing else in XLA (thread pool, other kernels,
GPU lowerings) changes. Newer jaxlib open-source builds are reported to run these batches inline
(jax-ml/jax#39383; not checked here, the package index here stops at 0.10.2): there the loop is
merely redundant.

Why not an environment setting: ``PJRT_NPROC=1`` gives the pool one thread so the kernels run
inline, but it also takes XLA's own intra-op parallelism away, and the pool is never smaller than
the number of CPU devices (``--devices N`` on fake CPU devices brings the deadlock back).
``--xla_cpu_multi_thread_eigen=false`` does not reach these kernels at all.

Entry points (the command line, scripts, the tests' subprocesses) call :func:`configure` first
thing; importing this module, or the package, changes nothing.
"""

from __future__ import annotations

import math
import os
from functools import partial

import jax
import numpy as np
from jax import lax
from jax._src.interpreters import mlir as _mlir_internal  # where the per-platform rules live
from jax.interpreters import mlir

# jaxlib's kMinWorkPerTask: a batch whose summed FLOP estimate is below this runs inline.
_INLINE_FLOP = 200_000


def _scale(dtype) -> int:
    # jaxlib counts complex matrices three times (lapack_kernels.cc).
    return 3 if np.issubdtype(dtype, np.complexfloating) else 1


def _cholesky_cost(avals, params) -> int:
    """potrf on x [..., n, n]: n^3 / 3, as jaxlib estimates it."""
    n = avals[0].shape[-1]
    return max(1, n**3 // 3) * _scale(avals[0].dtype)


def _triangular_solve_cost(avals, params) -> int:
    """trsm on a [..., m, m], b [..., m, k]: jaxlib counts m*k*m (left) or m*k*k (right); the
    larger of the two is used so that the estimate never falls below jaxlib's."""
    m, k = avals[1].shape[-2:]
    return max(1, m * k * max(m, k)) * _scale(avals[1].dtype)


def _lu_cost(avals, params) -> int:
    """getrf on x [..., m, n]: jaxlib counts m*n*min(m, n); max(m, n) bounds it from above."""
    m, n = avals[0].shape[-2:]
    return max(1, m * n * max(m, n)) * _scale(avals[0].dtype)


# The batched LAPACK primitives the project's physics and via-point code use (MJX's
# cho_factor/cho_solve, jnp.linalg.solve), with their cost estimates.
_PRIMITIVES = (
    (jax.lax.linalg.cholesky_p, _cholesky_cost),
    (jax.lax.linalg.triangular_solve_p, _triangular_solve_cost),
    (jax.lax.linalg.lu_p, _lu_cost),
)


def _map_chunks(prim, chunk: int, params: dict, *operands):
    """prim over the leading batch of ``operands`` in chunks of ``chunk`` matrices.

    Operands share their batch dims (all but the last two); so do the results. Full chunks go
    through ``lax.map`` (one LAPACK call each), the remainder through one more call.
    """
    batch_shape = operands[0].shape[:-2]
    size = math.prod(batch_shape)
    flat = [x.reshape((size,) + x.shape[len(batch_shape):]) for x in operands]
    full, rest = divmod(size, chunk)

    def call(*xs):
        out = prim.bind(*xs, **params)
        return list(out) if prim.multiple_results else [out]

    pieces = []
    if full:
        head = [x[: full * chunk].reshape((full, chunk) + x.shape[1:]) for x in flat]
        outs = lax.map(lambda xs: call(*xs), head)
        pieces.append([o.reshape((full * chunk,) + o.shape[2:]) for o in outs])
    if rest:
        pieces.append(call(*[x[full * chunk:] for x in flat]))
    joined = [jax.numpy.concatenate(parts) if len(parts) > 1 else parts[0] for parts in zip(*pieces)]
    return [o.reshape(batch_shape + o.shape[1:]) for o in joined]


def _chunked_rule(prim, original, cost):
    """A CPU lowering of ``prim`` that hands jaxlib at most one inline-sized chunk per call."""

    def rule(ctx, *operands, **params):
        avals = ctx.avals_in
        if not all(isinstance(d, int) for a in avals for d in a.shape):
            return original(ctx, *operands, **params)  # symbolic shapes (jax.export): left alone
        batch = math.prod(avals[0].shape[:-2])
        chunk = max(1, (_INLINE_FLOP - 1) // cost(avals, params))
        if batch <= chunk:
            return original(ctx, *operands, **params)
        # The chunks bind prim again: their lowering lands back here with batch <= chunk.
        lowered = mlir.lower_fun(partial(_map_chunks, prim, chunk, params), multiple_results=True)
        out = lowered(ctx, *operands)
        return out if prim.multiple_results else out[:1]

    rule.original = original
    return rule


def avoid_lapack_deadlock() -> None:
    """Lower batched Cholesky, triangular solve and LU on CPU in inline-sized chunks.

    Call once per process, before the first jitted program that contains them is traced (the
    command-line entry point and scripts do, first thing). Process-wide, idempotent, CPU only:
    GPU lowerings are untouched, and results are bitwise those of jaxlib's unchunked calls.
    """
    # The rule jax registered for CPU (jaxlib's LAPACK call) is wrapped, not replaced, so the
    # chunks still call LAPACK.
    for prim, cost in _PRIMITIVES:
        original = _cpu_rule(prim)
        if original is None or hasattr(original, "original"):
            continue  # no CPU-specific rule to wrap (not LAPACK on this jax), or already wrapped
        mlir.register_lowering(prim, _chunked_rule(prim, original, cost), platform="cpu")


def _cpu_rule(prim):
    """The CPU-specific lowering rule jax has registered for ``prim`` (None if none)."""
    entry = getattr(_mlir_internal, "_platform_specific_lowerings", {}).get("cpu", {}).get(prim)
    return getattr(entry, "rule", None)


def lapack_deadlock_avoided() -> bool:
    """Whether :func:`avoid_lapack_deadlock` is in force in this process (for tests, ``bench``)."""
    return all(hasattr(_cpu_rule(p), "original") for p, _ in _PRIMITIVES)


# Measured on 2 cores (jax 0.10.2, batch 32 of 1 s rollouts, docs/perf.md "CPU batch deadlock"):
# 9,100-9,400 physics steps/s with single-threaded Eigen against 6,500-7,400 with XLA's default,
# bitwise the same results. MJX's matrix products are small; threading them only adds contention.
_EIGEN_FLAG = "--xla_cpu_multi_thread_eigen=false"
# On the GPU, XLA's scatter-adds and some reductions use atomics, so identical trials gave
# distances 0.15858-0.15924 m in one paper run and a resumed run could not end as an uninterrupted
# one. With this flag XLA:GPU picks deterministic kernels; XLA:CPU knows the flag and ignores it.
# It is on by default although it costs 77% per update on one H100 (paper settings, chunks 1: 6.77 s
# against 3.82 s; scripts/gpu_probe.py, docs/perf.md): the same seed must give the same result, on
# a resume too. A user who trades that for speed sets XLA_FLAGS=--xla_gpu_deterministic_ops=false.
_DETERMINISTIC_GPU_FLAG = "--xla_gpu_deterministic_ops=true"


def configure() -> None:
    """XLA set-up for a process that runs MJX batches: call once, first thing, at entry points.

    1. :func:`avoid_lapack_deadlock` (any batch on CPU, bitwise the same results).
    2. ``--xla_cpu_multi_thread_eigen=false`` appended to ``XLA_FLAGS`` unless the variable already
       names that flag (the user's choice wins), because it is faster here (see above).
    3. ``--xla_gpu_deterministic_ops=true`` likewise (the same answer on every GPU run; see above).

    XLA reads the flags when a backend starts, so this must run before the first computation; once a
    backend is up the flags are left alone.
    """
    avoid_lapack_deadlock()
    if _backend_started():
        return
    flags = os.environ.get("XLA_FLAGS", "")
    for flag in (_EIGEN_FLAG, _DETERMINISTIC_GPU_FLAG):
        if flag.split("=")[0] not in flags:
            flags = f"{flags} {flag}".strip()
    os.environ["XLA_FLAGS"] = flags


def _backend_started() -> bool:
    from jax._src import xla_bridge

    return xla_bridge.backends_are_initialized()
