"""The trial engines and how a launch picks one (the config's ``engine``).

Two engines play a training update's trials; everything else (perturbations, E_L, E_M, S_m, the
step rules, checkpoints, metrics.json) is one code path
(:class:`mjx_imitation.learning.sweep.Learner`):

* ``mjx``: MJX, every run's M + 1 trials in one batched JAX program (sweep.make_update). Fast on a
  GPU; on a CPU it reaches a few thousand physics steps a second.
* ``mujoco``: MuJoCo C through ``mujoco.rollout`` on one thread per core, between a jitted ask and a
  jitted tell (sweep_mujoco.MujocoUpdate). On a CPU it is the fast one (docs/perf.md).

``auto`` picks ``mjx`` when JAX's default backend is a GPU (or another accelerator) and ``mujoco``
on a CPU.
"""

from __future__ import annotations

import dataclasses

import jax

from mjx_imitation import engine_mujoco

NAMES = ("mjx", "mujoco")


def resolve(name: str) -> tuple[str, str]:
    """(engine, why) for the config's ``engine`` value ("auto", "mjx" or "mujoco")."""
    if name in NAMES:
        return name, "set by the config (engine)"
    backend = jax.default_backend()
    if backend == "cpu":
        return "mujoco", "JAX sees no GPU (engine: auto)"
    return "mjx", f"JAX sees a {backend.upper()} (engine: auto)"


def resolved_config(cfg):
    """cfg with ``engine`` resolved (never "auto"), and the reason."""
    engine, why = resolve(cfg.engine)
    return dataclasses.replace(cfg, engine=engine), why


def describe(cfg, why: str) -> str:
    """The launch line naming the engine, e.g. ``engine: mujoco (MuJoCo C, mujoco.rollout on 2
    threads): JAX sees no GPU (engine: auto)``."""
    if cfg.engine == "mujoco":
        threads = cfg.engine_threads or engine_mujoco.default_threads()
        what = f"MuJoCo C, mujoco.rollout on {threads} thread{'s' if threads != 1 else ''}"
    else:
        device = jax.devices()[0]
        what = f"MJX on {device.platform}:{device.device_kind}"
    return f"engine: {cfg.engine} ({what}): {why}"
