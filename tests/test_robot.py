"""The robot model: size, joints, servos, sites, standing pose, fall rule (MuJoCo C)."""

import math

import mujoco
import numpy as np
import pytest

from mjx_imitation import robot, skeleton
from mjx_imitation.errors import ConfigError


@pytest.fixture(scope="module")
def model():
    return robot.load_model()


def test_size_and_mass(model):
    data = mujoco.MjData(model)
    qpos = robot.standing_qpos(model, np.zeros(robot.NUM_ACTUATED))
    data.qpos[:] = qpos
    mujoco.mj_forward(model, data)
    head = model.geom("head").id
    top = data.geom_xpos[head][2] + model.geom_size[head][0]
    assert 0.32 <= top <= 0.36, top
    assert 1.2 <= model.body_subtreemass[model.body("torso").id] <= 1.4


def test_joints_actuators_and_servo_limits(model):
    hinges = [model.joint(i).name for i in range(model.njnt) if model.jnt_type[i] == mujoco.mjtJoint.mjJNT_HINGE]
    assert tuple(hinges) == robot.JOINT_NAMES and len(hinges) == 17
    assert model.jnt_type[0] == mujoco.mjtJoint.mjJNT_FREE
    robot.check_actuator_order(model)
    np.testing.assert_allclose(model.actuator_forcerange, [[-0.9, 0.9]] * 17)
    assert np.all(model.dof_damping[6:] > 0) and np.all(model.dof_armature[6:] > 0)
    assert np.all(model.jnt_limited[1:])
    assert robot.SERVO_MAX_SPEED_RAD_S == pytest.approx(math.radians(60) / 0.14)


def test_sixteen_kinect_sites(model):
    ids = robot.site_ids(model)
    assert [model.site(i).name for i in ids] == list(skeleton.JOINT_NAMES)


def test_physics_config_written_into_model():
    phys = robot.PhysicsConfig(timestep=0.004, iterations=3, ls_iterations=5, control_hz=50.0,
                               friction_scale=1.2, gain_scale=0.8)
    m = robot.load_model(phys)
    base = robot.load_model()
    assert m.opt.timestep == 0.004 and m.opt.iterations == 3 and m.opt.ls_iterations == 5
    np.testing.assert_allclose(m.geom_friction[:, 0], 1.2 * base.geom_friction[:, 0])
    np.testing.assert_allclose(m.actuator_gainprm[:, 0], 0.8 * base.actuator_gainprm[:, 0])
    assert phys.physics_steps_per_control == 5
    # load_model returns a fresh model: changing it does not change the next one.
    m.opt.timestep = 0.01
    assert robot.load_model(phys).opt.timestep == 0.004


def test_bad_physics_config():
    with pytest.raises(ConfigError, match="must divide"):
        robot.PhysicsConfig(timestep=0.005, control_hz=30.0)
    with pytest.raises(ConfigError, match="timestep"):
        robot.PhysicsConfig(timestep=0.5)


def test_standing_qpos_puts_soles_on_floor(model):
    data = mujoco.MjData(model)
    angles = np.radians(np.array([0, 10, 8, 0, -10, 8, 0, 0, 20, 40, 20, 0, 0, 25, 45, 20, 0], float))
    data.qpos[:] = robot.standing_qpos(model, angles)
    mujoco.mj_forward(model, data)
    zs = []
    for g in ("left_sole", "right_sole"):
        gid = model.geom(g).id
        zs.append(data.geom_xpos[gid][2] - model.geom_size[gid][2])
    assert min(zs) == pytest.approx(0.0, abs=1e-9)


def test_fall_rule():
    assert not bool(robot.fallen(1.0, 0.16, True))
    assert bool(robot.fallen(math.cos(math.radians(60)), 0.16, True))  # tilted
    assert bool(robot.fallen(1.0, 0.05, True))  # low
    assert bool(robot.fallen(1.0, 0.16, False))  # diverged
    out = robot.fallen(np.array([1.0, 0.2]), np.array([0.16, 0.16]), np.array([True, True]))
    assert list(np.asarray(out)) == [False, True]


def test_configs_physics_yaml_matches_the_defaults():
    from conftest import PROJECT_ROOT

    assert robot.PhysicsConfig.from_file(PROJECT_ROOT / "configs" / "physics.yaml") == robot.PhysicsConfig()


def test_physics_config_file_errors(tmp_path):
    from mjx_imitation.errors import InputFileError

    f = tmp_path / "c.yaml"
    f.write_text("physics:\n  timestep: 0.005\n  iterationz: 3\n")
    with pytest.raises(InputFileError, match=r"physics.iterationz: unknown key"):
        robot.PhysicsConfig.from_file(f)
    f.write_text("physics:\n  iterations: 2.5\n")
    with pytest.raises(InputFileError, match=r"physics.iterations: expected int, got 2.5"):
        robot.PhysicsConfig.from_file(f)
