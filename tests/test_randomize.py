"""Domain randomisation while learning: the draws, the delay, and both engines playing the same
conditions (the MuJoCo C engine's scaled copies are the robustness set's models, bit for bit)."""

import dataclasses
import math

import jax
import jax.numpy as jnp
import numpy as np
import pytest

from conftest import PROJECT_ROOT
from mjx_imitation import config, engine_mujoco, playback, robot, robustness, rollout
from mjx_imitation._mjx import mjx
from mjx_imitation.errors import ConfigError
from mjx_imitation.learning import randomize, servo_limits, sweep, sweep_mujoco

QUICK = PROJECT_ROOT / "configs" / "quick.yaml"


def _rcfg(**kw):
    return dataclasses.replace(config.RandomizeConfig(enabled=True), **kw)


def test_draws_lie_in_their_ranges_and_the_current_trial_is_nominal():
    c = jax.device_get(randomize.draw(jax.random.PRNGKey(3), _rcfg(delay_ticks=(0, 2)), 400, 17))
    assert (c.friction[0], c.gain[0], c.mass[0], c.delay_ticks[0]) == (1.0, 1.0, 1.0, 0)
    assert not c.noise[0].any()
    for values, (lo, hi) in ((c.friction, (0.8, 1.2)), (c.gain, (0.8, 1.2)), (c.mass, (0.9, 1.1))):
        assert lo <= values[1:].min() and values[1:].max() <= hi
        assert values[1:].std() > 0.25 * (hi - lo) / math.sqrt(12)  # spread, not one value
    assert set(c.delay_ticks[1:].tolist()) == {0, 1, 2}
    assert c.noise.shape == (400, 17)
    assert abs(np.degrees(c.noise[1:]).std() - 0.5) < 0.02


def test_draws_are_a_pure_function_of_the_key():
    a, b, other = (jax.device_get(randomize.draw(jax.random.PRNGKey(k), _rcfg(), 9, 17)) for k in (5, 5, 6))
    for x, y, z in zip(a, b, other):
        np.testing.assert_array_equal(x, y)
    assert not np.array_equal(a.friction, other.friction)


def test_a_range_of_one_value_gives_that_value():
    c = jax.device_get(randomize.draw(jax.random.PRNGKey(0), _rcfg(friction=(1.1, 1.1), delay_ticks=(1, 1),
                                                                    initial_noise_deg=0.0), 5, 17))
    np.testing.assert_array_equal(c.friction[1:], np.float32(1.1))
    np.testing.assert_array_equal(c.delay_ticks, [0, 1, 1, 1, 1])
    assert not c.noise.any()


def test_delay_holds_the_start_then_shifts_the_commands():
    start = np.array([10.0, 20.0])
    commands = np.arange(10.0).reshape(5, 2)
    for ticks in (0, 1, 3):
        expected = robustness.delayed(start, commands, ticks)
        np.testing.assert_array_equal(randomize.delayed(jnp.asarray(start), jnp.asarray(commands), ticks), expected)
        np.testing.assert_array_equal(
            randomize.delayed_np(start[None], commands[None], np.array([ticks]))[0], expected)
    np.testing.assert_array_equal(robustness.delayed(start, commands, 1)[:2], [[10, 20], [0, 1]])


@pytest.mark.parametrize("override, message", [
    ("randomize.friction=[1.2, 0.8]", r"randomize\.friction: expected \[low, high\], numbers with 0\.05 <= low "
                                      r"<= high <= 20\.0, got \[1\.2, 0\.8\]"),
    ("randomize.mass=[0.9]", r"randomize\.mass: expected \[low, high\].*got \[0\.9\]"),
    ("randomize.delay_ticks=[0, 0.5]", r"randomize\.delay_ticks: expected \[low, high\], integers with 0 <= low "
                                       r"<= high <= 50, got \[0, 0\.5\]"),
    ("randomize.initial_noise_deg=11", r"randomize\.initial_noise_deg: must be in \[0, 10\] degrees, got 11\.0"),
])
def test_bad_ranges_are_refused(override, message):
    with pytest.raises(ConfigError, match=message):
        config.load(QUICK, [override])


@pytest.fixture(scope="module")
def world():
    cfg = config.load(QUICK, ["trial.walking_steps=2", "randomize.enabled=true", "learning.num_policies=5",
                              "engine=mujoco"])
    model = robot.load_model(cfg.physics)
    walk = playback.load_motion("walk", model)
    layout = sweep.ParameterLayout.of(walk, model, playback.listed_joints("walk"))
    spec = rollout.RolloutSpec.from_seconds(playback.default_seconds(walk, 2), cfg.physics)
    target = engine_mujoco.play_mujoco(model, walk, spec)["link_postures"].astype(np.float32)
    return cfg, model, layout, spec, target


def test_the_c_engine_scales_as_the_robustness_set_does(world):
    """A trial played with scales is the robustness replay of that condition, bit for bit."""
    cfg, model, layout, spec, _ = world
    walk = layout.viaset(layout.theta0())
    rcfg = config.RobustnessConfig(friction=(0.8, 1.2), gain=(1.2,), mass=(0.9, 1.1), delay_ticks=(1,))
    expected = robustness.replay(cfg.physics, walk, spec.seconds, rcfg)
    conds = robustness.conditions(rcfg)
    start, commands = rollout.mujoco_commands(walk, spec)
    starts = np.stack([start + c.noise for c in conds])
    cmds = randomize.delayed_np(np.stack([start] * len(conds)), np.stack([commands] * len(conds)),
                                np.array([c.delay_ticks for c in conds]))
    scales = tuple(np.array([getattr(c, k) for c in conds]) for k in ("friction", "gain", "mass"))
    with engine_mujoco.MujocoEngine(model, spec, threads=2) as engine:
        obs = engine.play(starts, cmds, scales=scales)
    fell = obs.fell.any(axis=1)
    end = np.where(fell, np.argmax(obs.fell, axis=1), obs.fell.shape[1] - 1)
    np.testing.assert_array_equal(fell, expected.fell)
    np.testing.assert_array_equal(obs.distance[np.arange(len(end)), end], expected.distance)


def test_a_randomised_update_plays_the_same_conditions_on_both_engines(world):
    """One update of one run, M = 5, on MJX and on MuJoCo C from the same key: the same draws reach
    both engines' physics (the trials' distances agree to float32-vs-float64 rounding, the falls
    exactly), and they change the trials (against the same update without randomisation)."""
    cfg, model, layout, spec, target = world
    limits = servo_limits.limits_of(model)
    runs = sweep.Runs.of(dataclasses.replace(cfg, sweep=dataclasses.replace(cfg.sweep, w_s=(0.5,),
                                                                             runs_per_weight=1, controls=(),
                                                                             baseline=False)))
    params = runs.learning_params(cfg)
    keys = sweep.run_keys(0, runs, sweep.LEARN_PHASE, 0)
    state = sweep.RunState(jnp.asarray(layout.theta0(), jnp.float32)[None], jnp.zeros(1, jnp.int32))
    mx, statics = mjx.put_model(model), rollout.RobotStatics.of(model)
    mjx_update = sweep.make_update(mx, statics, layout, spec, target, dataclasses.replace(cfg, chunks=1),
                                   limits=limits)
    _, m_mjx = mjx_update(state, params, keys)
    with sweep_mujoco.MujocoUpdate(model, layout, spec, target, cfg, threads=2) as update:
        _, m_c = update(state, params, keys)
        plain_cfg = dataclasses.replace(cfg, randomize=config.RandomizeConfig())
    with sweep_mujoco.MujocoUpdate(model, layout, spec, target, plain_cfg, threads=2) as plain:
        _, m_plain = plain(state, params, keys)
    m_mjx = jax.device_get(m_mjx)
    np.testing.assert_array_equal(m_mjx.trials_falls, m_c.trials_falls)
    np.testing.assert_allclose(m_mjx.trials_distance, m_c.trials_distance, atol=2e-3)
    np.testing.assert_allclose(m_mjx.distance, m_c.distance, atol=2e-3)
    assert m_c.distance == m_plain.distance  # the current trial plays the nominal robot
    assert abs(float(m_c.trials_distance[0] - m_plain.trials_distance[0])) > 1e-4
