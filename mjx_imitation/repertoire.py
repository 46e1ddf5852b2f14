"""The robot's repertoire as segmentation modules, recorded by playing each via-point file in
MuJoCo C.

A module is the robot's link postures (Eq. 1, the same 11-link table as the human's) over one
steady cycle of a loop motion (periodic modules: walk, waves) or over the whole of a non-periodic
motion (stand, bow), stacked and padded into a :class:`Repertoire` pytree that the jitted core
(:mod:`mjx_imitation.segmentation.core`) takes as an argument. Built in numpy / MuJoCo C, outside
jit.
"""

from __future__ import annotations

import dataclasses
from typing import Any, Sequence

import jax
import jax.numpy as jnp
import numpy as np

from mjx_imitation import skeleton
from mjx_imitation.errors import ConfigError

__all__ = ["Repertoire", "build_repertoire"]


@dataclasses.dataclass(frozen=True, eq=False)
class Repertoire:
    """The robot's motion modules, stacked and padded (a pytree: vmap/jit friendly).

    Periodic and non-periodic modules are kept in two stacks (they are compared differently);
    ``names`` gives the order of the modules in every per-module output, and ``cyc_index`` /
    ``mot_index`` map the entries of each stack to positions in ``names``.

    Array fields (leaves):
      cyc_phi: [Mp, Lp, 11, 3] one robot cycle of each periodic module, frame k at robot time
        k P / cyc_len (padding beyond cyc_len); cyc_len: [Mp] int; cyc_period_s: [Mp] P (s);
        cyc_sigma: [Mp, 11] per-link RMS deviation over the cycle.
      mot_phi: [Ma, La, 11, 3] each non-periodic module's whole motion at ``robot_rate_hz``;
        mot_len: [Ma] int; mot_duration_s: [Ma] (s); mot_sigma: [Ma, 11].
    Static fields (pytree metadata): names (all modules, in output order), periodic (bool per
    name), cyc_index / mot_index (position in ``names`` of each stack entry), robot_rate_hz,
    motions (the motion each module performs, the label it gives: its via-point file's
    ``motion`` key, else its name; several modules may be styles of one motion, e.g.
    wave_right and wave_right_sweep both perform wave_right; empty: the names).
    """

    cyc_phi: Any
    cyc_len: Any
    cyc_period_s: Any
    cyc_sigma: Any
    mot_phi: Any
    mot_len: Any
    mot_duration_s: Any
    mot_sigma: Any
    names: tuple[str, ...] = ()
    periodic: tuple[bool, ...] = ()
    cyc_index: tuple[int, ...] = ()
    mot_index: tuple[int, ...] = ()
    robot_rate_hz: float = 50.0
    motions: tuple[str, ...] = ()

    @property
    def num_modules(self) -> int:
        return len(self.names)

    @property
    def module_motions(self) -> tuple[str, ...]:
        """The motion (label) of every module, in ``names`` order."""
        return tuple(self.motions) if self.motions else tuple(self.names)

    @property
    def motion_names(self) -> tuple[str, ...]:
        """The distinct motions (labels), in the order of their first module."""
        return tuple(dict.fromkeys(self.module_motions))

    def period_of(self, name: str) -> float | None:
        """P (s) of a periodic module, None for a non-periodic one."""
        i = self.names.index(name)
        if not self.periodic[i]:
            return None
        return float(np.asarray(self.cyc_period_s)[self.cyc_index.index(i)])


jax.tree_util.register_dataclass(
    Repertoire,
    data_fields=["cyc_phi", "cyc_len", "cyc_period_s", "cyc_sigma", "mot_phi", "mot_len",
                 "mot_duration_s", "mot_sigma"],
    meta_fields=["names", "periodic", "cyc_index", "mot_index", "robot_rate_hz", "motions"],
)  # fmt: skip


def _link_sigma(phi: np.ndarray) -> np.ndarray:
    """[11] RMS deviation of each link's posture from its mean posture."""
    c = phi.mean(axis=0)
    return np.sqrt(np.mean(np.sum((phi - c) ** 2, axis=-1), axis=0))


def _pad_stack(seqs: list[np.ndarray]) -> tuple[np.ndarray, np.ndarray]:
    n = max([len(s) for s in seqs], default=1)
    out = np.zeros((max(len(seqs), 1), n, skeleton.NUM_LINKS, 3), np.float32)
    out[..., 2] = 1.0  # padding holds unit vectors (never read: lengths mask it)
    for k, s in enumerate(seqs):
        out[k, : len(s)] = s
    return out, np.asarray([len(s) for s in seqs] or [1], np.int32)


def _record(names: tuple[str, ...], cycles: int) -> Repertoire:
    """Play every module's via-point file in MuJoCo C and stack the link postures."""
    from mjx_imitation import engine_mujoco, playback, robot, rollout

    physics = robot.PhysicsConfig()
    model = robot.load_model(physics)
    dt = physics.control_dt
    cyc, cyc_p, cyc_idx, mot, mot_d, mot_idx, periodic = [], [], [], [], [], [], []
    motions = []
    for i, name in enumerate(names):
        viaset = playback.load_motion(name, model)
        motions.append(viaset.motion_label)
        if viaset.loop:
            period = float(viaset.duration())
            frames = int(round(period / dt))
            spec = rollout.RolloutSpec.from_seconds(cycles * period, physics)
            lp = np.asarray(engine_mujoco.play_mujoco(model, viaset, spec)["link_postures"])
            # control step k holds the state at time (k + 1) dt: the last whole cycle, frame 0
            # at robot time (cycles - 1) P == 0 (mod P).
            start = (cycles - 1) * frames - 1
            cycle = lp[start : start + frames]
            cyc.append(cycle)
            cyc_p.append(frames * dt)
            cyc_idx.append(i)
            periodic.append(True)
        else:
            duration = float(viaset.times[-1])
            spec = rollout.RolloutSpec.from_seconds(duration, physics)
            lp = np.asarray(engine_mujoco.play_mujoco(model, viaset, spec)["link_postures"])
            mot.append(lp)
            mot_d.append(len(lp) * dt)
            mot_idx.append(i)
            periodic.append(False)
    cyc_phi, cyc_len = _pad_stack(cyc)
    mot_phi, mot_len = _pad_stack(mot)
    cyc_sigma = np.stack([_link_sigma(c) for c in cyc]) if cyc else np.zeros((1, 11))
    mot_sigma = np.stack([_link_sigma(m) for m in mot]) if mot else np.zeros((1, 11))
    return Repertoire(
        cyc_phi=jnp.asarray(cyc_phi),
        cyc_len=jnp.asarray(cyc_len),
        cyc_period_s=jnp.asarray(np.asarray(cyc_p or [1.0], np.float32)),
        cyc_sigma=jnp.asarray(cyc_sigma, jnp.float32),
        mot_phi=jnp.asarray(mot_phi),
        mot_len=jnp.asarray(mot_len),
        mot_duration_s=jnp.asarray(np.asarray(mot_d or [1.0], np.float32)),
        mot_sigma=jnp.asarray(mot_sigma, jnp.float32),
        names=tuple(names),
        periodic=tuple(periodic),
        cyc_index=tuple(cyc_idx),
        mot_index=tuple(mot_idx),
        robot_rate_hz=1.0 / dt,
        motions=tuple(motions),
    )


def build_repertoire(names: Sequence[str] | None = None, *, cycles: int = 3) -> Repertoire:
    """The repertoire modules, recorded by playing each via-point file on the simulated robot.

    Every via-point file in ``assets/motions`` is a module (``playback.repertoire_names()``), or
    only ``names``. Each motion is played with MuJoCo C (``engine_mujoco.play_mujoco``, 50 Hz control
    steps) from its first via-point's stance; a loop motion plays ``cycles`` cycles and its LAST
    cycle (steady state) is the module, with its period P; a non-periodic motion plays once to its
    last via-point and the whole of it is the module.

    Built afresh on every call (the first build in a process takes seconds, mostly JAX compiling
    the posture computation; later ones about 0.3 s): build it once and pass the Repertoire to
    every call that segments.
    """
    from mjx_imitation import playback

    names = tuple(playback.repertoire_names() if names is None else names)
    if not names:
        raise ConfigError("the repertoire is empty: no via-point files")
    if cycles < 2:
        raise ConfigError("cycles must be >= 2 (the first cycle starts from rest)")
    return _record(names, int(cycles))
