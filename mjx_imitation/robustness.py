"""A walk's outcome as a distribution: one via-point set replayed over a declared set of conditions.

A learned walk near a fall can turn on the last bits of its angles, so a single trial says little.
The robustness set (the config's ``robustness:`` section, :class:`mjx_imitation.config.RobustnessConfig`)
replays a walk under every combination of

* floor and sole sliding friction x 0.8 / 1 / 1.2,
* servo gain (kp and kv) x 0.8 / 1 / 1.2,
* every body's mass and inertia x 0.9 / 1.1,
* a control delay of 0 or 1 servo ticks (each command reaches the servo one update late),

36 conditions by default, each also starting from the walk's first pose with its own small noise
on the joint angles (normal, ``initial_noise_deg``, drawn from ``seed`` and the condition's index,
so the set is the same for every walk and every engine). :func:`replay` reports every condition's
fall and distance, the fall fraction and the distance's mean with its standard error, on MuJoCo C
(the training engine's trial, :mod:`mjx_imitation.engine_mujoco`) or MJX (one vmapped program).
"""

from __future__ import annotations

import dataclasses
import itertools
import math
from typing import NamedTuple

import numpy as np

from mjx_imitation import engine_mujoco, playback, robot, rollout


@dataclasses.dataclass(frozen=True)
class Condition:
    """One condition of the set: model scales, a delay (servo ticks) and the start's noise [J] (rad)."""

    friction: float
    gain: float
    mass: float
    delay_ticks: int
    noise: np.ndarray


def conditions(rcfg) -> list[Condition]:
    """The set's conditions, in a fixed order (friction, gain, mass, delay: the last varies fastest)."""
    out = []
    combos = itertools.product(rcfg.friction, rcfg.gain, rcfg.mass, rcfg.delay_ticks)
    for i, (f, g, m, d) in enumerate(combos):
        rng = np.random.default_rng([int(rcfg.seed), i])
        noise = rng.normal(0.0, math.radians(rcfg.initial_noise_deg), robot.NUM_ACTUATED)
        out.append(Condition(float(f), float(g), float(m), int(d), noise))
    return out


def condition_model(physics: robot.PhysicsConfig, c: Condition):
    """The robot compiled with the run's physics and the condition's friction, gain and mass.

    The masses and inertias are scaled in the compiled model, as MJX's rollout.scaled_model does;
    constants MuJoCo derives from them at compile time (subtree masses, the inverse weights that
    scale contact softness) keep their nominal values on both engines."""
    model = robot.load_model(dataclasses.replace(physics, friction_scale=physics.friction_scale * c.friction,
                                                 gain_scale=physics.gain_scale * c.gain))
    model.body_mass[:] *= c.mass
    model.body_inertia[:] *= c.mass
    return model


def delayed(start: np.ndarray, commands: np.ndarray, ticks: int) -> np.ndarray:
    """commands [T, J] reaching the servo ``ticks`` updates late (the start pose held meanwhile)."""
    if ticks <= 0:
        return commands
    head = np.repeat(np.asarray(start)[None], ticks, axis=0)
    return np.concatenate([head, commands[:-ticks]], axis=0)[: len(commands)]


class Replay(NamedTuple):
    """The set's outcome for one walk: per condition [C] its scales, delay, fall and distance (m,
    at the fall or the end); the fall fraction; the distance's mean and standard error (m)."""

    seconds: float
    engine: str
    friction: np.ndarray
    gain: np.ndarray
    mass: np.ndarray
    delay_ticks: np.ndarray
    fell: np.ndarray
    distance: np.ndarray

    @property
    def fall_fraction(self) -> float:
        return float(np.mean(self.fell))

    @property
    def fall_fraction_se(self) -> float:
        p, n = self.fall_fraction, len(self.fell)
        return math.sqrt(p * (1 - p) / n) if n > 1 else float("nan")

    @property
    def distance_mean(self) -> float:
        return float(np.mean(self.distance))

    @property
    def distance_se(self) -> float:
        n = len(self.distance)
        return float(np.std(self.distance, ddof=1) / math.sqrt(n)) if n > 1 else float("nan")

    def to_json(self) -> dict:
        """``metadata.robustness`` of an export, the report's and the viewer's figures."""
        return {
            "seconds": round(self.seconds, 6), "engine": self.engine, "conditions": int(len(self.fell)),
            "friction_scale": self.friction.tolist(), "gain_scale": self.gain.tolist(),
            "mass_scale": self.mass.tolist(), "delay_ticks": self.delay_ticks.astype(int).tolist(),
            "fell": [bool(f) for f in self.fell], "distance_m": [round(float(d), 6) for d in self.distance],
            "fall_fraction": round(self.fall_fraction, 6),
            "fall_fraction_se": round(self.fall_fraction_se, 6),
            "distance_mean_m": round(self.distance_mean, 6), "distance_se_m": round(self.distance_se, 6),
        }

    def summary(self) -> str:
        """``falls in 3 of 36 conditions (8.3% +- 4.6%), D 0.412 +- 0.008 m``."""
        falls = int(np.sum(self.fell))
        return (f"falls in {falls} of {len(self.fell)} conditions ({self.fall_fraction:.1%} +- "
                f"{self.fall_fraction_se:.1%}), D {self.distance_mean:.3f} +- {self.distance_se:.3f} m")


def _outcomes(fell_steps: np.ndarray, distance: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Per trial: whether it fell, and its distance at the fall (or the end). fell_steps [N, T]."""
    fell = fell_steps.any(axis=1)
    end = np.where(fell, np.argmax(fell_steps, axis=1), fell_steps.shape[1] - 1)
    return fell, distance[np.arange(len(end)), end]


def _inputs(conds, viaset, spec):
    start, commands = rollout.mujoco_commands(viaset, spec)
    starts = np.stack([start + c.noise for c in conds])
    cmds = np.stack([delayed(start, commands, c.delay_ticks) for c in conds])
    return starts, cmds


def _result(conds, spec, engine, fell, distance) -> Replay:
    col = lambda name: np.asarray([getattr(c, name) for c in conds])
    return Replay(spec.seconds, engine, col("friction"), col("gain"), col("mass"), col("delay_ticks"),
                  np.asarray(fell, bool), np.asarray(distance, np.float64))


def replay_many(physics: robot.PhysicsConfig, viasets, seconds: float, rcfg, threads: int = 0,
                memory_bytes: int = engine_mujoco.DEFAULT_MEMORY_BYTES) -> list[Replay]:
    """:func:`replay` of several via-point sets on MuJoCo C, all their trials in one engine call."""
    conds = conditions(rcfg)
    spec = rollout.RolloutSpec.from_seconds(seconds, physics)
    inputs = [_inputs(conds, v, spec) for v in viasets]
    if not inputs:
        return []
    starts = np.concatenate([i[0] for i in inputs])
    cmds = np.concatenate([i[1] for i in inputs])
    models = [condition_model(physics, c) for c in conds]
    with engine_mujoco.MujocoEngine(models, spec, threads=threads, memory_bytes=memory_bytes) as eng:
        obs = eng.play(starts, cmds, np.tile(np.arange(len(conds)), len(inputs)))
    fell, distance = _outcomes(obs.fell, obs.distance)
    C = len(conds)
    return [_result(conds, spec, "mujoco", fell[k * C:(k + 1) * C], distance[k * C:(k + 1) * C])
            for k in range(len(inputs))]


def replay(physics: robot.PhysicsConfig, viaset, seconds: float, rcfg, engine: str = "mujoco",
           threads: int = 0, memory_bytes: int = engine_mujoco.DEFAULT_MEMORY_BYTES) -> Replay:
    """Play ``viaset`` for ``seconds`` under every condition of the set ``rcfg`` on ``engine``
    ("mujoco" or "mjx")."""
    if engine == "mujoco":
        return replay_many(physics, [viaset], seconds, rcfg, threads, memory_bytes)[0]
    if engine != "mjx":
        raise ValueError(f"engine must be 'mjx' or 'mujoco', got {engine!r}")
    conds = conditions(rcfg)
    spec = rollout.RolloutSpec.from_seconds(seconds, physics)
    starts, cmds = _inputs(conds, viaset, spec)
    fell, distance = _replay_mjx(physics, conds, starts, cmds, spec)
    return _result(conds, spec, "mjx", fell, distance)


def _replay_mjx(physics, conds, starts, cmds, spec):
    """The set in MJX: one vmapped program over the conditions (rollout.play_commands on
    rollout.scaled_model)."""
    import jax
    import jax.numpy as jnp

    from mjx_imitation._mjx import mjx

    model = robot.load_model(physics)
    mx, statics = mjx.put_model(model), rollout.RobotStatics.of(model)
    scales = {k: jnp.asarray([getattr(c, k) for c in conds], jnp.float32) for k in ("friction", "gain", "mass")}

    def one(start, commands, f, g, m):
        traj = rollout.play_commands(rollout.scaled_model(mx, f, g, m), statics, start, commands, spec)
        return traj.fell, traj.distance

    fell_steps, distance = jax.device_get(jax.jit(jax.vmap(one))(
        jnp.asarray(starts, jnp.float32), jnp.asarray(cmds, jnp.float32),
        scales["friction"], scales["gain"], scales["mass"]))
    return _outcomes(np.asarray(fell_steps), np.asarray(distance))


def _exported(setup, theta):
    """The via-point set an export of theta [P] (rad) writes (float64, rounded to 1e-6 deg), so
    training's replay, the report, view and export play the same curve."""
    from mjx_imitation.export.viaset import exported_viaset

    return exported_viaset(setup.layout, np.asarray(theta, np.float32), robot.joint_ranges_deg(setup.model))[0]


def run_replays(setup, thetas) -> dict:
    """metrics.json's ``robustness``: every run's final via-points (thetas [R, P] rad, as exported)
    and the stock walk replayed over the config's robustness set on MuJoCo C, for the run's trial
    length: {seconds, conditions, engine, stock: {...}, per_run: {fall_fraction, fall_fraction_se,
    distance_mean_m, distance_se_m: [R]}}."""
    sets = [_exported(setup, t) for t in [setup.layout.theta0(), *np.asarray(thetas)]]
    seconds = playback.default_seconds(setup.walk, setup.cfg.trial.walking_steps)
    reps = replay_many(setup.cfg.physics, sets, seconds, setup.cfg.robustness, setup.cfg.engine_threads,
                       int(setup.cfg.engine_memory_gb * 1024**3))
    fields = {"fall_fraction": "fall_fraction", "fall_fraction_se": "fall_fraction_se",
              "distance_mean_m": "distance_mean", "distance_se_m": "distance_se"}
    stock = reps[0].to_json()
    return {"seconds": stock["seconds"], "conditions": stock["conditions"], "engine": "mujoco",
            "stock": {k: stock[k] for k in fields},
            "per_run": {k: [round(float(getattr(r, a)), 6) for r in reps[1:]] for k, a in fields.items()}}


def replay_theta(setup, theta, engine: str = "mujoco") -> Replay:
    """:func:`replay` of one run's parameters theta [P] (rad) over its config's robustness set, for
    the run's trial length, playing the via-points an export of theta writes."""
    seconds = playback.default_seconds(setup.walk, setup.cfg.trial.walking_steps)
    return replay(setup.cfg.physics, _exported(setup, theta), seconds, setup.cfg.robustness, engine,
                  threads=setup.cfg.engine_threads, memory_bytes=int(setup.cfg.engine_memory_gb * 1024**3))
