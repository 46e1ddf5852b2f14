"""The servo's limits on a via-point curve: exact extremes, and the projection learning goes through.

Hand-made curves break each limit (speed inside a segment, the range between via-points, the loop
seam); the reference is the curve sampled densely (viapoints.sample, float64).
"""

import jax
import jax.numpy as jnp
import numpy as np
import pytest

from conftest import PROJECT_ROOT
from mjx_imitation import config, evaluation, playback, robot, viapoints
from mjx_imitation.learning import servo_limits, sweep


def _set(times, angles, period=None, rule="neighbours"):
    return viapoints.ViaPointSet(times=np.asarray(times, np.float64), angles=np.asarray(angles, np.float64)[:, None],
                                 period=period, loop=period is not None, velocity_rule=rule)


def _sampled(viaset, n=200_001):
    end = viaset.period if viaset.loop else viaset.times[-1]
    ts = np.linspace(viaset.times[0], end, n)
    with jax.enable_x64(True):
        ang, vel = viapoints.sample(viaset, ts, with_velocity=True)
    return np.abs(np.asarray(vel)).max(axis=0), np.asarray(ang).min(axis=0), np.asarray(ang).max(axis=0)


def _limits(speed, lo, hi):
    return servo_limits.Limits(jnp.asarray([speed]), jnp.asarray([lo]), jnp.asarray([hi]))


@pytest.mark.parametrize("period,rule", [(None, "neighbours"), (1.3, "neighbours"), (None, "zero"), (1.3, "zero")])
def test_extremes_are_exact(period, rule):
    rng = np.random.default_rng(0)
    times = np.cumsum(rng.uniform(0.05, 0.2, 9)) - 0.05
    angles = rng.normal(0, 0.5, (9, 3))
    viaset = viapoints.ViaPointSet(times=times, angles=angles, period=period, loop=period is not None,
                                   velocity_rule=rule)
    with jax.enable_x64(True):
        ext = servo_limits.extremes(viaset)
    speed, lo, hi = _sampled(viaset)
    np.testing.assert_allclose(np.asarray(ext.max_speed), speed, rtol=1e-6)
    np.testing.assert_allclose(np.asarray(ext.min_angle), lo, atol=1e-9)
    np.testing.assert_allclose(np.asarray(ext.max_angle), hi, atol=1e-9)


def test_speed_inside_a_segment():
    """0 -> 1 rad in 0.1 s, at rest at both ends: the cubic peaks at 1.5 x 1 / 0.1 = 15 rad/s."""
    viaset = _set([0.0, 0.1], [0.0, 1.0])
    ext = servo_limits.extremes(viaset)
    assert float(ext.max_speed[0]) == pytest.approx(15.0, rel=1e-6)
    limits = _limits(robot.SERVO_MAX_SPEED_RAD_S, -2.0, 2.0)
    assert not bool(servo_limits.feasible(viaset, limits)[0])
    anchor = _set([0.0, 0.1], [0.5, 0.5])  # a held pose
    out = servo_limits.project_toward(anchor, viaset, limits)
    # pulled toward 0.5 until the peak is the limit: 0.5 -/+ 0.5 lam with 15 lam = 7.48
    lam = robot.SERVO_MAX_SPEED_RAD_S / 15.0
    np.testing.assert_allclose(np.asarray(out.angles)[:, 0], [0.5 - 0.5 * lam, 0.5 + 0.5 * lam], atol=1e-6)
    assert bool(servo_limits.feasible(out, limits)[0])


def test_range_between_viapoints():
    """Uneven spacing makes the curve overshoot its highest via-point, which a clip of the
    via-points cannot see."""
    viaset = _set([0.0, 0.5, 0.6], [0.0, 1.0, 0.9], period=1.0)
    ext = servo_limits.extremes(viaset)
    assert float(ext.max_angle[0]) > 1.0 + 1e-3
    limits = _limits(100.0, -1.0, 1.0)  # every via-point inside, the curve not
    assert not bool(servo_limits.feasible(viaset, limits)[0])
    anchor = _set([0.0, 0.5, 0.6], [0.0, 0.0, 0.0], period=1.0)
    out = servo_limits.project_toward(anchor, viaset, limits)
    assert float(servo_limits.extremes(out).max_angle[0]) == pytest.approx(1.0, abs=1e-6)


def test_the_loop_seam_counts():
    """Slow everywhere but from the last via-point back to the first (0.5 rad in 0.02 s)."""
    loop = _set([0.0, 0.4, 0.8], [0.0, 0.1, 0.5], period=0.82, rule="zero")
    line = _set([0.0, 0.4, 0.8], [0.0, 0.1, 0.5], rule="zero")
    limits = _limits(robot.SERVO_MAX_SPEED_RAD_S, -2.0, 2.0)
    assert bool(servo_limits.feasible(line, limits)[0])
    assert not bool(servo_limits.feasible(loop, limits)[0])
    assert float(servo_limits.extremes(loop).max_speed[0]) == pytest.approx(1.5 * 0.5 / 0.02, rel=1e-6)


def test_a_feasible_proposal_is_left_as_it_is():
    anchor = _set([0.0, 0.5, 1.0], [0.0, 0.1, 0.0], period=1.5)
    proposal = _set([0.0, 0.5, 1.0], [0.01, 0.12, -0.02], period=1.5)
    limits = _limits(robot.SERVO_MAX_SPEED_RAD_S, -2.0, 2.0)
    out = servo_limits.project_toward(anchor, proposal, limits)
    np.testing.assert_array_equal(np.asarray(out.angles), np.asarray(jnp.asarray(proposal.angles)))


def test_joints_are_projected_one_by_one():
    anchor = viapoints.ViaPointSet(times=np.array([0.0, 0.1]), angles=np.zeros((2, 2)))
    proposal = viapoints.ViaPointSet(times=np.array([0.0, 0.1]), angles=np.array([[0.0, 0.0], [1.0, 0.1]]))
    limits = servo_limits.Limits(jnp.full(2, 7.0), jnp.full(2, -2.0), jnp.full(2, 2.0))
    out = np.asarray(servo_limits.project_toward(anchor, proposal, limits).angles)
    assert out[1, 1] == pytest.approx(0.1)  # 1.5 rad/s: untouched
    assert out[1, 0] == pytest.approx(7.0 / 15.0, abs=1e-6)  # shortened to the limit


def test_every_set_learning_plays_or_steps_to_is_inside_the_limits():
    """Perturbations of 25 deg on every parameter of the stock walk break the speed limit and
    ranges; the learner's asked sets and its step stay inside, at every instant."""
    cfg = config.load(PROJECT_ROOT / "configs" / "quick.yaml", ["learning.epsilon_deg=25", "learning.eta_deg=25"])
    model = robot.load_model(cfg.physics)
    walk = playback.load_motion("walk", model)
    layout = sweep.ParameterLayout.of(walk, model, playback.listed_joints("walk"))
    limits = servo_limits.limits_of(model)
    learner = sweep.make_learner(layout, cfg, 8, limits=limits)
    raw = sweep.make_learner(layout, config.load(cfg, ["learning.servo_limits=false"]), 8)
    theta = jnp.asarray(layout.theta0(), jnp.float32)
    key = jax.random.PRNGKey(0)
    # checked against the limits themselves, without the projection's margins
    true = servo_limits.Limits(limits.max_speed / (1 - servo_limits.SPEED_MARGIN),
                               limits.lower - servo_limits.RANGE_MARGIN_RAD, limits.upper + servo_limits.RANGE_MARGIN_RAD)
    inside = lambda th: np.asarray(jax.vmap(lambda t: servo_limits.feasible(layout.viaset(t), true))(th))
    thetas, signs = jax.jit(learner.ask)(theta, key)
    unprojected, _ = jax.jit(raw.ask)(theta, key)
    assert not inside(unprojected[1:]).all()  # the test does break the limits
    assert inside(thetas).all()
    n = 9  # the current set and M = 8 perturbed ones, distances rising so some parameters win
    results = evaluation.TrialResult(
        distance=jnp.linspace(0.0, 0.2, n), fell=jnp.zeros(n, bool), fall_time=jnp.ones(n),
        similarity=jnp.linspace(0.9, 0.95, n),
        similarities={"posture": jnp.linspace(0.9, 0.95, n), "motion": jnp.linspace(0.1, 0.5, n)},
        upright_fraction=jnp.ones(n))
    params = sweep.RunParams(*(jnp.float32(v) for v in (0.5, 0.5, 1.0, 0.0, 0.0)))
    new_theta, _, metrics = jax.jit(learner.tell)(theta, jnp.int32(0), params, signs, results)
    assert inside(new_theta[None]).all()
    assert int(metrics.moved_up) + int(metrics.moved_down) > 0  # it did step
    assert inside(jnp.asarray(layout.theta_of(walk), jnp.float32)[None]).all()  # learning starts inside


def test_nearly_quadratic_segments_in_float32():
    """The neighbours rule is exact for a parabola, so a curve sampled from one has segments whose
    velocity is nearly linear (A ~ 1e-7 after float32 rounding): their turning point must still
    be found (the stable root), or a range violation between via-points would pass."""
    rng = np.random.default_rng(3)
    worst = 0.0
    for _ in range(50):
        times = np.sort(rng.uniform(0, 1, 7)).astype(np.float32)
        times[0] = 0.0
        c = rng.uniform(0.1, 0.9)
        angles = (-(times - c) ** 2 * rng.uniform(1, 5)).astype(np.float32)[:, None]
        viaset = viapoints.ViaPointSet(times=jnp.asarray(times), angles=jnp.asarray(angles))
        got = float(servo_limits.extremes(viaset).max_angle[0])
        ref = _sampled(viapoints.ViaPointSet(times=times.astype(np.float64), angles=angles.astype(np.float64)))[2][0]
        worst = max(worst, ref - got)
    assert worst < 1e-5, worst
