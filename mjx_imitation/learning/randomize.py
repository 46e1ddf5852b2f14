"""Domain randomisation while learning: each perturbed trial of an update under its own condition.

With ``randomize.enabled`` (the config's ``randomize:`` section, :class:`mjx_imitation.config.RandomizeConfig`)
every one of the M perturbed trials of an update plays a robot drawn from the run's key:

* sliding friction, servo gain (kp and kv) and every body's mass and inertia, each scaled by a
  factor uniform in its ``[low, high]``;
* a control delay, an integer number of servo updates uniform in ``delay_ticks: [low, high]``
  (each command reaches the servo that many updates late, the start pose held meanwhile);
* normal noise of ``initial_noise_deg`` on the start's joint angles.

The current via-points' own trial (index 0, the curves' metrics) plays the nominal robot, so the
learning curves of randomised and plain runs measure the same thing. The draws come from
``fold_in(key, RANDOMIZE_STREAM)`` of the update's run key, a stream the perturbations do not use:
a run draws the same conditions on either engine, on any device count, and after a resume. These
are the kinds of variation of the robustness set (:mod:`mjx_imitation.robustness`), which judges
the learned walks over a fixed grid of them.
"""

from __future__ import annotations

import math
from typing import NamedTuple

import jax
import jax.numpy as jnp
import numpy as np

RANDOMIZE_STREAM = 0x52414E44  # fold_in tag of the condition draws ("RAND")


class TrialConditions(NamedTuple):
    """The conditions of N trials: friction, gain, mass [N] (scales), delay_ticks [N] (int32,
    servo updates), noise [N, J] (rad, added to the start's joint angles)."""

    friction: jax.Array
    gain: jax.Array
    mass: jax.Array
    delay_ticks: jax.Array
    noise: jax.Array


def draw(key, rcfg, count: int, num_joints: int) -> TrialConditions:
    """[count] conditions from ``key`` under the ranges of ``rcfg`` (a RandomizeConfig); the first
    (the current via-points' own trial) is the nominal robot. Pure; vmap over keys."""
    kf, kg, km, kd, kn = jax.random.split(jax.random.fold_in(key, RANDOMIZE_STREAM), 5)
    nominal = jnp.arange(count) == 0

    def scale(k, bounds):
        lo, hi = (float(b) for b in bounds)
        return jnp.where(nominal, 1.0, jax.random.uniform(k, (count,), jnp.float32, lo, hi))

    lo, hi = (int(d) for d in rcfg.delay_ticks)
    delay = jnp.where(nominal, 0, jax.random.randint(kd, (count,), lo, hi + 1)).astype(jnp.int32)
    sigma = math.radians(rcfg.initial_noise_deg)
    noise = jax.random.normal(kn, (count, num_joints), jnp.float32) * sigma
    noise = jnp.where(nominal[:, None], 0.0, noise)
    return TrialConditions(scale(kf, rcfg.friction), scale(kg, rcfg.gain), scale(km, rcfg.mass), delay, noise)


def delayed(start, commands, ticks):
    """commands [T, J] reaching the servo ``ticks`` updates late (a traced int), the start pose
    [J] held meanwhile: jnp, as robustness.delayed is numpy."""
    steps = jnp.arange(commands.shape[0]) - ticks
    late = commands[jnp.clip(steps, 0, commands.shape[0] - 1)]
    return jnp.where((steps < 0)[:, None], start[None], late)


def delayed_np(starts: np.ndarray, commands: np.ndarray, ticks: np.ndarray) -> np.ndarray:
    """:func:`delayed` of N trials at once in numpy: starts [N, J], commands [N, T, J], ticks [N]."""
    T = commands.shape[1]
    steps = np.arange(T)[None] - np.asarray(ticks, np.int64)[:, None]  # [N, T]
    late = np.take_along_axis(commands, np.clip(steps, 0, T - 1)[..., None], axis=1)
    return np.where((steps < 0)[..., None], starts[:, None], late)
