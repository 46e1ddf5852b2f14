"""The highest S_m the robot's body can reach against a demonstration.

How much of the demonstration can learning recover at all? The robot has 17 hinges and the
proportions of a 0.34 m toy: some human link postures it cannot take. This module finds, for each
phase bin of the demonstrated cycle (``demonstration.WalkDemonstration.cycle`` [C, 11, 3]), the
joint angles (the walk's learned joints, within their ranges) whose link postures (Eq. 1, from the
robot's KINECT-named sites, kinematics only: no balance, no servo limits) are closest to the
human's, by maximising that bin's Eq. 2 term. The sequence of those best postures gives

  * ``posture``: Eq. 2 of the best postures against the cycle, an upper bound of the posture S_m
    of any walk (any walk's posture at a phase is one of the postures searched);
  * every other registered kind (similarity.KINDS; ``motion``: the centred variant of the same
    sequence), a reachable value (not a bound: such a kind rewards the whole sequence, not each
    bin).

A kinematic retargeting, solved in MuJoCo C with scipy's bounded L-BFGS (numerical gradients),
each bin started from the previous bin's answer.
"""

from __future__ import annotations

from typing import NamedTuple

import numpy as np

from mjx_imitation import robot, skeleton


class Bound(NamedTuple):
    """similarities: {kind name: S of the best postures' sequence} for every registered kind
    (dimensionless; "posture" is the bound); angles_rad [C, J] the best joint angles."""

    similarities: dict
    angles_rad: np.ndarray

    @property
    def posture(self) -> float:
        """The highest posture S_m (Eq. 2) any walk can reach against the cycle."""
        return self.similarities["posture"]


def _postures(model, data, qpos_base, joint_index, angles, site_ids):
    import mujoco

    data.qpos[:] = qpos_base
    data.qpos[7 + joint_index] = angles
    mujoco.mj_kinematics(model, data)
    return np.asarray(skeleton.link_postures(data.site_xpos[site_ids].copy()))


def reachable_similarity(cycle: np.ndarray, joints, physics: robot.PhysicsConfig | None = None) -> Bound:
    """The best per-bin postures of the robot against ``cycle`` [C, 11, 3] (unit vectors).

    joints: the names of the joints that may move (the walk's learned joints); the others stay 0.
    """
    import mujoco
    from scipy import optimize

    from mjx_imitation.similarity import kinds as similarity_kinds

    physics = physics or robot.PhysicsConfig()
    model = robot.load_model(physics)
    data = mujoco.MjData(model)
    joint_index = np.array([robot.JOINT_NAMES.index(j) for j in joints])
    ranges = robot.joint_ranges_deg(model)
    bounds = [tuple(np.radians(ranges[j])) for j in joints]
    qpos_base = model.qpos0.copy()
    site_ids = robot.site_ids(model)
    x = np.zeros(len(joints))
    best_angles, best_phi = [], []
    for target in np.asarray(cycle, np.float64):
        def loss(a):
            phi = _postures(model, data, qpos_base, joint_index, a, site_ids)
            return -float(np.mean(np.sum(phi * target, axis=-1)))

        res = optimize.minimize(loss, x, method="L-BFGS-B", bounds=bounds, options={"maxiter": 200})
        x = res.x
        best_angles.append(res.x.copy())
        best_phi.append(_postures(model, data, qpos_base, joint_index, res.x, site_ids))
    phi = np.asarray(best_phi, np.float32)
    target = np.asarray(cycle, np.float32)
    weights = np.ones(len(phi), np.float32)
    measured = {"posture": float(similarity_kinds.posture_similarity(phi, target, weights))}
    measured.update({k.name: float(k.fn(phi, target, weights)) for k in similarity_kinds.kinds_of()
                     if k.name != "posture"})
    angles = np.zeros((len(phi), len(robot.JOINT_NAMES)))
    angles[:, joint_index] = np.asarray(best_angles)
    return Bound(measured, angles)
