"""The MuJoCo C trial engine: many via-point sets played at once through ``mujoco.rollout``.

This module owns the definition of a trial in MuJoCo C. Every MuJoCo C path plays through
:meth:`MujocoEngine.play`: the training engine (``engine: mujoco``), ``play --engine mujoco``,
export's checks, the robustness replay and rendering (:func:`play_mujoco`, :func:`mujoco_frames`).

Data flow of one batch of N trials:

  starts [N, J], commands [N, T, J] (rad; :func:`mjx_imitation.rollout.commands_for`, the very
    commands the MJX rollout plays, servo speed limit included)
    --each command held for ``physics_steps_per_control`` steps--> ctrl [N, T * S, J]
    --mujoco.rollout on ``threads`` threads, sensors recorded every physics step-->
    sensordata [N, T * S, 58]: the 16 KINECT-named sites, the torso's position, x and z axes, the clock
    --the last physics step of each control step, in numpy-->
    :class:`Observation` (the fields of :class:`mjx_imitation.rollout.Trajectory`, [N, T, ...]).

Why sensors: ``mj_step`` computes every site's position in its forward pass, so a position sensor
costs nothing beside the physics, while recovering positions from recorded states would need one
``mj_kinematics`` per frame. A sensor of step k is read in that step's forward pass, before its
integration, exactly what the MJX rollout reads from ``mjx.step``'s returned data: both engines
observe the same instant.

A diverged simulation: the engine's models run with MuJoCo's automatic reset disabled, and
``mujoco.rollout`` stops advancing a trial at its first MuJoCo warning (a bad acceleration, a
full contact arena), repeating that state and its sensors to the end; a clock sensor shows it (its
time stops). A control step whose clock is behind, or whose sensors are not finite, counts as a
fall, and its observation is the last good one, as the MJX rollout freezes a diverged state at its
last finite value.

Memory is bounded: the trials go through ``mujoco.rollout`` in chunks, each holding at most
``memory_bytes`` of controls and sensor data (:func:`chunk_trials`); a single trial that would not
fit is refused before anything runs (:class:`~mjx_imitation.errors.ConfigError`).

Determinism: each trial runs on one thread from its own initial state, so the results do not depend
on the thread count or the chunking, bit for bit.
"""

from __future__ import annotations

import copy
import dataclasses
import os
from typing import Callable, Iterator, NamedTuple

import mujoco
import numpy as np
from mujoco import rollout as mj_rollout

from mjx_imitation import robot, rollout, skeleton
from mjx_imitation.errors import ConfigError

# Sensor layout of the engine's model (sensordata columns).
_SITES = slice(0, 3 * skeleton.NUM_JOINTS)  # [16, 3] site positions, skeleton.JOINT_NAMES order
_TORSO_POS = slice(48, 51)
_TORSO_X = slice(51, 54)  # torso x axis in the world: xmat[:, 0]
_TORSO_Z = slice(54, 57)  # torso z axis in the world: xmat[:, 2]
_CLOCK = 57  # the simulation time the sensors were read at (s)
NUM_SENSORS = 58

DEFAULT_MEMORY_BYTES = 2 * 1024**3
_FULL = mujoco.mjtState.mjSTATE_FULLPHYSICS.value


def default_threads() -> int:
    """One thread per core this process may use."""
    try:
        return max(1, len(os.sched_getaffinity(0)))
    except AttributeError:  # not on Linux
        return max(1, os.cpu_count() or 1)


def observed(model: mujoco.MjModel) -> mujoco.MjModel:
    """The engine's model: ``model`` with position sensors for the observation and MuJoCo's
    automatic reset of a diverged state disabled. The dynamics are ``model``'s: the same options,
    friction, gains and masses (the sensors are added to the robot's MJCF, then every numeric
    field that differs from a freshly compiled robot is copied across)."""
    spec = mujoco.MjSpec.from_file(str(robot.ROBOT_XML))
    for name in skeleton.JOINT_NAMES:
        _add_sensor(spec, mujoco.mjtSensor.mjSENS_FRAMEPOS, mujoco.mjtObj.mjOBJ_SITE, name)
    for kind in (mujoco.mjtSensor.mjSENS_FRAMEPOS, mujoco.mjtSensor.mjSENS_FRAMEXAXIS,
                 mujoco.mjtSensor.mjSENS_FRAMEZAXIS):
        _add_sensor(spec, kind, mujoco.mjtObj.mjOBJ_XBODY, "torso")
    clock = spec.add_sensor()
    clock.type = mujoco.mjtSensor.mjSENS_CLOCK
    out = spec.compile()
    if (out.nq, out.nv, out.nu, out.ngeom, out.nbody) != (model.nq, model.nv, model.nu, model.ngeom, model.nbody):
        raise ValueError("engine_mujoco.observed: the model is not the robot of robot.ROBOT_XML")
    _copy_dynamics(model, out)
    out.opt.disableflags |= mujoco.mjtDisableBit.mjDSBL_AUTORESET.value
    return out


def _add_sensor(spec, kind, objtype, name) -> None:
    sensor = spec.add_sensor()
    sensor.type, sensor.objtype, sensor.objname = kind, objtype, name


# The fields robot.load_model and the robustness conditions change: copied into the engine's model.
_DYNAMICS_FIELDS = ("geom_friction", "actuator_gainprm", "actuator_biasprm", "body_mass", "body_inertia",
                    "dof_damping", "dof_armature", "actuator_forcerange", "jnt_range")
_OPTIONS = ("timestep", "iterations", "ls_iterations", "tolerance", "ls_tolerance", "integrator",
            "cone", "solver", "disableflags", "enableflags", "gravity")


def _copy_dynamics(src: mujoco.MjModel, dst: mujoco.MjModel) -> None:
    for name in _DYNAMICS_FIELDS:
        getattr(dst, name)[:] = getattr(src, name)
    for name in _OPTIONS:
        setattr(dst.opt, name, getattr(src.opt, name))


class Observation(NamedTuple):
    """What the engine observes after each control step, numpy, leading axes [N, T].

    The fields of :class:`mjx_imitation.rollout.Trajectory` (base_pos [N, T, 3] m, heading [N, T]
    rad, distance [N, T] m, fell [N, T] bool latched, link_postures [N, T, 11, 3]); with
    ``states=True`` also state [N, T, nstate], MuJoCo's full physics state (mj_getState,
    mjSTATE_FULLPHYSICS) that each control step's observation was read at: the state before its
    last physics step, whose kinematics (mj_forward) give exactly the observed positions; else None.
    """

    base_pos: np.ndarray
    heading: np.ndarray
    distance: np.ndarray
    fell: np.ndarray
    link_postures: np.ndarray
    state: np.ndarray | None = None

    def trajectory(self, i: int) -> dict:
        """Trial i as play_mujoco's dict of numpy arrays ([T] leading axis)."""
        return {f: getattr(self, f)[i] for f in rollout.Trajectory._fields}


def trial_bytes(model: mujoco.MjModel, spec: rollout.RolloutSpec, states: bool = False,
                own_model: bool = False) -> int:
    """Bytes one trial holds while it plays: its controls and sensor data at every physics step
    (float64), plus its states when recorded, plus its own model when it plays one (scales)."""
    per_step = model.nu + NUM_SENSORS + (mujoco.mj_stateSize(model, _FULL) if states else 0)
    return 8 * per_step * spec.physics_steps + (model.nbuffer if own_model else 0)


def chunk_trials(model, spec: rollout.RolloutSpec, memory_bytes: int, states: bool = False,
                 own_model: bool = False) -> int:
    """How many trials go through mujoco.rollout at once within ``memory_bytes``; ConfigError when
    not even one fits."""
    one = trial_bytes(model, spec, states, own_model)
    if one > memory_bytes:
        raise ConfigError(f"engine_memory_gb: one trial of {spec.seconds:g} s needs "
                          f"{one / 1024**3:.3f} GB of trajectory memory, more than the "
                          f"{memory_bytes / 1024**3:.3f} GB allowed; raise engine_memory_gb or shorten "
                          "the trial")
    return max(1, memory_bytes // one)


class MujocoEngine:
    """Plays batches of trials through ``mujoco.rollout`` on a persistent thread pool.

    models: one robot model (robot.load_model) or a sequence of them, one per condition (same
    sizes; a per-trial ``condition`` index picks one). threads: 0 = one per core.
    memory_bytes: the most controls and sensor data held at once (:func:`chunk_trials`).
    Close it (or use it as a context manager) to stop its threads.
    """

    def __init__(self, models, spec: rollout.RolloutSpec, *, threads: int = 0,
                 memory_bytes: int = DEFAULT_MEMORY_BYTES):
        base = [models] if isinstance(models, mujoco.MjModel) else list(models)
        if not base:
            raise ValueError("MujocoEngine: no model")
        self.models = [observed(m) for m in base]
        self.spec = spec
        self.threads = threads or default_threads()
        self.memory_bytes = int(memory_bytes)
        self.chunk = chunk_trials(self.models[0], spec, self.memory_bytes)
        self._pool = mj_rollout.Rollout(nthread=self.threads)
        self._datas = [mujoco.MjData(self.models[0]) for _ in range(self.threads)]
        self._scratch = mujoco.MjData(self.models[0])
        robot.check_actuator_order(self.models[0])  # ctrl and qpos[7:] in JOINT_NAMES order

    def __enter__(self):
        return self

    def __exit__(self, *exc):
        self.close()

    def close(self) -> None:
        if self._pool is not None:
            self._pool.close()
            self._pool = None

    def initial_states(self, starts: np.ndarray, condition: np.ndarray | None = None) -> tuple[np.ndarray, np.ndarray]:
        """([N, nstate] full physics states, [N, 58] their sensors): the robot set down at each
        start pose [N, J] (rad) on the floor (robot.standing_qpos), at rest; the sensors are the
        reference of distance and heading."""
        cond = np.zeros(len(starts), int) if condition is None else np.asarray(condition)
        return self._initial(starts, [self.models[c] for c in cond])

    def _initial(self, starts, models) -> tuple[np.ndarray, np.ndarray]:
        n = len(starts)
        out = np.empty((n, mujoco.mj_stateSize(self.models[0], _FULL)))
        first = np.empty((n, self.models[0].nsensordata))
        data, scratch = self._datas[0], self._scratch
        for i in range(n):
            model = models[i]
            mujoco.mj_resetData(model, data)
            data.qpos[:] = robot.standing_qpos(model, np.asarray(starts[i], np.float64), scratch)
            mujoco.mj_getState(model, data, out[i], _FULL)
            mujoco.mj_kinematics(model, data)
            mujoco.mj_sensorPos(model, data)
            first[i] = data.sensordata
        return out, first

    def play(self, starts, commands, condition=None, *, scales=None, states: bool = False,
             initial_state: np.ndarray | None = None,
             on_chunk: Callable[[int, int], None] | None = None) -> Observation:
        """Play N trials: starts [N, J] and commands [N, T, J] (rad, any float dtype), T =
        spec.num_control_steps. condition: [N] index into ``models`` (default all 0).
        scales: (friction [N], gain [N], mass [N]): every trial plays its own copy of the first
        model with these scales (:func:`scaled_copy`, as rollout.scaled_model scales an MJX
        model), made chunk by chunk; ``condition`` is then ignored.
        initial_state: [N, nstate] to start from instead of :meth:`initial_states`.
        states: also return the full physics state each control step was observed at
        (Observation.state). on_chunk(done, N) is called after each chunk. Returns an
        :class:`Observation`."""
        if self._pool is None:
            raise RuntimeError("MujocoEngine: closed")
        starts = np.asarray(starts, np.float64)
        commands = np.asarray(commands, np.float64)
        n, T = commands.shape[:2]
        if T != self.spec.num_control_steps:
            raise ValueError(f"commands: {T} control steps, the engine's spec has {self.spec.num_control_steps}")
        cond = np.zeros(n, int) if condition is None else np.asarray(condition, int)
        chunk = (chunk_trials(self.models[0], self.spec, self.memory_bytes, states, own_model=scales is not None)
                 if states or scales is not None else self.chunk)
        parts = []
        for lo in range(0, n, chunk):
            hi = min(n, lo + chunk)
            if scales is None:
                models = [self.models[c] for c in cond[lo:hi]]
            else:
                models = [scaled_copy(self.models[0], *(float(s[i]) for s in scales)) for i in range(lo, hi)]
            if initial_state is None:
                init, first = self._initial(starts[lo:hi], models)
            else:
                init = np.asarray(initial_state[lo:hi])
                first = np.stack([self._first_observation(init[i], models[i]) for i in range(hi - lo)])
            parts.append(self._play_chunk(init, first, commands[lo:hi], models, states))
            if on_chunk is not None:
                on_chunk(hi, n)
        if not parts:
            return _empty_observation(T, states, mujoco.mj_stateSize(self.models[0], _FULL))
        return Observation(*[None if parts[0][k] is None else np.concatenate([p[k] for p in parts])
                             for k in range(len(Observation._fields))])

    def _play_chunk(self, init, first, commands, models, states: bool) -> Observation:
        n, T, _ = commands.shape
        S = self.spec.physics_steps_per_control
        nstep = T * S
        ctrl = np.repeat(commands, S, axis=1)  # each command held for S physics steps
        sensors = np.empty((n, nstep, self.models[0].nsensordata))
        state_out = np.empty((n, nstep, init.shape[1])) if states else None
        self._pool.rollout(models, self._datas, init, ctrl,
                           skip_checks=True, nstep=nstep, initial_warmstart=np.zeros((n, self.models[0].nv)),
                           state=state_out, sensordata=sensors, chunk_size=None)
        del ctrl
        # the last physics step of each control step: [n, T, 58] (a copy: the buffer is freed)
        frames = sensors[:, S - 1::S].copy()
        del sensors
        times = (np.arange(T) * S + S - 1) * self.models[0].opt.timestep  # when each was read
        obs = observe(frames, first, times, self.models[0].opt.timestep)
        if state_out is None:
            return obs
        # step k's sensors were read in physics step k S + S - 1, from the state after k S + S - 1
        # steps: state_out[:, j] is the state after j + 1 steps (init for j = -1)
        if S == 1:
            state = np.concatenate([init[:, None], state_out[:, :T - 1]], axis=1)
        else:
            state = state_out[:, S - 2::S][:, :T].copy()
        return obs._replace(state=state)

    def _first_observation(self, state, model) -> np.ndarray:
        """The sensors at a given initial state (the reference of distance and heading): [58]."""
        data = self._datas[0]
        mujoco.mj_setState(model, data, state, _FULL)
        mujoco.mj_kinematics(model, data)
        mujoco.mj_sensorPos(model, data)
        return data.sensordata.copy()


def scaled_copy(model: mujoco.MjModel, friction: float, gain: float, mass: float) -> mujoco.MjModel:
    """A copy of ``model`` with sliding friction, servo gains (kp and kv) and every body's mass and
    inertia scaled: the fields rollout.scaled_model scales in an MJX model, scaled alike."""
    out = copy.copy(model)
    out.geom_friction[:, 0] *= friction
    out.actuator_gainprm[:, 0] *= gain
    out.actuator_biasprm[:, 1:3] *= gain
    out.body_mass[:] *= mass
    out.body_inertia[:] *= mass
    return out


def _empty_observation(T: int, states: bool, nstate: int) -> Observation:
    return Observation(np.zeros((0, T, 3)), np.zeros((0, T)), np.zeros((0, T)), np.zeros((0, T), bool),
                       np.zeros((0, T, skeleton.NUM_LINKS, 3), np.float32),
                       np.zeros((0, T, nstate)) if states else None)


def observe(frames: np.ndarray, first: np.ndarray, times: np.ndarray | None = None,
            timestep: float = 0.0) -> Observation:
    """Sensor frames [N, T, 58] (one per control step) and the sensors at the initial state
    [N, 58] -> an :class:`Observation`, in numpy, with no loop over frames.

    Distance and heading are measured as the MJX rollout does (rollout._observe): the torso's
    displacement along its starting heading, and the yaw of its x axis. A frame with a non-finite
    value, or whose clock is behind the time it was due at (``times`` [T] s, within half a
    ``timestep``: a trial mujoco.rollout stopped), is a fall, observed as the last good frame
    before it (or the initial state).
    """
    finite = np.all(np.isfinite(frames), axis=-1)  # [N, T]
    if times is not None:
        finite &= np.abs(frames[..., _CLOCK] - np.asarray(times)[None]) <= 0.5 * timestep
    if not finite.all():
        frames = frames.copy()
        # index of the last finite frame at or before each step (-1: none, use the initial state)
        idx = np.where(finite, np.arange(frames.shape[1])[None], -1)
        idx = np.maximum.accumulate(idx, axis=1)
        padded = np.concatenate([first[:, None], frames], axis=1)
        frames = np.take_along_axis(padded, (idx + 1)[..., None], axis=1)
    base = frames[..., _TORSO_POS]
    x_axis, z_axis = frames[..., _TORSO_X], frames[..., _TORSO_Z]
    heading = np.arctan2(x_axis[..., 1], x_axis[..., 0])
    heading0 = np.arctan2(first[:, _TORSO_X][:, 1], first[:, _TORSO_X][:, 0])
    forward = np.stack([np.cos(heading0), np.sin(heading0)], axis=-1)  # [N, 2]
    distance = np.einsum("ntk,nk->nt", base[..., :2] - first[:, None, _TORSO_POS][..., :2], forward)
    sites = frames[..., _SITES].reshape(*frames.shape[:2], skeleton.NUM_JOINTS, 3)
    hip = sites[..., skeleton.JOINT_INDEX["HIP_CENTER"], 2]
    fell = np.logical_or.accumulate(np.asarray(robot.fallen(z_axis[..., 2], hip, finite)), axis=1)
    # Eq. 1 in float64, row by row (a trial's value does not depend on its batch), then float32 as
    # the MJX rollout's
    links = skeleton.link_postures(sites, xp=np).astype(np.float32)
    return Observation(base, heading, distance, fell, links)


# ----------------------------------------------------------------------------- one trial


class MujocoFrame(NamedTuple):
    """One frame of a MuJoCo C playback, as :func:`mujoco_frames` yields it.

    step: control steps done (0: the initial pose, before the first command).
    time: step * control_dt (s).
    data: an ``mujoco.MjData`` holding the state that control step was observed at
      (Observation.state: one physics step before its end; kinematics and contacts by
      mj_forward, so its positions are the observed ones), valid until the next frame (copy
      what you keep).
    distance: forward distance (m) of the torso along the starting heading since t = 0.
    fell: latched fall flag (robot.fallen), judged after each control step (False at step 0).
    """

    step: int
    time: float
    data: mujoco.MjData
    distance: float
    fell: bool


def play_commands(model: mujoco.MjModel, start, commands, spec: rollout.RolloutSpec,
                  states: bool = False) -> Observation:
    """One trial of servo commands (start [J], commands [T, J] rad; T sets the trial's length,
    spec its physics steps per command) in MuJoCo C, on the calling thread: the engine's
    definition of a trial for a single playback. Leading axis N = 1."""
    spec = dataclasses.replace(spec, num_control_steps=len(commands))
    with MujocoEngine(model, spec, threads=1) as engine:
        return engine.play(np.asarray(start)[None], np.asarray(commands)[None], states=states)


def mujoco_frames(model: mujoco.MjModel, start: np.ndarray, commands: np.ndarray,
                  spec: rollout.RolloutSpec, statics=None) -> Iterator[MujocoFrame]:
    """The frames of one MuJoCo C playback (:func:`play_commands`): the initial state (step 0),
    then each control step's state as observed (Observation.state: its positions are the observed
    ones); T + 1 frames, T = len(commands). statics: unused (kept for callers)."""
    del statics
    obs = play_commands(model, start, commands, spec, states=True)
    data = mujoco.MjData(model)
    data.qpos[:] = robot.standing_qpos(model, np.asarray(start, np.float64))
    data.ctrl[:] = start
    mujoco.mj_forward(model, data)
    yield MujocoFrame(0, 0.0, data, 0.0, False)
    for k in range(len(commands)):
        mujoco.mj_setState(model, data, obs.state[0, k], _FULL)
        data.ctrl[:] = commands[k]
        mujoco.mj_forward(model, data)
        yield MujocoFrame(k + 1, (k + 1) * spec.control_dt, data, float(obs.distance[0, k]), bool(obs.fell[0, k]))


def play_mujoco(model: mujoco.MjModel, viaset, spec: rollout.RolloutSpec,
                on_frame: Callable[[MujocoFrame], None] | None = None) -> dict:
    """Play one via-point set in MuJoCo C: the same servo commands as the MJX rollout
    (rollout.mujoco_commands), the engine's observation.

    ``on_frame``, if given, is called with every :class:`MujocoFrame` (the initial state, then
    after each control step; T + 1 calls), e.g. to render it; it must not change the state.
    Returns numpy arrays with the fields of :class:`rollout.Trajectory` ([T] leading axis).
    """
    start, commands = rollout.mujoco_commands(viaset, spec)
    if on_frame is not None:
        for frame in mujoco_frames(model, start, commands, spec):
            on_frame(frame)
    return play_commands(model, start, commands, spec).trajectory(0)
