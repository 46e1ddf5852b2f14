"""Robustness of a walk: falls over a grid of floor friction and servo gain (issue 10 item 8).

The stock walk still walks with the floor friction and the servo gains each at +-20%
(README "The robot"); a learned walk that falls there has learned the one simulated world, not a
walk. :func:`grid_falls` plays one via-point set in MuJoCo C (``engine_mujoco.play_mujoco``, the one C
playback) for every (friction_scale, gain_scale) of the grid, for the trial's length, and reports
which fell (:func:`grid_falls` for a run's parameters, :func:`viaset_grid_falls` for any
via-point set). MuJoCo C, not MJX: each grid point is another model, and nine single rollouts on a CPU
take about a second.
"""

from __future__ import annotations

import dataclasses
from typing import NamedTuple

import numpy as np

from mjx_imitation import engine_mujoco, playback, robot, rollout

DEFAULT_SCALES = (0.8, 1.0, 1.2)


class GridResult(NamedTuple):
    """friction_scale [G], gain_scale [G], fell [G] bool, distance [G] m; fall_fraction in [0, 1]."""

    friction_scale: np.ndarray
    gain_scale: np.ndarray
    fell: np.ndarray
    distance: np.ndarray
    fall_fraction: float

    def to_json(self) -> dict:
        return {
            "friction_scale": self.friction_scale.tolist(), "gain_scale": self.gain_scale.tolist(),
            "fell": [bool(f) for f in self.fell], "distance_m": [round(float(d), 6) for d in self.distance],
            "fall_fraction": float(self.fall_fraction),
        }


def viaset_grid_falls(physics: robot.PhysicsConfig, viaset, seconds: float,
               friction_scales=DEFAULT_SCALES, gain_scales=DEFAULT_SCALES) -> GridResult:
    """Play ``viaset`` for ``seconds`` at every friction x gain scale (MuJoCo C).

    physics: the run's PhysicsConfig (its own friction/gain scales are replaced by the grid's).
    """
    fr, ga, fell, dist = [], [], [], []
    for f in friction_scales:
        for g in gain_scales:
            scaled = dataclasses.replace(physics, friction_scale=float(f), gain_scale=float(g))
            model = robot.load_model(scaled)
            spec = rollout.RolloutSpec.from_seconds(seconds, scaled)
            traj = engine_mujoco.play_mujoco(model, viaset, spec)
            fallen, end = playback.fall_end(traj["fell"])
            fr.append(float(f)); ga.append(float(g))
            fell.append(fallen); dist.append(float(traj["distance"][end]))
    fell_arr = np.asarray(fell)
    return GridResult(np.asarray(fr), np.asarray(ga), fell_arr, np.asarray(dist), float(fell_arr.mean()))


def grid_falls(setup, theta, friction_scales=DEFAULT_SCALES, gain_scales=DEFAULT_SCALES) -> GridResult:
    """:func:`viaset_grid_falls` of one run's parameters theta [P] (rad) for a rundir.Setup's trial.

    The via-points played are the ones an export of theta writes (``exported_viaset``:
    float64, rounded to 1e-6 deg), so the report's grid and ``export``'s are the same figure. A
    learned walk near a fall can tell float32 and exported angles apart (a difference of ~1e-8
    rad changed the outcome at one grid point of the paper sweep's best walk, docs/perf.md).
    """
    from mjx_imitation.export_viapoints import exported_viaset

    viaset, _, _, _ = exported_viaset(setup.layout, np.asarray(theta, np.float32),
                                      robot.joint_ranges_deg(setup.model))
    return viaset_grid_falls(setup.cfg.physics, viaset, setup.spec.seconds, friction_scales, gain_scales)
