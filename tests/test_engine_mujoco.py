"""The MuJoCo C trial engine: its observation, its memory bound, its determinism, and its agreement
with MJX on the same via-points.

One MJX program (96 trials of 4 walking steps, vmapped) is compiled once for the file; everything
else runs MuJoCo C.
"""

import math

import jax
import jax.numpy as jnp
import mujoco
import numpy as np
import pytest

from conftest import PROJECT_ROOT
from mjx_imitation import config, engine_mujoco, engines, evaluation, playback, robot, rollout
from mjx_imitation._mjx import mjx
from mjx_imitation.errors import ConfigError
from mjx_imitation.learning import sweep, sweep_mujoco

QUICK = PROJECT_ROOT / "configs" / "quick.yaml"
CALM_DEG, CALM_N = 0.5, 32  # perturbations that keep the stock walk far from a fall
NEAR_DEG, NEAR_N = 3.0, 64  # perturbations that make it fall in about a third of the trials


@pytest.fixture(scope="module")
def world():
    cfg = config.load(QUICK, ["trial.walking_steps=4", "engine=mujoco"])
    model = robot.load_model(cfg.physics)
    walk = playback.load_motion("walk", model)
    layout = sweep.ParameterLayout.of(walk, model, playback.listed_joints("walk"))
    spec = rollout.RolloutSpec.from_seconds(playback.default_seconds(walk, 4), cfg.physics)
    target = engine_mujoco.play_mujoco(model, walk, spec)["link_postures"].astype(np.float32)
    return cfg, model, layout, spec, target


def _perturbed(layout, eps_deg, n, seed):
    signs = np.random.default_rng(seed).integers(-1, 2, size=(n, layout.size))
    theta = layout.theta0() + signs * math.radians(eps_deg)
    return np.clip(theta, layout.lower, layout.upper).astype(np.float32)


@pytest.fixture(scope="module")
def both(world):
    """The same 96 parameter vectors (32 calm, 64 near a fall) evaluated by both engines."""
    cfg, model, layout, spec, target = world
    thetas = np.concatenate([_perturbed(layout, CALM_DEG, CALM_N, 1), _perturbed(layout, NEAR_DEG, NEAR_N, 2)])
    with sweep_mujoco.MujocoUpdate(model, layout, spec, target, cfg) as update:
        c = update.evaluate(thetas)
    mx, statics = mjx.put_model(model), rollout.RobotStatics.of(model)
    trial = lambda th: evaluation.trial(mx, statics, layout.viaset(th), spec, jnp.asarray(target), "posture",
                                        "before_fall")
    j = jax.device_get(jax.jit(jax.vmap(trial))(thetas))
    return thetas, c, j


def test_engine_trial_is_the_single_playback(world):
    """play_mujoco (export, play, render, robustness) is one row of the engine's batch."""
    cfg, model, layout, spec, _ = world
    walk = layout.viaset(layout.theta0())
    single = engine_mujoco.play_mujoco(model, walk, spec)
    start, commands = rollout.mujoco_commands(walk, spec)
    with engine_mujoco.MujocoEngine(model, spec, threads=2) as engine:
        batch = engine.play(np.stack([start] * 3), np.stack([commands] * 3))
    for field in rollout.Trajectory._fields:
        for i in range(3):
            np.testing.assert_array_equal(getattr(batch, field)[i], single[field], err_msg=field)


def test_frames_carry_the_engine_observation(world):
    """mujoco_frames (render, viewers) yields T + 1 states with the engine's distance and fall."""
    cfg, model, layout, spec, _ = world
    walk = layout.viaset(layout.theta0())
    start, commands = rollout.mujoco_commands(walk, spec)
    frames = [(f.step, f.distance, f.fell, f.data.qpos.copy()) for f in
              engine_mujoco.mujoco_frames(model, start, commands, spec)]
    traj = engine_mujoco.play_mujoco(model, walk, spec)
    assert [f[0] for f in frames] == list(range(spec.num_control_steps + 1))
    np.testing.assert_array_equal([f[1] for f in frames[1:]], traj["distance"])
    # each frame's kinematics are the engine's observation, exactly
    model_data = [f for f in engine_mujoco.mujoco_frames(model, start, commands, spec)]
    assert len(model_data) == len(frames)
    tb = model.body("torso").id
    xpos = np.array([f.data.xpos[tb].copy() for f in engine_mujoco.mujoco_frames(model, start, commands, spec)][1:])
    np.testing.assert_array_equal(xpos, traj["base_pos"])


def test_results_do_not_depend_on_threads_or_memory_chunks(world):
    cfg, model, layout, spec, target = world
    thetas = _perturbed(layout, NEAR_DEG, 12, 3)
    results = []
    for threads, memory in ((1, engine_mujoco.DEFAULT_MEMORY_BYTES), (2, engine_mujoco.DEFAULT_MEMORY_BYTES),
                            (2, 5 * engine_mujoco.trial_bytes(model, spec))):
        with sweep_mujoco.MujocoUpdate(model, layout, spec, target, cfg, threads=threads,
                                       memory_bytes=memory) as update:
            assert update.engine.chunk == (5 if memory < 1e8 else update.engine.chunk)
            results.append(update.evaluate(thetas))
    for other in results[1:]:
        for (path, a), b in zip(jax.tree_util.tree_flatten_with_path(other)[0], jax.tree.leaves(results[0])):
            np.testing.assert_array_equal(a, b, err_msg=jax.tree_util.keystr(path))


def test_a_trial_that_does_not_fit_the_memory_budget_is_refused(world):
    _, model, _, spec, _ = world
    need = engine_mujoco.trial_bytes(model, spec)
    assert need == 8 * (17 + 58) * spec.physics_steps  # controls and sensors, float64, every physics step
    assert engine_mujoco.chunk_trials(model, spec, 10 * need) == 10
    with pytest.raises(ConfigError, match=r"engine_memory_gb: one trial of 2 s needs 0\.000 GB of trajectory "
                                          r"memory, more than the 0\.000 GB allowed"):
        engine_mujoco.chunk_trials(model, spec, need - 1)


def test_engines_agree_on_walks_far_from_a_fall(both):
    """Far from a fall the engines differ only by float32 (MJX) against float64 (MuJoCo C)
    arithmetic: over 2 s the rounding grows through the contacts to about 1 mm of distance (1.03 mm
    at most in these 32 trials), 1e-4 of Eq. 2's S_m (7.3e-5) and 1e-2 of the motion S_m (0.011:
    it divides by the small variance of the demonstrated motion), so 2 mm, 2e-4 and 0.025 bound
    them with room."""
    _, c, j = both
    calm = slice(0, CALM_N)
    assert not c.fell[calm].any() and not j.fell[calm].any()
    np.testing.assert_allclose(c.distance[calm], j.distance[calm], atol=2e-3)
    np.testing.assert_allclose(c.similarity[calm], j.similarity[calm], atol=2e-4)
    np.testing.assert_allclose(c.similarities["motion"][calm], j.similarities["motion"][calm], atol=0.025)
    np.testing.assert_array_equal(c.fall_time[calm], j.fall_time[calm])


def test_engines_fall_rates_agree_near_a_fall(both):
    """Near a fall single outcomes differ (the rounding decides), but the fall rates over 64
    perturbed trials agree within 2 standard errors of their difference."""
    _, c, j = both
    near = slice(CALM_N, CALM_N + NEAR_N)
    pc, pj = c.fell[near].mean(), j.fell[near].mean()
    assert 0.05 < pc < 0.8 and 0.05 < pj < 0.8, (pc, pj)  # the set really is near a fall
    pooled = (pc + pj) / 2
    se = math.sqrt(2 * pooled * (1 - pooled) / NEAR_N)
    assert abs(pc - pj) <= 2 * se, (pc, pj, se)


def test_a_diverged_frame_is_a_fall_observed_at_the_last_finite_frame():
    first = np.zeros((1, engine_mujoco.NUM_SENSORS))
    sites = np.zeros((16, 3))
    sites[:, 2] = 0.16
    sites[10], sites[13] = [-0.02, 0, 0.16], [0.02, 0, 0.16]  # HIP_LEFT, HIP_RIGHT
    for k, v in ((11, [-0.02, 0, 0.08]), (14, [0.02, 0, 0.08]), (1, [0, 0, 0.2])):
        sites[k] = v
    frame = np.concatenate([sites.ravel(), [0.0, 0, 0.16], [1.0, 0, 0], [0, 0, 1.0], [0.0]])
    first[0] = frame
    step = np.zeros(engine_mujoco.NUM_SENSORS)
    step[48] = 0.01  # the torso moves 1 cm forward (+x) a control step
    frames = np.stack([frame + k * step for k in range(1, 5)])[None]
    frames[0, 2, 5] = np.nan
    frames[0, 3] = np.inf
    obs = engine_mujoco.observe(frames, first)
    np.testing.assert_array_equal(obs.fell[0], [False, False, True, True])
    np.testing.assert_allclose(obs.distance[0], [0.01, 0.02, 0.02, 0.02])
    assert np.all(np.isfinite(obs.link_postures))


def test_auto_engine_follows_the_platform():
    assert engines.resolve("auto") == ("mujoco", "JAX sees no GPU (engine: auto)")  # tests run on CPU
    assert engines.resolve("mjx") == ("mjx", "set by the config (engine)")
    with pytest.raises(ConfigError, match="engine: expected one of auto, mjx, mujoco, got 'physx'"):
        config.load(QUICK, ["engine=physx"])
    with pytest.raises(ConfigError, match="engine_threads: must be 0"):
        config.load(QUICK, ["engine_threads=-1"])


def test_a_diverging_simulation_is_a_fall():
    """mujoco.rollout stops a trial at its first warning and repeats its last state: the clock
    sensor shows it, and the engine counts a fall there, observed at the last good frame, as MJX
    freezes a diverged state. (Explicit Euler with negative damping blows up at once.)"""
    physics = robot.PhysicsConfig(timestep=0.02, gain_scale=1e6)
    model = robot.load_model(physics)
    model.opt.integrator = mujoco.mjtIntegrator.mjINT_EULER
    model.dof_damping[:] = -50.0
    spec = rollout.RolloutSpec.from_seconds(1.0, physics)
    start, commands = rollout.mujoco_commands(playback.load_motion("walk", model), spec)
    obs = engine_mujoco.play_commands(model, start, commands, spec)
    k = int(np.argmax(obs.fell[0]))
    assert obs.fell[0].any() and k < 10 and obs.fell[0, k:].all()
    assert np.all(np.isfinite(obs.distance)) and np.all(np.isfinite(obs.link_postures))
    np.testing.assert_array_equal(obs.distance[0, 10:], obs.distance[0, 9])  # frozen at the last good frame


def test_a_stopped_clock_is_a_fall():
    first = np.zeros((1, engine_mujoco.NUM_SENSORS))
    first[0, 51], first[0, 56] = 1.0, 1.0  # torso x axis forward, z axis up
    first[0, 2] = 0.16  # the hip centre at its standing height
    frames = np.repeat(first[None], 4, axis=1)
    frames[0, :, 48] = [0.01, 0.02, 0.03, 0.03]  # forward 1 cm a step, then frozen
    frames[0, :, engine_mujoco._CLOCK] = [0.015, 0.035, 0.055, 0.055]  # the rollout stopped at step 3
    obs = engine_mujoco.observe(frames, first, np.array([0.015, 0.035, 0.055, 0.075]), 0.005)
    np.testing.assert_array_equal(obs.fell[0], [False, False, False, True])
    np.testing.assert_allclose(obs.distance[0], [0.01, 0.02, 0.03, 0.03])
