"""The simulated robot: loading the MJCF, physics settings, site ids, standing poses, fall rule.

The model (``mjx_imitation/assets/robot.xml``, package data) is a Robovie-X-class small humanoid written for this project:
0.34 m, 1.28 kg, 17 hinge joints with hobby-servo position actuators, 16 sites named like the
KINECT v1 joints. Physics settings come from :class:`PhysicsConfig` (config files' ``physics:``
section) and are written into the compiled model, so MuJoCo C and MJX see identical settings.
"""

from __future__ import annotations

import dataclasses
import math
from pathlib import Path

import jax.numpy as jnp
import mujoco
import numpy as np

from mjx_imitation import package_data, skeleton
from mjx_imitation.errors import ConfigError

# Package data (mjx_imitation/assets), found through importlib.resources so a wheel finds it too.
ASSETS_DIR = package_data.path("assets")
ROBOT_XML = package_data.robot_xml()
MOTIONS_DIR = package_data.motions_dir()

# Actuated joints in actuator order (= qpos[7:] order of the model).
JOINT_NAMES: tuple[str, ...] = (
    "head_yaw",
    "left_shoulder_pitch",
    "left_shoulder_roll",
    "left_elbow",
    "right_shoulder_pitch",
    "right_shoulder_roll",
    "right_elbow",
    "left_hip_roll",
    "left_hip_pitch",
    "left_knee_pitch",
    "left_ankle_pitch",
    "left_ankle_roll",
    "right_hip_roll",
    "right_hip_pitch",
    "right_knee_pitch",
    "right_ankle_pitch",
    "right_ankle_roll",
)
NUM_ACTUATED = len(JOINT_NAMES)

# Hobby servo of this size class (e.g. KRS-788HV / VS-S092J): 0.14 s per 60 degrees, no load.
SERVO_MAX_SPEED_RAD_S = math.radians(60.0) / 0.14


@dataclasses.dataclass(frozen=True)
class PhysicsConfig:
    """Simulation settings, with the reason for each default.

    Attributes:
      timestep: physics step (s). 5 ms: the stiffest dynamics are the servos (kp 10 N m/rad on a
        reflected inertia of 5e-4 kg m^2, about 22 Hz) and the contact time constant (20 ms,
        MuJoCo's default solref, needs timestep <= half of it); 5 ms is stable for both with the
        implicitfast integrator and is 2.5x cheaper than MuJoCo's default 2 ms.
      iterations: constraint solver iterations. 4: Newton converges in 2-3 on foot-floor contacts;
        MJX runs a fixed count, so more is pure cost.
      ls_iterations: line-search iterations (MJX also runs these to the fixed count). 8.
      control_hz: servo update rate (Hz). 50 Hz, a hobby servo's PWM frame rate (20 ms); the via-
        point trajectory is sampled at this rate and held between updates, as on the real robot.
      friction_scale: multiplies the floor's and soles' sliding friction (0.8), for robustness runs.
      gain_scale: multiplies the servos' kp (and their kv, since both come from one servo).
    """

    timestep: float = 0.005
    iterations: int = 4
    ls_iterations: int = 8
    control_hz: float = 50.0
    friction_scale: float = 1.0
    gain_scale: float = 1.0

    def __post_init__(self):
        for name in ("timestep", "control_hz", "friction_scale", "gain_scale"):
            value = getattr(self, name)
            try:
                finite = math.isfinite(value)
            except TypeError:
                finite = False
            if not finite:
                raise ConfigError(f"physics.{name} must be a finite number, got {value!r}")
        if not self.control_hz > 0:
            raise ConfigError(f"physics.control_hz must be > 0, got {self.control_hz}")
        if not (1e-4 <= self.timestep <= 0.02):
            raise ConfigError(f"physics.timestep must be in [0.0001, 0.02] s, got {self.timestep}")
        if self.iterations < 1 or self.ls_iterations < 1:
            raise ConfigError("physics.iterations and physics.ls_iterations must be >= 1")
        steps = self.physics_steps_per_control
        if abs(steps * self.timestep * self.control_hz - 1.0) > 1e-6:
            raise ConfigError(
                f"physics.control_hz={self.control_hz} must divide 1/timestep="
                f"{1.0 / self.timestep:g} into a whole number of physics steps"
            )
        if self.friction_scale <= 0 or self.gain_scale <= 0:
            raise ConfigError("physics.friction_scale and physics.gain_scale must be > 0")

    @classmethod
    def from_mapping(cls, values: dict, source: str = "physics") -> "PhysicsConfig":
        """From a config file's ``physics:`` section; unknown keys and wrong types are errors."""
        fields = {f.name: f.type for f in dataclasses.fields(cls)}
        if not isinstance(values, dict):
            raise ConfigError(f"{source}: expected a mapping of physics settings")
        out = {}
        for key, value in values.items():
            if key not in fields:
                raise ConfigError(f"{source}.{key}: unknown key (known: {', '.join(fields)})")
            want = int if fields[key] in ("int", int) else float
            if isinstance(value, bool) or not isinstance(value, (int, float)) or (
                want is int and not isinstance(value, int)
            ):
                raise ConfigError(f"{source}.{key}: expected {want.__name__}, got {value!r}")
            out[key] = want(value)
        return cls(**out)

    @classmethod
    def from_file(cls, path) -> "PhysicsConfig":
        """The ``physics:`` section of a YAML config file (defaults for missing keys)."""
        import yaml

        from mjx_imitation.errors import InputFileError

        from mjx_imitation import config, resources

        resources.check_input_file(path, config.MAX_CONFIG_FILE_BYTES, "config")
        try:
            data = yaml.safe_load(Path(path).read_text()) or {}
        except FileNotFoundError:
            raise InputFileError(path, "no such config file") from None
        except yaml.YAMLError as err:
            line = getattr(getattr(err, "problem_mark", None), "line", None)
            raise InputFileError(path, f"not valid YAML: {err}", None if line is None else line + 1) from None
        except (OSError, UnicodeDecodeError) as err:
            reason = getattr(err, "strerror", None) or err
            raise InputFileError(path, f"cannot read the config file: {reason}") from None
        except Exception as err:  # noqa: BLE001 (nesting too deep, an integer too long, ...)
            raise InputFileError(path, f"not valid YAML: {resources.parse_failure(err)}") from None
        if not isinstance(data, dict):
            raise InputFileError(path, "expected a mapping at the top level")
        try:
            return cls.from_mapping(data.get("physics", {}))
        except ConfigError as err:
            raise InputFileError(path, str(err)) from None

    @property
    def physics_steps_per_control(self) -> int:
        return max(1, int(round(1.0 / (self.timestep * self.control_hz))))

    @property
    def control_dt(self) -> float:
        return self.physics_steps_per_control * self.timestep


def load_model(physics: PhysicsConfig | None = None, xml_path: str | Path = ROBOT_XML) -> mujoco.MjModel:
    """Compile the robot with the given physics settings: a fresh model the caller may modify.

    Compiled afresh on every call (about 1 ms): a caller that needs the model again keeps it.
    """
    physics = physics or PhysicsConfig()
    model = mujoco.MjModel.from_xml_path(str(xml_path))
    model.opt.timestep = physics.timestep
    model.opt.iterations = physics.iterations
    model.opt.ls_iterations = physics.ls_iterations
    model.geom_friction[:, 0] *= physics.friction_scale
    model.actuator_gainprm[:, 0] *= physics.gain_scale
    model.actuator_biasprm[:, 1:3] *= physics.gain_scale
    return model


def site_ids(model: mujoco.MjModel) -> np.ndarray:
    """Site ids of the 16 KINECT-named sites, in skeleton.JOINT_NAMES order: int [16]."""
    return np.array([model.site(name).id for name in skeleton.JOINT_NAMES], dtype=np.int32)


def joint_ranges_deg(model: mujoco.MjModel) -> dict[str, tuple[float, float]]:
    """Joint ranges (degrees) of the actuated joints, by name."""
    out = {}
    for name in JOINT_NAMES:
        lo, hi = model.jnt_range[model.joint(name).id]
        out[name] = (math.degrees(lo), math.degrees(hi))
    return out


def check_actuator_order(model: mujoco.MjModel) -> None:
    """The controller writes ctrl in JOINT_NAMES order and reads qpos[7:]; check both hold."""
    for i, name in enumerate(JOINT_NAMES):
        jid = model.joint(name).id
        if model.jnt_qposadr[jid] != 7 + i or model.actuator_trnid[i, 0] != jid:
            raise RuntimeError(f"robot model: joint/actuator {name} is not at index {i}")


def standing_qpos(model: mujoco.MjModel, joint_angles_rad: np.ndarray, data: mujoco.MjData | None = None) -> np.ndarray:
    """A full qpos [nq] with the given joint angles and the base lowered onto the floor.

    The base keeps its identity orientation and is placed so the lowest sole corner touches z = 0,
    which is how a robot is set down before a motion starts. ``data``: scratch MjData to reuse
    (its qpos and kinematics are overwritten); None makes one.
    """
    data = data if data is not None else mujoco.MjData(model)
    qpos = model.qpos0.copy()
    qpos[7:] = joint_angles_rad
    data.qpos[:] = qpos
    mujoco.mj_kinematics(model, data)
    lowest = np.inf
    for g in ("left_sole", "right_sole"):
        gid = model.geom(g).id
        half = model.geom_size[gid]
        corners = np.array(np.meshgrid([-1, 1], [-1, 1], [-1, 1])).reshape(3, -1).T * half
        world = data.geom_xpos[gid] + corners @ data.geom_xmat[gid].reshape(3, 3).T
        lowest = min(lowest, world[:, 2].min())
    qpos[2] -= lowest
    return qpos


# A fall, defined once for every engine and every caller: the torso leaves upright (its z axis
# more than 50 degrees from vertical) or the hip centre drops below 55% of its standing height,
# or the state is no longer finite (a diverged simulation counts as a fall, never a crash).
FALL_TILT_DEG = 50.0
FALL_HEIGHT_FRACTION = 0.55
NOMINAL_HIP_HEIGHT_M = 0.165


def fallen(torso_z_axis_z, hip_center_height, finite):
    """The fall rule on arrays (Python, numpy or jax values): True where fallen. Shapes broadcast."""
    tilt_limit = math.cos(math.radians(FALL_TILT_DEG))
    tilted = jnp.less(torso_z_axis_z, tilt_limit)
    low = jnp.less(hip_center_height, FALL_HEIGHT_FRACTION * NOMINAL_HIP_HEIGHT_M)
    return jnp.logical_or(jnp.logical_or(tilted, low), jnp.logical_not(finite))
