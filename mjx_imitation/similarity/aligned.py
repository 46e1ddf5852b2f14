"""Eq. 2 for motions that are not periodic (a bow): a small search over the speed and time offset
of the robot motion."""

from __future__ import annotations

import math
from typing import NamedTuple

import jax
import jax.numpy as jnp
import numpy as np

from mjx_imitation.similarity.common import _as_mask, _human_robot, _jit, masked_similarity, sample_clamped


class Alignment(NamedTuple):
    """Result of :func:`aligned_similarity`.

    Attributes:
      similarity: [] the best Eq. 2 similarity over the grid.
      speed: [] robot seconds per human second at the best cell (0.5: the human moves at half the
        robot's pace).
      offset_s: [] robot time (s) matched to human frame 0 at the best cell.
      s_grid: [num_speeds, num_offsets] similarity of every cell.
      speeds: [num_speeds] the speed grid.
      offsets_s: [num_speeds, num_offsets] the offset of every cell (s of robot time).
    """

    similarity: jax.Array
    speed: jax.Array
    offset_s: jax.Array
    s_grid: jax.Array
    speeds: jax.Array
    offsets_s: jax.Array


_ALIGN_STATIC = ("num_speeds", "num_offsets", "min_speed", "max_speed")


@_jit(_ALIGN_STATIC)
def aligned_similarity(
    human_phi,
    robot_phi,
    *,
    frame_rate_hz,
    robot_frame_rate_hz=None,
    num_speeds: int = 9,
    num_offsets: int = 33,
    min_speed: float = 0.5,
    max_speed: float = 2.0,
    mask=None,
    robot_length=None,
):
    """Eq. 2 between a human window and a NON-periodic robot motion, best over speed and offset.

    Human frame t (time t_h = t / frame_rate_hz s) is compared with the robot posture at robot
    time offset + speed * t_h (linear interpolation, renormalised; before its start / after its
    end the robot holds its first / last posture, e.g. standing before and after a bow). The grid
    is static: ``num_speeds`` speeds spaced geometrically in [min_speed, max_speed] (one speed:
    sqrt(min_speed * max_speed)), and for each speed ``num_offsets`` offsets that put the centre
    of the window's valid frames at evenly spaced robot times from the start to the end of the
    robot motion (one offset: its middle). S is the masked Eq. 2 mean; the result is the best
    cell. Cost: num_speeds * num_offsets * T * N dot products per example.

    Args:
      human_phi: [T, N, 3] human window.
      robot_phi: [R, N, 3] robot motion (frames beyond ``robot_length`` ignored).
      frame_rate_hz: [] human frame rate (Hz).
      robot_frame_rate_hz: [] robot frame rate (Hz); default the human one.
      num_speeds, num_offsets: static ints, grid sizes.
      min_speed, max_speed: static floats, robot seconds per human second.
      mask: optional [T] valid human frames.
      robot_length: optional int [] valid robot frames (for padded, vmapped repertoires).
    Returns:
      :class:`Alignment` (similarity, speed, offset_s, s_grid, speeds, offsets_s).
    """
    human_phi, robot_phi, dtype = _human_robot(human_phi, robot_phi, "robot_phi")
    if num_speeds < 1 or num_offsets < 1:
        raise ValueError("num_speeds and num_offsets must be >= 1")
    if not 0 < min_speed <= max_speed:
        raise ValueError(f"need 0 < min_speed <= max_speed, got {min_speed}, {max_speed}")
    num_frames = human_phi.shape[0]
    m = _as_mask(mask, num_frames, dtype)
    fs_h = jnp.asarray(frame_rate_hz, dtype)
    fs_r = fs_h if robot_frame_rate_hz is None else jnp.asarray(robot_frame_rate_hz, dtype)
    length = robot_phi.shape[0] if robot_length is None else jnp.asarray(robot_length)
    length_f = jnp.asarray(length, dtype)

    if num_speeds == 1:
        speeds_np = np.array([math.sqrt(min_speed * max_speed)])
    else:
        speeds_np = np.geomspace(min_speed, max_speed, num_speeds)
    offs_np = np.array([0.5]) if num_offsets == 1 else np.linspace(0.0, 1.0, num_offsets)
    speeds = jnp.asarray(speeds_np, dtype)
    t_h = jnp.arange(num_frames, dtype=dtype) / fs_h
    t_centre = jnp.sum(m * t_h) / jnp.maximum(jnp.sum(m), 1)
    centres = jnp.asarray(offs_np, dtype) * (length_f - 1) / fs_r
    offsets = centres[None, :] - speeds[:, None] * t_centre

    def s_at(speed, offset):
        u = (offset + speed * t_h) * fs_r
        return masked_similarity(human_phi, sample_clamped(robot_phi, u, length), m)

    grid = jax.vmap(lambda sp, offs: jax.vmap(lambda o: s_at(sp, o))(offs))(speeds, offsets)
    best = jnp.argmax(grid)
    bi, bj = best // num_offsets, best % num_offsets
    return Alignment(grid[bi, bj], speeds[bi], offsets[bi, bj], grid, speeds, offsets)
