"""Eq. 2: the similarity S of two link-posture sequences."""

from __future__ import annotations

import jax.numpy as jnp

from mjx_imitation.similarity.common import _as_mask, _check_phi, _float_dtype, _jit, masked_similarity


@_jit()
def similarity(human_phi, robot_phi, mask=None):
    """Similarity of two link-posture sequences (Eq. 2).

    S = 1/(N T) sum_{t=1..T} sum_{i=1..N} h_phi_i(t) . r_phi_i(t), with the mean over t taken
    over valid frames only when ``mask`` is given.

    Args:
      human_phi: [T, N, 3] unit link postures of the demonstrator (dimensionless).
      robot_phi: [T, N, 3] unit link postures of the robot, frame-aligned with ``human_phi``.
      mask: optional [T] bool / 0-1 weights of valid frames (padding = 0).
    Returns:
      [] S in [-1, 1] (1: identical postures, -1: opposite); NaN when no frame is valid.
    """
    human_phi = jnp.asarray(human_phi)
    robot_phi = jnp.asarray(robot_phi)
    _check_phi("human_phi", human_phi)
    if robot_phi.shape != human_phi.shape:
        raise ValueError(
            f"robot_phi shape {tuple(robot_phi.shape)} != human_phi shape {tuple(human_phi.shape)}"
        )
    dtype = _float_dtype(human_phi, robot_phi)
    m = _as_mask(mask, human_phi.shape[0], dtype)
    return masked_similarity(human_phi.astype(dtype), robot_phi.astype(dtype), m)
