"""Playing via-points on the simulated robot: servo commands, the MJX rollout, the MuJoCo C path.

Data flow of one rollout (all pure JAX, jitted, vmapped by the caller where it builds a batch):

  via-point set --Hermite (viapoints.sample, Eqs. 5-7)--> servo targets at the control rate
    --servo speed limit (servo_commands)--> ctrl[T_ctrl, 17]
    --lax.scan over control steps, each `physics_steps_per_control` mjx.step calls--> per-step
      base position, heading, forward distance, fall flag, robot link postures [11, 3].

The servo speed limit depends only on the previous command and the new target, not on the
simulated state, so the command sequence is computed once, before the physics scan, and the very
same sequence drives MuJoCo C (:mod:`mjx_imitation.engine_mujoco`, the other trial engine and the
reference the MJX path is tested against; its commands come from :func:`mujoco_commands`).

Batching: :func:`rollout` is written for ONE via-point set and ONE model; the batched versions are
made where they are needed with ``jax.vmap`` (:func:`batched_rollout` over via-point sets, and
over per-rollout friction/gain scales through :func:`scaled_model`).
"""

from __future__ import annotations

import dataclasses
import math
from typing import NamedTuple

import jax
import jax.numpy as jnp
import mujoco
import numpy as np
from mjx_imitation._mjx import mjx

from mjx_imitation import resources, robot, skeleton, viapoints
from mjx_imitation.errors import ConfigError


@dataclasses.dataclass(frozen=True)
class RolloutSpec:
    """Static shape of a rollout (hashable: a jit static argument).

    Attributes:
      num_control_steps: number of servo updates (the rollout lasts num_control_steps * control_dt).
      physics_steps_per_control: mjx.step calls between servo updates.
      control_dt: seconds between servo updates.
      max_servo_step: largest change of a servo command per update (rad), from the speed limit.
    """

    num_control_steps: int
    physics_steps_per_control: int
    control_dt: float
    max_servo_step: float

    @classmethod
    def from_seconds(cls, seconds: float, physics: robot.PhysicsConfig) -> "RolloutSpec":
        """The rollout of ``seconds`` at ``physics``' servo rate (at least one servo update).

        Raises ConfigError for a length that is not a finite number, or one over
        resources.SIM_MAX_SECONDS or resources.SIM_MAX_CONTROL_STEPS servo updates.
        """
        seconds = float(seconds)
        if not math.isfinite(seconds):
            raise ConfigError(f"a simulation must last a finite number of seconds, got {seconds}")
        limit = resources.SIM_MAX_SECONDS
        if seconds > limit:
            raise ConfigError(f"a simulation of {seconds:g} s is longer than the {limit:g} s "
                              f"({limit / 3600:g} h) one may last")
        n = max(1, int(round(seconds / physics.control_dt)))
        if n > resources.SIM_MAX_CONTROL_STEPS:
            raise ConfigError(f"a simulation of {seconds:g} s at {physics.control_hz:g} Hz is {n} servo "
                              f"updates, more than the {resources.SIM_MAX_CONTROL_STEPS} one may have")
        return cls(
            num_control_steps=n,
            physics_steps_per_control=physics.physics_steps_per_control,
            control_dt=physics.control_dt,
            max_servo_step=robot.SERVO_MAX_SPEED_RAD_S * physics.control_dt,
        )

    @property
    def seconds(self) -> float:
        return self.num_control_steps * self.control_dt

    @property
    def physics_steps(self) -> int:
        return self.num_control_steps * self.physics_steps_per_control


class Trajectory(NamedTuple):
    """What a rollout reports per control step (leading axis T = num_control_steps).

    base_pos: [T, 3] torso (hip centre) position, metres, world frame.
    heading: [T] yaw of the torso's forward (x) axis, radians, world frame.
    distance: [T] forward distance (m) along the starting heading since t = 0.
    fell: [T] bool, latched: True from the first fallen step on (robot.fallen).
    link_postures: [T, 11, 3] robot link postures in the paper's hip-centred frame (Eq. 1).
    """

    base_pos: jax.Array
    heading: jax.Array
    distance: jax.Array
    fell: jax.Array
    link_postures: jax.Array


class _Carry(NamedTuple):
    """The physics scan's carry: the simulator state (the last finite one, see rollout) and the
    fall latch."""

    data: mjx.Data
    fell: jax.Array


# ----------------------------------------------------------------------------- servo commands


def servo_targets(viaset: viapoints.ViaPointSet, spec: RolloutSpec) -> jax.Array:
    """Via-point trajectory (Eqs. 5-7) sampled at the control times: [T, 17] radians.

    The target of update k is the trajectory at the END of its interval, (k + 1) * control_dt: a
    servo moves toward the position it is told to reach within the coming frame.
    """
    times = (jnp.arange(spec.num_control_steps) + 1.0) * spec.control_dt
    return viapoints.sample(viaset, times)


def servo_commands(targets: jax.Array, start: jax.Array, max_servo_step: float) -> jax.Array:
    """Apply the servo speed limit: ctrl[k] = ctrl[k-1] + clip(target[k] - ctrl[k-1], +-max step).

    Args:
      targets: [T, J] servo targets (rad).
      start: [J] the servo positions at t = 0 (rad).
      max_servo_step: largest change per update (rad).
    Returns:
      [T, J] commands (rad).
    """

    def step(prev, target):
        cmd = prev + jnp.clip(target - prev, -max_servo_step, max_servo_step)
        return cmd, cmd

    _, cmds = jax.lax.scan(step, start, targets)
    return cmds


def commands_for(viaset: viapoints.ViaPointSet, spec: RolloutSpec) -> tuple[jax.Array, jax.Array]:
    """(initial joint angles [J], commands [T, J]) for one via-point set."""
    start = viapoints.sample(viaset, jnp.zeros((1,)))[0]
    return start, servo_commands(servo_targets(viaset, spec), start, spec.max_servo_step)


def mujoco_commands(viaset: viapoints.ViaPointSet, spec: RolloutSpec) -> tuple[np.ndarray, np.ndarray]:
    """:func:`commands_for` jitted and fetched to the host: (start [J], commands [T, J]) as numpy
    arrays, for a MuJoCo C playback (:func:`mujoco_frames`)."""
    return jax.device_get(jax.jit(commands_for, static_argnums=1)(viaset, spec))


# ----------------------------------------------------------------------------- model variants


def scaled_model(mx: mjx.Model, friction_scale=1.0, gain_scale=1.0, mass_scale=1.0) -> mjx.Model:
    """An MJX model with sliding friction, servo gains and every body's mass and inertia scaled
    (traced scalars, vmappable), as robustness.condition_model scales a MuJoCo C model."""
    friction = mx.geom_friction.at[:, 0].multiply(friction_scale)
    gainprm = mx.actuator_gainprm.at[:, 0].multiply(gain_scale)
    biasprm = mx.actuator_biasprm.at[:, 1:3].multiply(gain_scale)
    return mx.replace(geom_friction=friction, actuator_gainprm=gainprm, actuator_biasprm=biasprm,
                      body_mass=mx.body_mass * mass_scale, body_inertia=mx.body_inertia * mass_scale)


# ----------------------------------------------------------------------------- MJX rollout


def _sole_geom_ids(model: mujoco.MjModel) -> np.ndarray:
    return np.array([model.geom("left_sole").id, model.geom("right_sole").id], dtype=np.int32)


_CORNERS = np.array(np.meshgrid([-1, 1], [-1, 1], [-1, 1])).reshape(3, -1).T.astype(np.float32)


class RobotStatics(NamedTuple):
    """Index arrays and constants taken from the MuJoCo model once (host side, not traced)."""

    site_ids: np.ndarray  # [16] KINECT-named sites in skeleton.JOINT_NAMES order
    sole_ids: np.ndarray  # [2] left, right sole geoms
    sole_half: np.ndarray  # [2, 3] sole half sizes (m)
    torso_body: int

    @classmethod
    def of(cls, model: mujoco.MjModel) -> "RobotStatics":
        robot.check_actuator_order(model)
        soles = _sole_geom_ids(model)
        return cls(
            site_ids=robot.site_ids(model),
            sole_ids=soles,
            sole_half=np.asarray(model.geom_size[soles], dtype=np.float32),
            torso_body=model.body("torso").id,
        )


def initial_data(mx: mjx.Model, statics: RobotStatics, joint_angles: jax.Array) -> mjx.Data:
    """MJX state with the joints at ``joint_angles`` [17] and the soles' lowest corner on z = 0.

    Same rule as robot.standing_qpos (MuJoCo C side); tests check the two agree.
    """
    data = mjx.make_data(mx)
    qpos = mx.qpos0.at[7:].set(joint_angles)
    data = mjx.kinematics(mx, data.replace(qpos=qpos))
    pos = data.geom_xpos[statics.sole_ids]  # [2, 3]
    mat = data.geom_xmat[statics.sole_ids]  # [2, 3, 3]
    corners = jnp.asarray(_CORNERS)[None] * jnp.asarray(statics.sole_half)[:, None, :]  # [2, 8, 3]
    world_z = pos[:, None, 2] + jnp.einsum("gij,gkj->gki", mat, corners)[..., 2]
    qpos = qpos.at[2].add(-jnp.min(world_z))
    data = data.replace(qpos=qpos, ctrl=joint_angles)
    return mjx.forward(mx, data)


def _observe(data: mjx.Data, statics: RobotStatics, start_xy: jax.Array, start_heading: jax.Array):
    torso_mat = data.xmat[statics.torso_body]
    base = data.xpos[statics.torso_body]
    heading = jnp.arctan2(torso_mat[1, 0], torso_mat[0, 0])
    forward = jnp.stack([jnp.cos(start_heading), jnp.sin(start_heading)])
    distance = jnp.dot(base[:2] - start_xy, forward)
    sites = data.site_xpos[statics.site_ids]
    hip_height = sites[skeleton.JOINT_INDEX["HIP_CENTER"], 2]
    return base, heading, distance, torso_mat[2, 2], hip_height, skeleton.link_postures(sites)


def rollout(
    mx: mjx.Model,
    statics: RobotStatics,
    viaset: viapoints.ViaPointSet,
    spec: RolloutSpec,
) -> Trajectory:
    """Play one via-point set in MJX from its first via-point's pose, standing on the floor.

    Pure and jittable (``spec`` static); vmap it over via-point sets and/or model variants.
    A non-finite state is caught: the state is frozen at its last finite value and the step is
    counted as a fall, so a diverged rollout never crashes a batch.
    """
    start, commands = commands_for(viaset, spec)
    return play_commands(mx, statics, start, commands, spec)


def play_commands(mx: mjx.Model, statics: RobotStatics, start, commands, spec: RolloutSpec) -> Trajectory:
    """The physics of :func:`rollout` for given servo commands: the robot set down at start [J]
    (rad), then commands [T, J] (rad) each held for ``spec.physics_steps_per_control`` steps."""
    data0 = initial_data(mx, statics, start)
    base0 = data0.xpos[statics.torso_body]
    mat0 = data0.xmat[statics.torso_body]
    heading0 = jnp.arctan2(mat0[1, 0], mat0[0, 0])

    def physics_step(_, data):
        return mjx.step(mx, data)

    def control_step(carry: _Carry, command):
        stepped = jax.lax.fori_loop(
            0, spec.physics_steps_per_control, physics_step, carry.data.replace(ctrl=command)
        )
        finite = jnp.all(jnp.isfinite(stepped.qpos)) & jnp.all(jnp.isfinite(stepped.qvel))
        # Freeze a diverged state at the last finite one (and stop it moving) so NaNs never spread.
        data = jax.tree_util.tree_map(
            lambda new, old: jnp.where(finite, new, old), stepped, carry.data
        )
        data = data.replace(qvel=jnp.where(finite, data.qvel, jnp.zeros_like(data.qvel)))
        base, heading, distance, up_z, hip_h, phi = _observe(data, statics, base0[:2], heading0)
        fell = carry.fell | robot.fallen(up_z, hip_h, finite)
        out = Trajectory(base, heading, distance, fell, phi)
        return _Carry(data, fell), out

    _, traj = jax.lax.scan(control_step, _Carry(data0, jnp.asarray(False)), commands)
    return traj


def batched_rollout(mx, statics, viasets, spec, friction_scale=None, gain_scale=None):
    """vmap of :func:`rollout` over a batch of via-point sets (leading axis B of every leaf).

    With ``friction_scale`` / ``gain_scale`` arrays [B], each rollout also gets its own model
    variant (vmapped over model parameters).
    """
    if friction_scale is None and gain_scale is None:
        return jax.vmap(lambda v: rollout(mx, statics, v, spec))(viasets)
    batch = jax.tree_util.tree_leaves(viasets)[0].shape[0]
    fs = jnp.ones((batch,)) if friction_scale is None else jnp.asarray(friction_scale)
    gs = jnp.ones((batch,)) if gain_scale is None else jnp.asarray(gain_scale)
    return jax.vmap(lambda v, f, g: rollout(scaled_model(mx, f, g), statics, v, spec))(viasets, fs, gs)
