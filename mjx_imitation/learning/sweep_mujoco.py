"""The learning update on the MuJoCo C engine (``engine: mujoco``).

The same :class:`mjx_imitation.learning.sweep.Learner` as the MJX update, in three jitted steps
around the engine:

  theta [R, P], keys [R] --ask (jit, vmap over runs)--> thetas [R, M + 1, P], signs [R, M, P]
    --per chunk of trials: servo commands (jit, rollout.commands_for: the MJX rollout's own)
      --> MujocoEngine.play (mujoco.rollout, one thread per core) --> Observation
      --> TrialResult (jit, evaluation.summarize_trial: the MJX trial's own reduction)-->
    results [R, M + 1] --tell (jit, vmap over runs)--> theta [R, P], UpdateMetrics [R]

Every run's M + 1 trials of an update go to the engine together (R x (M + 1) trials), cut into
chunks of at most ``engine_memory_gb`` of trajectories. The jitted steps see arrays of one fixed
chunk shape (the last chunk is padded with copies of its last trial for them, never for the
physics), so a launch compiles each once.
"""

from __future__ import annotations

import math

import jax
import jax.numpy as jnp
import numpy as np

from mjx_imitation import engine_mujoco, evaluation, rollout
from mjx_imitation.config import TrainConfig
from mjx_imitation.learning import randomize, servo_limits, sweep
from mjx_imitation.similarity import kinds as similarity_kinds


# Trials per block of the summary step (see MujocoUpdate.__init__).
SUMMARY_BLOCK = 16


class MujocoUpdate:
    """``update(state, run_params, keys[R]) -> (state, UpdateMetrics)``, as sweep.make_update's,
    with the trials played in MuJoCo C. ``len(update.program)``: the jitted steps compiled so far.
    ``update.on(placement)`` is the update itself (the C engine uses the host's cores, not JAX
    devices). Close it to stop the engine's threads."""

    def __init__(self, model, layout: sweep.ParameterLayout, spec: rollout.RolloutSpec, target_phi,
                 cfg: TrainConfig, num_policies: int | None = None, *, eta_deg: float | None = None,
                 threads: int = 0, memory_bytes: int = engine_mujoco.DEFAULT_MEMORY_BYTES, kinds=None):
        limits = servo_limits.limits_of(model)
        measured = similarity_kinds.kinds_of(kinds)  # the similarity kinds measured (sweep.make_learner)
        self.learner = sweep.make_learner(layout, cfg, num_policies, eta_deg=eta_deg, limits=limits,
                                          kinds=measured)
        self.engine = engine_mujoco.MujocoEngine(model, spec, threads=threads, memory_bytes=memory_bytes)
        target = jnp.asarray(target_phi, jnp.float32)
        kind, frames, dt = cfg.evaluation.similarity, cfg.evaluation.similarity_frames, spec.control_dt
        self._ask = jax.jit(jax.vmap(self.learner.ask))
        self._conditions = (jax.jit(jax.vmap(self.learner.conditions)) if cfg.randomize.enabled
                            else lambda keys: None)
        self._tell = jax.jit(jax.vmap(self.learner.tell))
        self._commands = jax.jit(jax.vmap(lambda th: rollout.commands_for(layout.viaset(th), spec)))
        # A trial's summary must not depend on how many trials share its batch (XLA:CPU may reduce
        # a [N, ...] batch in an order that depends on N, changing the last bit of S_m), so the
        # summaries are computed in blocks of SUMMARY_BLOCK trials, one compiled block body for
        # every chunk size: bitwise the same for any engine_memory_gb.
        one_block = jax.vmap(lambda traj: evaluation.summarize_trial(traj, target, dt, kind, frames, measured))
        self._summarize = jax.jit(lambda blocks: jax.lax.map(one_block, blocks))
        self.program = self
        self._calls = 0
        # the jitted steps, each compiled by the first call (every call sees the same shapes)
        self._steps = 4 + int(cfg.randomize.enabled)  # ask, (conditions,) commands, summarize, tell

    def __len__(self) -> int:
        return self._steps if self._calls else 0

    def on(self, placement):
        del placement
        return self

    def close(self) -> None:
        self.engine.close()

    def __enter__(self):
        return self

    def __exit__(self, *exc):
        self.close()

    def evaluate(self, thetas, conditions: randomize.TrialConditions | None = None) -> evaluation.TrialResult:
        """Play parameter vectors thetas [N, P] (rad) and evaluate them: TrialResult of [N].
        conditions: [N] the robot each plays under (randomize.draw), or None: the nominal one."""
        thetas = np.asarray(thetas, np.float32)
        if conditions is not None:
            conditions = randomize.TrialConditions(*(np.asarray(a) for a in conditions))
        n = len(thetas)
        count = max(1, math.ceil(n / self.engine.chunk))
        size = math.ceil(n / count)  # balanced chunks: at most count - 1 padded rows in all
        parts = []
        for lo in range(0, n, size):
            real = min(size, n - lo)
            chunk = _pad(thetas[lo:lo + real], size)
            start, commands = jax.device_get(self._commands(chunk))
            start, commands = start[:real], commands[:real]
            if conditions is None:
                obs = self.engine.play(start, commands)
            else:
                c = randomize.TrialConditions(*(a[lo:lo + real] for a in conditions))
                obs = self.engine.play(start + c.noise, randomize.delayed_np(start, commands, c.delay_ticks),
                                       scales=(c.friction, c.gain, c.mass))
            parts.append(self._summaries(obs, real, size))
        return jax.tree_util.tree_map(lambda *xs: np.concatenate(xs), *parts)

    def _summaries(self, obs: engine_mujoco.Observation, real: int, size: int) -> evaluation.TrialResult:
        """TrialResult [real] of a chunk's observation, summarised in [blocks, SUMMARY_BLOCK] rows
        (padded with copies of the last trial; one shape per launch)."""
        blocks = -(-size // SUMMARY_BLOCK)
        traj = rollout.Trajectory(*(_pad(np.asarray(getattr(obs, f)), blocks * SUMMARY_BLOCK)
                                    .reshape(blocks, SUMMARY_BLOCK, *np.shape(getattr(obs, f))[1:])
                                    for f in rollout.Trajectory._fields))
        return jax.tree_util.tree_map(lambda a: np.asarray(a).reshape(blocks * SUMMARY_BLOCK, *a.shape[2:])[:real],
                                      self._summarize(traj))

    def __call__(self, state: sweep.RunState, params: sweep.RunParams, keys):
        thetas, signs = self._ask(jnp.asarray(state.theta), jnp.asarray(keys))
        R, K, P = thetas.shape
        conditions = self._conditions(jnp.asarray(keys))
        if conditions is not None:
            conditions = jax.tree_util.tree_map(lambda a: np.asarray(a).reshape(R * K, *a.shape[2:]), conditions)
        results = self.evaluate(np.asarray(thetas).reshape(R * K, P), conditions)
        results = jax.tree_util.tree_map(lambda a: a.reshape(R, K), results)
        theta, cumulative, metrics = self._tell(jnp.asarray(state.theta), jnp.asarray(state.cumulative_falls),
                                                params, signs, results)
        self._calls += 1
        return (sweep.RunState(np.asarray(theta), np.asarray(cumulative)),
                jax.tree_util.tree_map(np.asarray, metrics))


def _pad(a: np.ndarray, size: int) -> np.ndarray:
    """a with its leading axis padded to ``size`` rows by copies of its last row."""
    if len(a) == size:
        return a
    return np.concatenate([a, np.repeat(a[-1:], size - len(a), axis=0)])
