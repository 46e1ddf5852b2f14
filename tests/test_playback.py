"""The repertoire really performs, in MuJoCo C and in MJX (batched), and the two engines agree.

One MJX compilation serves the whole file: the stock walk is rolled out as one vmapped batch
over nine friction/gain variants (+-20%), plus one via-point set poisoned with NaN.
"""

import dataclasses

import jax
import jax.numpy as jnp
import numpy as np
import pytest

from mjx_imitation import engine_mujoco, playback, robot, rollout, viapoints
from mjx_imitation._mjx import mjx

SCALES = [(f, g) for f in (0.8, 1.0, 1.2) for g in (0.8, 1.0, 1.2)]
STOCK = SCALES.index((1.0, 1.0))


def _walk_ok(result: dict):
    assert not result["fell"], result
    assert result["steps"] == 10
    assert result["distance_m"] >= 0.10, result
    assert result["max_heading_drift_deg"] < 15.0, result


@pytest.mark.parametrize("friction,gain", SCALES)
def test_stock_walk_walks_in_mujoco_c(friction, gain):
    phys = robot.PhysicsConfig(friction_scale=friction, gain_scale=gain)
    _walk_ok(playback.play("walk", steps=10, engine="mujoco", physics=phys))


@pytest.mark.parametrize("motion,seconds", [("stand", 10.0), ("bow", None), ("wave_right", None), ("wave_left", None),
                                            ("wave_right_sweep", None), ("wave_left_sweep", None)])
def test_other_motions_do_not_fall_in_mujoco_c(motion, seconds):
    result = playback.play(motion, seconds=seconds, engine="mujoco")
    assert not result["fell"], result
    assert result["steps"] is None
    assert abs(result["distance_m"]) < 0.02  # they stay where they are
    if motion == "stand":
        assert result["sim_seconds"] == pytest.approx(10.0)


@pytest.mark.parametrize("style", ["", "_sweep"])
def test_waves_are_mirror_images(style):
    r = playback.play("wave_right" + style, engine="mujoco")
    l = playback.play("wave_left" + style, engine="mujoco")
    assert r["heading_deg"] == pytest.approx(-l["heading_deg"], abs=1e-6)
    assert r["lateral_m"] == pytest.approx(-l["lateral_m"], abs=1e-9)


@pytest.fixture(scope="module")
def mjx_batch():
    """Stock walk x 9 model variants + one NaN set, 10 steps, one vmapped MJX program."""
    physics = robot.PhysicsConfig()
    model = robot.load_model(physics)
    mx = mjx.put_model(model)
    statics = rollout.RobotStatics.of(model)
    walk = playback.load_motion("walk", model)
    spec = rollout.RolloutSpec.from_seconds(playback.default_seconds(walk, 10), physics)
    poisoned = np.array(walk.angles)
    poisoned[3, 9] = np.nan
    # from_arrays/load refuse NaN (as they should); build the poisoned set directly.
    sets = [walk] * len(SCALES) + [dataclasses.replace(walk, angles=poisoned)]
    batch = viapoints.stack(sets)
    fs = jnp.asarray([f for f, _ in SCALES] + [1.0])
    gs = jnp.asarray([g for _, g in SCALES] + [1.0])
    fn = jax.jit(lambda v, f, g: rollout.batched_rollout(mx, statics, v, spec, f, g))
    traj = jax.device_get(fn(batch, fs, gs))
    return walk, spec, model, {k: np.asarray(v) for k, v in traj._asdict().items()}


def _summary(walk, spec, traj, i):
    return playback.summarize(walk, {k: v[i] for k, v in traj.items()}, spec, "mjx")


@pytest.mark.parametrize("index", range(len(SCALES)))
def test_stock_walk_walks_in_mjx_batched_over_model_variants(mjx_batch, index):
    walk, spec, _, traj = mjx_batch
    _walk_ok(_summary(walk, spec, traj, index))


def test_nan_state_is_a_fall_not_a_crash(mjx_batch):
    walk, spec, _, traj = mjx_batch
    nan = {k: v[-1] for k, v in traj.items()}
    assert nan["fell"][-1]
    for key in ("base_pos", "heading", "distance", "link_postures"):
        assert np.all(np.isfinite(nan[key])), key


def test_trajectory_fields(mjx_batch):
    walk, spec, _, traj = mjx_batch
    T = spec.num_control_steps
    assert traj["base_pos"].shape == (len(SCALES) + 1, T, 3)
    assert traj["link_postures"].shape == (len(SCALES) + 1, T, 11, 3)
    norms = np.linalg.norm(traj["link_postures"][STOCK], axis=-1)
    np.testing.assert_allclose(norms, 1.0, atol=1e-5)
    # Standing robot: legs point down, the spine points up in the hip frame.
    phi0 = traj["link_postures"][STOCK, 0]
    assert phi0[0, 2] > 0.95 and phi0[8, 2] < -0.9 and phi0[10, 2] < -0.9


def test_mjx_and_mujoco_c_agree_over_the_first_second(mjx_batch):
    """Same commands, same model: base trajectories agree within 5 mm over the first second
    (MJX runs float32 on CPU/GPU, MuJoCo C float64; contact solver details differ slightly)."""
    walk, spec, model, traj = mjx_batch
    ref = engine_mujoco.play_mujoco(model, walk, spec)
    one_second = int(round(1.0 / spec.control_dt))
    diff = np.abs(traj["base_pos"][STOCK, :one_second] - ref["base_pos"][:one_second])
    assert diff.max() < 5e-3, diff.max()
    heading_diff = np.degrees(np.abs(traj["heading"][STOCK, :one_second] - ref["heading"][:one_second]))
    assert heading_diff.max() < 1.0
    # And over the whole 10 steps the distance agrees to 15%.
    assert traj["distance"][STOCK, -1] == pytest.approx(ref["distance"][-1], rel=0.15)


def test_initial_state_matches_c_standing_pose(mjx_batch):
    walk, spec, model, _ = mjx_batch
    statics = rollout.RobotStatics.of(model)
    mx = mjx.put_model(model)
    start = np.asarray(walk.angles[0])
    d = jax.jit(lambda q: rollout.initial_data(mx, statics, q))(jnp.asarray(start, jnp.float32))
    np.testing.assert_allclose(np.asarray(d.qpos), robot.standing_qpos(model, start), atol=2e-6)


def test_servo_speed_limit():
    targets = jnp.asarray([[1.0], [1.0], [1.0], [-1.0]])
    cmds = rollout.servo_commands(targets, jnp.zeros(1), 0.3)
    np.testing.assert_allclose(np.asarray(cmds)[:, 0], [0.3, 0.6, 0.9, 0.6], atol=1e-6)


def test_default_seconds_and_steps():
    walk = playback.load_motion("walk")
    assert playback.default_seconds(walk) == pytest.approx(5.0)  # 10 steps of 0.5 s
    assert playback.default_seconds(walk, 4) == pytest.approx(2.0)
    assert playback.steps_taken(walk, 4.99) == 9
    bow = playback.load_motion("bow")
    assert playback.default_seconds(bow) == pytest.approx(float(bow.times[-1]) + 2.0)
    assert playback.steps_taken(bow, 10.0) is None
    assert walk.num_viapoints == 15 and walk.loop
