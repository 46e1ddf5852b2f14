"""The robustness set: its conditions, and the two engines' agreement over it.

One MJX program (the 36 conditions of 2 s trials, vmapped) is compiled for the file.
"""

import math

import numpy as np
import pytest

from mjx_imitation import config, playback, robot, robustness, rollout
from mjx_imitation.errors import ConfigError
from mjx_imitation.learning import sweep

SECONDS = 2.0


def test_the_default_set_has_36_conditions_in_a_fixed_order():
    rcfg = config.RobustnessConfig()
    conds = robustness.conditions(rcfg)
    assert len(conds) == 36
    assert (conds[0].friction, conds[0].gain, conds[0].mass, conds[0].delay_ticks) == (0.8, 0.8, 0.9, 0)
    assert (conds[1].delay_ticks, conds[2].mass, conds[-1].friction) == (1, 1.1, 1.2)
    noise = np.stack([c.noise for c in conds])
    assert noise.shape == (36, robot.NUM_ACTUATED)
    assert abs(np.std(noise) - math.radians(0.5)) < math.radians(0.1)
    np.testing.assert_array_equal(noise, np.stack([c.noise for c in robustness.conditions(rcfg)]))  # seeded
    assert not np.allclose(noise[0], noise[1])


def test_a_delay_holds_the_start_for_its_ticks():
    start = np.array([0.0, 1.0])
    commands = np.array([[1.0, 1.0], [2.0, 2.0], [3.0, 3.0]])
    np.testing.assert_array_equal(robustness.delayed(start, commands, 0), commands)
    np.testing.assert_array_equal(robustness.delayed(start, commands, 1), [[0, 1], [1, 1], [2, 2]])


def test_condition_model_scales_friction_gain_and_mass():
    physics = robot.PhysicsConfig()
    base = robot.load_model(physics)
    c = robustness.Condition(1.2, 0.8, 1.1, 0, np.zeros(robot.NUM_ACTUATED))
    m = robustness.condition_model(physics, c)
    np.testing.assert_allclose(m.geom_friction[:, 0], base.geom_friction[:, 0] * 1.2)
    np.testing.assert_allclose(m.actuator_gainprm[:, 0], base.actuator_gainprm[:, 0] * 0.8)
    np.testing.assert_allclose(m.body_mass, base.body_mass * 1.1)


def test_robustness_config_errors():
    with pytest.raises(ConfigError, match=r"robustness.delay_ticks\[0\]: a delay must be an integer in \[0, 50\]"):
        config.load(None, ["robustness.delay_ticks=[-1]"])
    with pytest.raises(ConfigError, match=r"robustness.mass\[1\]: a scale must be a number in \[0.05, 20.0\], got 0"):
        config.load(None, ["robustness.mass=[1.0, 0]"])


def test_the_stock_walk_keeps_walking_over_the_set():
    physics = robot.PhysicsConfig()
    walk = playback.load_motion("walk")
    rep = robustness.replay(physics, walk, 5.0, config.RobustnessConfig())
    assert rep.fall_fraction == 0.0 and rep.distance_mean > 0.1  # the stock walk: 0.16 m in 10 steps
    doc = rep.to_json()
    assert doc["conditions"] == 36 and len(doc["fell"]) == 36 and doc["engine"] == "mujoco"
    assert rep.summary().startswith("falls in 0 of 36 conditions (0.0% +- 0.0%), D 0.")


@pytest.fixture(scope="module")
def fragile():
    """A perturbed walk that falls in part of the set (the first of a few seeded perturbations
    whose MuJoCo C fall fraction is between 20% and 80%)."""
    physics = robot.PhysicsConfig()
    model = robot.load_model(physics)
    walk = playback.load_motion("walk", model)
    layout = sweep.ParameterLayout.of(walk, model, playback.listed_joints("walk"))
    rcfg = config.RobustnessConfig()
    for seed in range(20):
        signs = np.random.default_rng(seed).integers(-1, 2, size=layout.size)
        theta = np.clip(layout.theta0() + signs * math.radians(2.5), layout.lower, layout.upper)
        viaset = layout.viaset(np.asarray(theta, np.float32))
        c = robustness.replay(physics, viaset, SECONDS, rcfg)
        if 0.2 <= c.fall_fraction <= 0.8:
            return physics, viaset, rcfg, c
    pytest.fail("no fragile walk among 20 perturbations")


def test_engines_agree_over_the_set_within_two_standard_errors(fragile):
    physics, viaset, rcfg, c = fragile
    j = robustness.replay(physics, viaset, SECONDS, rcfg, engine="mjx")
    assert j.engine == "mjx" and len(j.fell) == 36
    n = len(c.fell)
    pooled = (c.fall_fraction + j.fall_fraction) / 2
    se = math.sqrt(2 * pooled * (1 - pooled) / n)
    assert abs(c.fall_fraction - j.fall_fraction) <= 2 * se, (c.fall_fraction, j.fall_fraction, se)
    # where neither fell, the distances agree as the engines' trials do far from a fall
    both = ~c.fell & ~j.fell
    assert both.any()
    np.testing.assert_allclose(c.distance[both], j.distance[both], atol=0.05)


def test_scaled_mjx_model_matches_the_condition_model():
    from mjx_imitation._mjx import mjx

    physics = robot.PhysicsConfig()
    c = robustness.Condition(0.8, 1.2, 0.9, 0, np.zeros(robot.NUM_ACTUATED))
    mx = rollout.scaled_model(mjx.put_model(robot.load_model(physics)), 0.8, 1.2, 0.9)
    m = robustness.condition_model(physics, c)
    for field in ("geom_friction", "actuator_gainprm", "actuator_biasprm", "body_mass", "body_inertia"):
        np.testing.assert_allclose(np.asarray(getattr(mx, field)), getattr(m, field), rtol=1e-6, err_msg=field)
