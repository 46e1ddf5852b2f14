"""The learning program: every run of a w_S sweep updated at once, as one batched MJX program.

Shapes are static (runs R, policies M, learned parameters P, trial length T); the hyperparameters
that differ between runs (w_S, the fall-penalty switch, PRNG keys) are arrays with a leading run
axis, so the paper's sweep (11 weights x 5 runs + 5 baseline runs) is ``jax.vmap`` over runs of
``jax.vmap`` over the M + 1 trials of an update (the M perturbed sets and the current one), i.e.
R x (M + 1) rollouts in one call.

Names: :class:`ParameterLayout` maps the flat Kohl & Stone vector theta [P] to via-point angles;
:class:`Runs` describes the runs; :func:`make_update` builds the jitted update.

Several devices (``devices: N|all``): ``make_update(..., placement=...)`` shards the run axis over a
mesh (:mod:`mjx_imitation.devices`); each device runs the same vmap over its share of the runs,
every run's M + 1 trials on one device.
"""

from __future__ import annotations

import dataclasses
import math
from typing import NamedTuple

import jax
import jax.numpy as jnp
import numpy as np

from mjx_imitation import evaluation, policy_gradient, robot, rollout, viapoints
from mjx_imitation.config import TrainConfig
from mjx_imitation.errors import ConfigError


@dataclasses.dataclass(frozen=True, eq=False)
class ParameterLayout:
    """Which via-point angles are learned.

    base_angles: [K, J] the motion's angles (rad); parameters overwrite some of them.
    viapoint_index, joint_index: [P] where parameter p lives.
    lower, upper: [P] joint limits (rad).
    names: [P] "v03.left_knee_pitch".
    """

    base: viapoints.ViaPointSet
    viapoint_index: np.ndarray
    joint_index: np.ndarray
    lower: np.ndarray
    upper: np.ndarray
    names: tuple

    @classmethod
    def of(cls, motion: viapoints.ViaPointSet, model, listed_joints, joints=(), viapoint_ids=()):
        """Learned = ``joints`` (default: the joints the motion file lists) x ``viapoint_ids``."""
        joints = tuple(joints) or tuple(listed_joints)
        K = motion.num_viapoints
        vids = tuple(viapoint_ids) or tuple(range(K))
        for v in vids:
            if v >= K:
                raise ConfigError(f"learning.viapoints: index {v} out of range, the motion has {K} via-points")
        jidx = [robot.JOINT_NAMES.index(j) for j in joints]
        vk, jj = np.meshgrid(np.asarray(vids), np.asarray(jidx), indexing="ij")
        vk, jj = vk.ravel(), jj.ravel()
        lo = np.array([model.jnt_range[model.joint(robot.JOINT_NAMES[j]).id][0] for j in jj])
        hi = np.array([model.jnt_range[model.joint(robot.JOINT_NAMES[j]).id][1] for j in jj])
        names = tuple(f"v{k:02d}.{robot.JOINT_NAMES[j]}" for k, j in zip(vk, jj))
        return cls(motion, vk.astype(np.int32), jj.astype(np.int32), lo, hi, names)

    @property
    def size(self) -> int:
        return int(self.viapoint_index.size)

    def theta0(self) -> np.ndarray:
        return np.asarray(self.base.angles)[self.viapoint_index, self.joint_index]

    def viaset(self, theta) -> viapoints.ViaPointSet:
        """The via-point set for parameters theta [P] (jnp; vmappable)."""
        angles = jnp.asarray(self.base.angles, jnp.float32).at[self.viapoint_index, self.joint_index].set(theta)
        return dataclasses.replace(
            self.base, times=jnp.asarray(self.base.times, jnp.float32), angles=angles,
            period=None if self.base.period is None else jnp.asarray(self.base.period, jnp.float32),
        )

    def angles_of(self, theta) -> np.ndarray:
        """[K, J] angles (rad, numpy) for parameters theta [P]."""
        out = np.array(self.base.angles, dtype=np.float64)
        out[self.viapoint_index, self.joint_index] = np.asarray(theta, dtype=np.float64)
        return out


@dataclasses.dataclass(frozen=True)
class Runs:
    """The runs of a sweep, in order: for each w_S, runs_per_weight seeds; then the baseline.

    labels: group label per run ("w_S=0.6" or "baseline"); w_s: [R] the w_S used while learning
    (0 for the baseline); seed: [R] run index within its group; baseline: [R] bool.
    """

    labels: tuple
    w_s: np.ndarray
    seed: np.ndarray
    baseline: np.ndarray

    @classmethod
    def of(cls, cfg: TrainConfig) -> "Runs":
        labels, w, seeds, base = [], [], [], []
        for ws in cfg.sweep.w_s:
            for s in range(cfg.sweep.runs_per_weight):
                labels.append(group_label(ws)); w.append(float(ws)); seeds.append(s); base.append(False)
        if cfg.sweep.baseline:
            for s in range(cfg.sweep.runs_per_weight):
                labels.append("baseline"); w.append(0.0); seeds.append(s); base.append(True)
        return cls(tuple(labels), np.asarray(w, np.float32), np.asarray(seeds, np.int32), np.asarray(base))

    @property
    def count(self) -> int:
        return len(self.labels)

    def groups(self) -> list[str]:
        out = []
        for lab in self.labels:
            if lab not in out:
                out.append(lab)
        return out


def group_label(w_s: float) -> str:
    return f"w_S={w_s:.1f}" if abs(w_s * 10 - round(w_s * 10)) < 1e-9 else f"w_S={w_s:g}"


class UpdateMetrics(NamedTuple):
    """Per run [R], for one update: the current via-points' own trial, and the M trials."""

    distance: jax.Array
    similarity: jax.Array
    e_m: jax.Array
    e_l: jax.Array
    fell: jax.Array
    trials_distance: jax.Array
    trials_similarity: jax.Array
    trials_e_m: jax.Array
    trials_e_l: jax.Array
    trials_falls: jax.Array
    cumulative_falls: jax.Array


class RunState(NamedTuple):
    """The learning state of every run: theta [R, P] (rad), cumulative_falls [R] (trials fallen)."""

    theta: jax.Array
    cumulative_falls: jax.Array


def run_keys(seed: int, runs: Runs, phase: int, update: int):
    """[R] PRNG keys for one update: a pure function of (seed, run, phase, update index), so a
    resumed run draws exactly what the uninterrupted one would."""
    base = jax.random.PRNGKey(seed)
    per_run = jax.vmap(lambda r: jax.random.fold_in(jax.random.fold_in(base, r), phase))(
        jnp.arange(runs.count)
    )
    return jax.vmap(lambda k: jax.random.fold_in(k, update))(per_run)


def make_update(mx, statics, layout: ParameterLayout, spec: rollout.RolloutSpec, target_phi,
                cfg: TrainConfig, num_policies: int | None = None, *, placement=None):
    """Build ``update(state, w_s[R], penalty_on[R], keys[R]) -> (state, UpdateMetrics)`` (jitted).

    penalty_on: 1.0 to subtract the fall penalty from E_L, 0.0 not to (the baseline's fit).
    num_policies: M (default cfg.learning.num_policies; the baseline's fit uses its own).
    placement: a :class:`mjx_imitation.devices.Placement` to shard the runs over several devices
      (None, the default: one device, plain ``jax.jit``). Sharded, the update takes host or device
      arrays with any number of runs R, pads R to a multiple of the device count with copies of the
      last run, runs each device's runs with ``shard_map`` (every run's M + 1 trials on one device,
      no cross-device reduction) and returns numpy arrays with the R runs (the padding dropped).
    """
    L, E = cfg.learning, cfg.evaluation
    M = num_policies or L.num_policies
    eps = math.radians(L.epsilon_deg)
    eta = math.radians(L.eta_deg)
    pg_params = policy_gradient.KohlStoneParams(
        epsilon=jnp.float32(eps), eta=jnp.float32(eta),
        lower=jnp.asarray(layout.lower, jnp.float32), upper=jnp.asarray(layout.upper, jnp.float32),
    )
    target = jnp.asarray(target_phi, jnp.float32)
    rule = L.step_rule

    def trial(theta):
        return evaluation.trial(mx, statics, layout.viaset(theta), spec, target)

    trials = jax.vmap(trial)  # over the M + 1 parameter vectors of one run

    def run_update(theta, cumulative_falls, w_s, penalty_on, key):
        state = policy_gradient.KohlStoneState(theta)
        candidates, signs = policy_gradient.ask(key, state, pg_params, M)
        results = trials(jnp.concatenate([theta[None], candidates], axis=0))
        eval_params = evaluation.EvaluationParams(
            distance_scale_m=jnp.float32(E.distance_scale_m),
            fall_penalty=penalty_on * E.fall_penalty,
            fall_penalty_m=jnp.float32(E.fall_penalty_m),
        )
        e_l = evaluation.learning_evaluation(results, w_s, eval_params)
        e_m = evaluation.motion_evaluation(results, eval_params)
        new_state, _ = policy_gradient.tell(state, signs, e_l[1:], pg_params, rule)
        falls = jnp.sum(results.fell[1:].astype(jnp.int32))
        cumulative = cumulative_falls + falls
        metrics = UpdateMetrics(
            distance=results.distance[0], similarity=results.similarity[0], e_m=e_m[0], e_l=e_l[0],
            fell=results.fell[0],
            trials_distance=jnp.mean(results.distance[1:]),
            trials_similarity=jnp.mean(results.similarity[1:]),
            trials_e_m=jnp.mean(e_m[1:]), trials_e_l=jnp.mean(e_l[1:]), trials_falls=falls,
            cumulative_falls=cumulative,
        )
        return new_state.theta, cumulative, metrics

    batched = jax.vmap(run_update)  # over runs

    if placement is not None:
        sharded = placement.shard_runs(batched)

        def sharded_update(state: RunState, w_s, penalty_on, keys):
            theta, cumulative, metrics = sharded(state.theta, state.cumulative_falls, w_s, penalty_on, keys)
            return RunState(theta, cumulative), metrics

        sharded_update.placement = placement
        return sharded_update

    @jax.jit
    def update(state: RunState, w_s, penalty_on, keys):
        theta, cumulative, metrics = batched(state.theta, state.cumulative_falls, w_s, penalty_on, keys)
        return RunState(theta, cumulative), metrics

    return update
