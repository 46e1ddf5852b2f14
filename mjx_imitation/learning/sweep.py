"""The learning program: every run of a w_S sweep updated at once, as one batched MJX program.

Shapes are static (runs R, policies M, learned parameters P, trial length T); the hyperparameters
that differ between runs (w_S, the fall-penalty switch, PRNG keys) are arrays with a leading run
axis, so the paper's sweep (11 weights x 5 runs + 5 baseline runs) is ``jax.vmap`` over runs of
``jax.vmap`` over the M + 1 trials of an update (the M perturbed sets and the current one), i.e.
R x (M + 1) rollouts in one call.

Names: :class:`ParameterLayout` maps the flat Kohl & Stone vector theta [P] to via-point angles;
:class:`Runs` describes the runs; :func:`make_update` builds the jitted update.

Several devices (``devices: N|all``): ``update.on(placement)`` spreads the run axis over
them (:mod:`mjx_imitation.devices`). On any number of devices the runs go in fixed-size chunks
through one compiled vmap over C runs, every run's M + 1 trials on one device, so the results do
not depend on the device count.
"""

from __future__ import annotations

import dataclasses
import math
from typing import NamedTuple

import jax
import jax.numpy as jnp
import numpy as np

from mjx_imitation import devices, evaluation, robot, rollout, viapoints
from mjx_imitation.config import TrainConfig
from mjx_imitation.errors import ConfigError
from mjx_imitation.learning import policy_gradient, randomize, servo_limits
from mjx_imitation.learning.update_metrics import (  # noqa: F401 (re-exported)
    UpdateMetrics, metric_fields, trial_fields,
)
from mjx_imitation.similarity import kinds as similarity_kinds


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

    def theta_of(self, viaset: viapoints.ViaPointSet):
        """The parameters [P] of a via-point set of this layout (jnp; vmappable)."""
        return jnp.asarray(viaset.angles)[self.viapoint_index, self.joint_index]

    def angles_of(self, theta) -> np.ndarray:
        """[K, J] angles (rad, numpy) for parameters theta [P]."""
        out = np.array(self.base.angles, dtype=np.float64)
        out[self.viapoint_index, self.joint_index] = np.asarray(theta, dtype=np.float64)
        return out


@dataclasses.dataclass(frozen=True)
class Runs:
    """The runs of a sweep, in order: for each w_S, runs_per_weight seeds; then the fall-penalty
    controls (``sweep.controls``); then the baseline.

    labels: group label per run ("w_S=0.6", "control w_S=0.6" or "baseline").
    w_s: [R] the similarity weight of E_L while learning (0 for the baseline and the controls).
    w_d: [R] the distance weight of E_L (1 - w_S; a control keeps the w_D of its w_S).
    control_w_s: [R] the w_S a control stands in for (0 for other runs).
    seed: [R] run index within its group; baseline, control: [R] bool.
    """

    labels: tuple
    w_s: np.ndarray
    w_d: np.ndarray
    control_w_s: np.ndarray
    seed: np.ndarray
    baseline: np.ndarray
    control: np.ndarray

    @classmethod
    def of(cls, cfg: TrainConfig) -> "Runs":
        rows = []  # (label, w_s, w_d, control_w_s, seed, baseline, control)
        for ws in cfg.sweep.w_s:
            for s in range(cfg.sweep.runs_per_weight):
                rows.append((group_label(ws), float(ws), 1.0 - float(ws), 0.0, s, False, False))
        for ws in cfg.sweep.controls:  # (the control of w_S = 0 would be w_S = 0 itself)
            for s in range(cfg.sweep.runs_per_weight):
                rows.append((control_label(ws), 0.0, 1.0 - float(ws), float(ws), s, False, True))
        if cfg.sweep.baseline:
            for s in range(cfg.sweep.runs_per_weight):
                rows.append(("baseline", 0.0, 1.0, 0.0, s, True, False))
        cols = list(zip(*rows)) if rows else [()] * 7
        return cls(
            labels=tuple(cols[0]), w_s=np.asarray(cols[1], np.float32), w_d=np.asarray(cols[2], np.float32),
            control_w_s=np.asarray(cols[3], np.float32), seed=np.asarray(cols[4], np.int32),
            baseline=np.asarray(cols[5], bool), control=np.asarray(cols[6], bool),
        )

    @property
    def count(self) -> int:
        return len(self.labels)

    def groups(self) -> list[str]:
        out = []
        for lab in self.labels:
            if lab not in out:
                out.append(lab)
        return out

    def subset(self, rows) -> "Runs":
        rows = np.asarray(rows, int)
        return Runs(tuple(self.labels[i] for i in rows), self.w_s[rows], self.w_d[rows],
                    self.control_w_s[rows], self.seed[rows], self.baseline[rows], self.control[rows])

    def learning_params(self, cfg: TrainConfig) -> "RunParams":
        """The traced E_L weights of every run while learning."""
        return RunParams(
            w_s=jnp.asarray(self.w_s), w_d=jnp.asarray(self.w_d),
            fall_penalty=jnp.full(self.count, cfg.evaluation.fall_penalty, jnp.float32),
            control=jnp.asarray(self.control, jnp.float32), control_w_s=jnp.asarray(self.control_w_s),
        )

    def fit_params(self, cfg: TrainConfig) -> "RunParams":
        """The baseline's fit: E = S_m (w_S = 1, w_D = 0), minus P_L if sweep.baseline_fit_penalty."""
        n = self.count
        penalty = cfg.evaluation.fall_penalty if cfg.sweep.baseline_fit_penalty else 0.0
        return RunParams(
            w_s=jnp.ones(n, jnp.float32), w_d=jnp.zeros(n, jnp.float32),
            fall_penalty=jnp.full(n, penalty, jnp.float32), control=jnp.zeros(n, jnp.float32),
            control_w_s=jnp.zeros(n, jnp.float32),
        )


def group_label(w_s: float) -> str:
    return f"w_S={w_s:.1f}" if abs(w_s * 10 - round(w_s * 10)) < 1e-9 else f"w_S={w_s:g}"


def control_label(w_s: float) -> str:
    return "control " + group_label(w_s)


class RunParams(NamedTuple):
    """Traced per-run constants of E_L (Eq. 11), each [R].

    w_s, w_d: the weights of S_m and D / distance_scale; fall_penalty: P_L; control: 1.0 for a
    fall-penalty control, whose S_m is replaced by what S_m carries of the fall alone;
    control_w_s: the similarity weight that proxy gets (the w_S the control stands in for).
    """

    w_s: jax.Array
    w_d: jax.Array
    fall_penalty: jax.Array
    control: jax.Array
    control_w_s: jax.Array


class RunState(NamedTuple):
    """The learning state of every run: theta [R, P] (rad), cumulative_falls [R] (trials fallen)."""

    theta: jax.Array
    cumulative_falls: jax.Array


FIT_PHASE, LEARN_PHASE = 0, 1  # run_keys' phase: the baseline's fit, the learning updates


def run_keys(seed: int, runs: Runs, phase: int, update: int):
    """[R] PRNG keys for one update: a pure function of (seed, run, phase, update index), so a
    resumed run draws exactly what the uninterrupted one would. phase: FIT_PHASE or LEARN_PHASE."""
    base = jax.random.PRNGKey(seed)
    per_run = jax.vmap(lambda r: jax.random.fold_in(jax.random.fold_in(base, r), phase))(
        jnp.arange(runs.count)
    )
    return jax.vmap(lambda k: jax.random.fold_in(k, update))(per_run)


def _upright_mean_std(values, upright):
    """Mean and standard deviation of values [M] over the upright (non-fallen) trials; NaN if none."""
    w = upright.astype(values.dtype)
    n = jnp.sum(w)
    mean = jnp.sum(values * w) / jnp.maximum(n, 1.0)
    var = jnp.sum(w * (values - mean) ** 2) / jnp.maximum(n - 1.0, 1.0)
    nan = jnp.asarray(jnp.nan, values.dtype)
    return jnp.where(n > 0, mean, nan), jnp.where(n > 1, jnp.sqrt(var), nan)


def _finite_mean(values):
    """Mean over the finite entries of values [P]; NaN if none is finite."""
    finite = jnp.isfinite(values)
    n = jnp.sum(finite)
    return jnp.where(n > 0, jnp.sum(jnp.where(finite, values, 0.0)) / jnp.maximum(n, 1), jnp.nan)


def control_similarity(results: evaluation.TrialResult, frames: str):
    """What S_m carries of the fall alone, for the controls: [M + 1] from trial 0's S_m.

    With S_m over the steps before a fall, S_m does not see the fall: the proxy is the current
    via-points' S_m for every trial (a constant, so only D and P_L rank the trials). With the
    paper-literal mean over all steps, S_m of a fallen trial is about S_upright x (the fraction
    of the trial before the fall), a lying robot scoring about 0: the proxy is that, with
    S_upright taken from the current via-points' own trial.
    """
    s_current = results.similarity[0]
    if frames != "all":
        return jnp.full_like(results.similarity, s_current)
    s_upright = jnp.clip(s_current / jnp.maximum(results.upright_fraction[0], 1e-3), 0.0, 1.0)
    return s_upright * results.upright_fraction


class Learner(NamedTuple):
    """The learning of one run, engine-free, as an ask/tell pair of pure functions (evosax's shape):

    ask(theta [P], key) -> (thetas [M + 1, P], signs [M, P]): the parameters to play this update,
      the current ones first, then the M perturbed ones (Eqs. 8-9).
    tell(theta [P], cumulative_falls, params: RunParams, signs [M, P], results: TrialResult [M + 1])
      -> (theta [P], cumulative_falls, UpdateMetrics): E_L (Eq. 11) or a control's, E_M (Eq. 12),
      the step (Eq. 10 or the configured rule) and the update's metrics.

    conditions(key) -> randomize.TrialConditions of [M + 1], the robot each trial plays under
      (``randomize.enabled``: the perturbed ones drawn, the current one nominal), or None: every
      trial plays the nominal robot.

    What plays ``thetas`` and returns their :class:`~mjx_imitation.evaluation.TrialResult` is the
    engine's concern: MJX inside the same program (:func:`make_update`), or MuJoCo C between a
    jitted ask and a jitted tell (:class:`mjx_imitation.learning.sweep_mujoco.MujocoUpdate`).
    """

    ask: object
    tell: object
    num_policies: int
    conditions: object


def make_learner(layout: ParameterLayout, cfg: TrainConfig, num_policies: int | None = None, *,
                 eta_deg: float | None = None, limits: servo_limits.Limits | None = None,
                 kinds=None) -> Learner:
    """The :class:`Learner` of a config (num_policies: M, default cfg.learning.num_policies;
    eta_deg: the step, default cfg.learning.eta_deg; kinds: the similarity kinds its trials
    measure, default similarity.KINDS as it is now).

    limits: the servo's speed limit and the joint ranges (servo_limits.limits_of); with
    ``learning.servo_limits`` (the default) every perturbed set the learner asks for and every
    step it takes is projected into them (servo_limits.project_toward, from the current
    via-points, which are inside by induction), so each curve learning plays or steps to stays
    inside the limits at every instant. None with ``learning.servo_limits`` is an error.
    """
    L, E = cfg.learning, cfg.evaluation
    M = num_policies or L.num_policies
    eps = math.radians(L.epsilon_deg)
    eta = math.radians(L.eta_deg if not eta_deg else eta_deg)
    pg_params = policy_gradient.KohlStoneParams(
        epsilon=jnp.float32(eps), eta=jnp.float32(eta),
        lower=jnp.asarray(layout.lower, jnp.float32), upper=jnp.asarray(layout.upper, jnp.float32),
        significance_z=jnp.float32(L.significance_z),
    )
    rule, frames = L.step_rule, E.similarity_frames
    measured = similarity_kinds.kinds_of(kinds)
    if L.servo_limits and limits is None:
        raise ValueError("make_learner: learning.servo_limits needs the robot's limits")

    def inside(theta, proposal):
        """The proposal [P] projected into the servo's limits from theta [P] (feasible)."""
        if not L.servo_limits:
            return proposal
        return layout.theta_of(servo_limits.project_toward(layout.viaset(theta), layout.viaset(proposal), limits))

    def ask(theta, key):
        candidates, signs = policy_gradient.ask(key, policy_gradient.KohlStoneState(theta), pg_params, M)
        if L.servo_limits:
            candidates = jax.vmap(lambda c: inside(theta, c))(candidates)
            # The averages group the trials by the perturbation they played: one the projection
            # shortened below half of epsilon counts as none (A0), not as +-epsilon.
            delta = candidates - theta
            signs = jnp.where(jnp.abs(delta) >= 0.5 * pg_params.epsilon, jnp.sign(delta), 0).astype(signs.dtype)
        return jnp.concatenate([theta[None], candidates], axis=0), signs

    def tell(theta, cumulative_falls, params: RunParams, signs, results: evaluation.TrialResult):
        state = policy_gradient.KohlStoneState(theta)
        eval_params = evaluation.EvaluationParams(
            distance_scale_m=jnp.float32(E.distance_scale_m),
            fall_penalty=params.fall_penalty,
            fall_penalty_m=jnp.float32(E.fall_penalty_m),
            graded_fall=jnp.float32(E.fall_term == "graded"),
        )
        is_control = params.control > 0
        s_used = jnp.where(is_control, control_similarity(results, frames), results.similarity)
        w_s_used = jnp.where(is_control, params.control_w_s, params.w_s)
        e_l = evaluation.learning_evaluation(results._replace(similarity=s_used), w_s_used, eval_params,
                                             w_d=params.w_d)
        e_m = evaluation.motion_evaluation(results, eval_params)
        new_state, info = policy_gradient.tell(state, signs, e_l[1:], pg_params, rule)
        new_theta = inside(theta, new_state.theta)
        fell = results.fell[1:]
        falls = jnp.sum(fell.astype(jnp.int32))
        upright = jnp.logical_not(fell)
        step = new_theta - theta  # the step taken, after the projection
        values = {"distance": results.distance[0], "similarity": results.similarity[0]}
        values.update({k.field: results.similarities[k.name][0] for k in measured})
        values.update(
            e_m=e_m[0], e_l=e_l[0], fell=results.fell[0],
            trials_distance=jnp.mean(results.distance[1:]),
            trials_similarity=jnp.mean(results.similarity[1:]),
            trials_e_m=jnp.mean(e_m[1:]), trials_e_l=jnp.mean(e_l[1:]), trials_falls=falls,
            cumulative_falls=cumulative_falls + falls,
            trials_fall_fraction=falls / M,
        )
        for k in measured:
            values[k.upright_field], values[k.upright_field + "_std"] = _upright_mean_std(
                results.similarities[k.name][1:], upright)
        values.update(moved_up=jnp.sum(step > 0), moved_down=jnp.sum(step < 0), stayed=jnp.sum(step == 0),
                      diff_se=_finite_mean(info.averages.diff_se))
        metrics = UpdateMetrics(**{f: values[f] for f in metric_fields(measured)})
        return new_theta, cumulative_falls + falls, metrics

    def conditions(key):
        if not cfg.randomize.enabled:
            return None
        return randomize.draw(key, cfg.randomize, M + 1, robot.NUM_ACTUATED)

    return Learner(ask, tell, M, conditions)


def make_update(mx, statics, layout: ParameterLayout, spec: rollout.RolloutSpec, target_phi,
                cfg: TrainConfig, num_policies: int | None = None, *, eta_deg: float | None = None,
                limits: servo_limits.Limits | None = None, kinds=None):
    """Build the MJX engine's ``update(state, run_params, keys[R]) -> (state, UpdateMetrics)``.

    run_params: a :class:`RunParams` of [R] arrays (Runs.learning_params / Runs.fit_params).
    num_policies: M (default cfg.learning.num_policies; the baseline's fit uses its own).
    eta_deg: the step (default cfg.learning.eta_deg; the baseline's fit may use its own).
    limits: the servo's limits (make_learner). kinds: the similarity kinds measured (make_learner).
    The learner's ask, the M + 1 MJX trials and its tell are one program. The update takes host
    or device arrays with any number of runs R and returns numpy arrays with
    the R runs. The runs go in chunks of C = devices.chunk_size(R, cfg.chunks) through one jitted vmap over C
    runs (every run's M + 1 trials on one device, no cross-device reduction), compiled for each
    device as a one-device program: one chunk after another on one device, n side by side on n
    devices, R padded to whole rounds with copies of the last run. So the results do not depend on
    the device count, bit for bit. The update runs on the default device;
    ``update.on(placement)`` (a :class:`mjx_imitation.devices.Placement`) is the same update on
    other devices, sharing the compiled programs.

    The metrics' current-trial fields are of ``state.theta`` as passed in (before the step); the
    returned state holds the stepped parameters.
    """
    measured = similarity_kinds.kinds_of(kinds)
    learner = make_learner(layout, cfg, num_policies, eta_deg=eta_deg, limits=limits, kinds=measured)
    target = jnp.asarray(target_phi, jnp.float32)
    kind, frames = cfg.evaluation.similarity, cfg.evaluation.similarity_frames

    def trial(theta, condition):
        if condition is None:
            return evaluation.trial(mx, statics, layout.viaset(theta), spec, target, kind, frames, measured)
        start, commands = rollout.commands_for(layout.viaset(theta), spec)
        model = rollout.scaled_model(mx, condition.friction, condition.gain, condition.mass)
        traj = rollout.play_commands(model, statics, start + condition.noise,
                                     randomize.delayed(start, commands, condition.delay_ticks), spec)
        return evaluation.summarize_trial(traj, target, spec.control_dt, kind, frames, measured)

    trials = jax.vmap(trial)  # over the M + 1 parameter vectors (and conditions) of one run

    def run_update(theta, cumulative_falls, params: RunParams, key):
        thetas, signs = learner.ask(theta, key)
        return learner.tell(theta, cumulative_falls, params, signs, trials(thetas, learner.conditions(key)))

    # Over the C runs of one chunk: one jitted program, compiled per device, through which every run
    # goes on one device or many, so its arithmetic does not depend on the device count.
    return _bound_update(devices.ChunkProgram(jax.vmap(run_update), chunks=cfg.chunks), None)


def _bound_update(program, placement):
    """The update of ``program`` (a devices.ChunkProgram) on ``placement``; ``update.on(other)`` is the
    same program on other devices (sharing its compilations)."""

    def update(state: RunState, params: RunParams, keys):
        theta, cumulative, metrics = program(placement, state.theta, state.cumulative_falls, params, keys)
        return RunState(theta, cumulative), metrics

    update.program = program
    update.on = lambda other: _bound_update(program, other)
    return update
