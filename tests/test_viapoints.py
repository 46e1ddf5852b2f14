"""Tests of mjx_imitation.viapoints: file format, Eqs. 5-7 trajectory, velocity rules, batching."""

from __future__ import annotations

import json
import math

import jax
import jax.numpy as jnp
import numpy as np
import pytest
from scipy.interpolate import CubicHermiteSpline

from mjx_imitation import viapoint_files as vf
from mjx_imitation import viapoints as vp
from mjx_imitation.errors import InputFileError

# A 17-joint robot like the project's (names and ranges here are only test data).
JOINTS = [
    "waist_yaw",
    "left_shoulder_pitch",
    "left_shoulder_roll",
    "left_elbow_pitch",
    "right_shoulder_pitch",
    "right_shoulder_roll",
    "right_elbow_pitch",
    "left_hip_yaw",
    "left_hip_roll",
    "left_hip_pitch",
    "left_knee_pitch",
    "left_ankle_pitch",
    "left_ankle_roll",
    "right_hip_yaw",
    "right_hip_roll",
    "right_hip_pitch",
    "right_knee_pitch",
]
assert len(JOINTS) == 17
RANGES = {n: (-90.0, 90.0) for n in JOINTS}
RANGES["left_knee_pitch"] = (-5.0, 120.0)
RANGES["right_knee_pitch"] = (-5.0, 120.0)
J = len(JOINTS)
TOL = 1e-9


@pytest.fixture
def x64():
    """float64 for the reference comparisons, restored afterwards (other test files stay x32)."""
    with jax.enable_x64(True):
        yield


def random_set(rng, k=7, j=J, loop=False, rule="neighbours", t0=0.0, scale=0.6):
    gaps = rng.uniform(0.05, 0.4, size=k)  # uneven spacing
    times = t0 + np.concatenate([[0.0], np.cumsum(gaps[:-1])])
    angles = rng.uniform(-scale, scale, size=(k, j))
    period = float(times[-1] + gaps[-1]) if loop else None
    return vp.from_arrays(times, angles, loop=loop, period=period, velocity_rule=rule, name="test")


def reference_spline(s: vp.ViaPointSet, vel: np.ndarray):
    """scipy Hermite spline through the via-points with the given velocities (loop: closed)."""
    x = np.asarray(s.times, np.float64)
    y = np.asarray(s.angles, np.float64)
    if s.loop:
        x = np.append(x, s.period)
        y = np.vstack([y, y[:1]])
        vel = np.vstack([vel, vel[:1]])
    return CubicHermiteSpline(x, y, vel, axis=0)


def reference_time(s: vp.ViaPointSet, t):
    t0, tl = float(s.times[0]), float(s.times[-1])
    if s.loop:
        return t0 + np.mod(t - t0, s.period - t0)
    return np.clip(t, t0, tl)


def reference_velocities(s: vp.ViaPointSet) -> np.ndarray:
    """Independent: numpy.gradient (second order, uneven spacing) on the neighbours."""
    t = np.asarray(s.times, np.float64)
    a = np.asarray(s.angles, np.float64)
    if s.velocity_rule == "zero":
        return np.zeros_like(a)
    if s.loop:
        length = s.period - t[0]
        te = np.concatenate([[t[-1] - length], t, [s.period]])
        ae = np.vstack([a[-1:], a, a[:1]])
        return np.gradient(ae, te, axis=0)[1:-1]
    v = np.zeros_like(a)
    if len(t) >= 3:
        v[1:-1] = np.gradient(a, t, axis=0)[1:-1]
    return v


CASES = [(loop, rule) for loop in (False, True) for rule in ("neighbours", "zero")]


# ------------------------------------------------------------------------------------------
# Trajectory
# ------------------------------------------------------------------------------------------


@pytest.mark.parametrize("loop,rule", CASES)
def test_velocity_rules_match_numpy_gradient(x64, loop, rule):
    s = random_set(np.random.default_rng(1), loop=loop, rule=rule)
    v = vp.viapoint_velocities(s.times, s.angles, loop, s.period, rule)
    assert v.dtype == jnp.float64 and v.shape == (7, J)
    np.testing.assert_allclose(np.asarray(v), reference_velocities(s), atol=1e-12, rtol=0)
    if not loop:  # the motion starts and ends at rest
        assert np.all(np.asarray(v)[[0, -1]] == 0.0)


def test_neighbour_rule_exact_for_quadratics(x64):
    t = np.array([0.0, 0.1, 0.35, 0.4, 0.9, 1.3])
    a = (3.0 * t**2 - 2.0 * t + 0.5)[:, None] * np.ones((1, 2))
    v = np.asarray(vp.viapoint_velocities(t, a, False, None, "neighbours"))
    np.testing.assert_allclose(v[1:-1, 0], (6.0 * t - 2.0)[1:-1], atol=1e-12)


@pytest.mark.parametrize("loop,rule", CASES)
def test_matches_scipy_cubic_hermite(x64, loop, rule):
    s = random_set(np.random.default_rng(2), k=9, loop=loop, rule=rule, t0=0.3)
    vel = np.asarray(vp.viapoint_velocities(s.times, s.angles, loop, s.period, rule))
    spline = reference_spline(s, vel)
    if loop:
        length = s.period - s.times[0]
        ts = np.linspace(s.times[0] - 3 * length, s.times[0] + 40.5 * length, 2001)
    else:
        ts = np.linspace(s.times[0] - 0.5, s.times[-1] + 0.5, 2001)
    ts = np.concatenate([ts, s.times, s.times + 1e-13])
    ang, dang = vp.sample(s, jnp.asarray(ts), with_velocity=True)
    tr = reference_time(s, ts)
    np.testing.assert_allclose(np.asarray(ang), spline(tr), atol=TOL, rtol=0)
    dref = spline(tr, 1)
    if not loop:  # the held poses have zero velocity
        dref[(ts < s.times[0]) | (ts > s.times[-1])] = 0.0
    np.testing.assert_allclose(np.asarray(dang), dref, atol=1e-8, rtol=0)
    # sample is evaluate vmapped over time
    a5, d5 = vp.evaluate(s, ts[5])
    np.testing.assert_allclose(np.asarray(a5), np.asarray(ang[5]), atol=1e-14)
    np.testing.assert_allclose(np.asarray(d5), np.asarray(dang[5]), atol=1e-14)


@pytest.mark.parametrize("loop", [False, True])
def test_eq7_matrix_form_equals_local_form(x64, loop):
    # Absolute times away from 0 so that Eq. 7's monomials are not trivially small.
    s = random_set(np.random.default_rng(3), k=6, loop=loop, t0=2.0)
    vel = np.asarray(vp.viapoint_velocities(s.times, s.angles, loop, s.period, s.velocity_rule))
    knots = np.append(s.times, s.period) if loop else np.asarray(s.times)
    ang = np.vstack([s.angles, s.angles[:1]]) if loop else s.angles
    vel_e = np.vstack([vel, vel[:1]]) if loop else vel
    for i in range(len(knots) - 1):
        t1, t2 = knots[i], knots[i + 1]
        # Eq. 7, literally: the 4x4 matrix inverse applied to (theta1, dtheta1, theta2, dtheta2).
        m = np.array(
            [
                [t1**3, t1**2, t1, 1.0],
                [3 * t1**2, 2 * t1, 1.0, 0.0],
                [t2**3, t2**2, t2, 1.0],
                [3 * t2**2, 2 * t2, 1.0, 0.0],
            ]
        )
        rhs = np.stack([ang[i], vel_e[i], ang[i + 1], vel_e[i + 1]])
        a, b, c, d = np.linalg.inv(m) @ rhs
        aj, bj, cj, dj = vp.eq7_coefficients(t1, t2, ang[i], vel_e[i], ang[i + 1], vel_e[i + 1])
        np.testing.assert_allclose(
            np.stack([aj, bj, cj, dj]), np.stack([a, b, c, d]), rtol=1e-9, atol=1e-9
        )
        for t in np.linspace(t1, t2, 11)[:-1]:
            theta = a * t**3 + b * t**2 + c * t + d  # Eq. 5
            dtheta = 3 * a * t**2 + 2 * b * t + c  # Eq. 6
            got, dgot = vp.evaluate(s, t)
            np.testing.assert_allclose(np.asarray(got), theta, atol=TOL, rtol=0)
            np.testing.assert_allclose(np.asarray(dgot), dtheta, atol=1e-8, rtol=0)


@pytest.mark.parametrize("loop,rule", CASES)
def test_continuity_at_viapoints(x64, loop, rule):
    s = random_set(np.random.default_rng(4), k=8, loop=loop, rule=rule)
    times = jnp.asarray(s.times)
    angles = jnp.asarray(s.angles)
    vel = vp.viapoint_velocities(times, angles, loop, s.period, rule)
    k = len(s.times)
    nseg = k if loop else k - 1
    for i in range(nseg):
        t1, t2, a1, a2, v1, v2 = vp._segment_ends(times, angles, vel, loop, s.period, jnp.int32(i))
        # right limit at the start of segment i, left limit at its end
        a_start, v_start = vp._hermite(t1, t2, a1, a2, v1, v2, t1)
        a_end, v_end = vp._hermite(t1, t2, a1, a2, v1, v2, t2)
        nxt = (i + 1) % k
        np.testing.assert_allclose(np.asarray(a_start), s.angles[i], atol=1e-12)
        np.testing.assert_allclose(np.asarray(v_start), np.asarray(vel[i]), atol=1e-10)
        np.testing.assert_allclose(np.asarray(a_end), s.angles[nxt], atol=1e-12)  # incl. loop seam
        np.testing.assert_allclose(np.asarray(v_end), np.asarray(vel[nxt]), atol=1e-10)
    # and through evaluate: one-sided limits at every via-point (and the seam at `period`)
    eps = 1e-7
    joins = list(s.times[1:-1]) + ([s.times[-1], s.period] if loop else [])
    vmax = np.abs(np.asarray(vel)).max() + 10.0
    for tj in joins:
        (al, vl), (ar, vr) = vp.evaluate(s, tj - eps), vp.evaluate(s, tj + eps)
        assert np.abs(np.asarray(al - ar)).max() < 2 * eps * vmax
        assert np.abs(np.asarray(vl - vr)).max() < 1e-3  # |acceleration| * 2 eps
    for kk in range(k):
        got, dgot = vp.evaluate(s, s.times[kk])
        np.testing.assert_allclose(np.asarray(got), s.angles[kk], atol=1e-12)
        np.testing.assert_allclose(np.asarray(dgot), np.asarray(vel[kk]), atol=1e-10)


def test_nonloop_holds_first_and_last_pose(x64):
    s = random_set(np.random.default_rng(5), loop=False)
    for t, row in [(s.times[0] - 5.0, 0), (s.times[-1], -1), (s.times[-1] + 100.0, -1)]:
        a, v = vp.evaluate(s, t)
        np.testing.assert_allclose(np.asarray(a), s.angles[row], atol=1e-12)
        assert np.all(np.asarray(v) == 0.0)


def test_loop_is_periodic_over_many_cycles(x64):
    s = random_set(np.random.default_rng(6), loop=True)
    length = s.period - s.times[0]
    ts = np.linspace(0.0, length, 37)
    base = np.asarray(vp.sample(s, ts))
    for n in (-3, 1, 7, 250):
        np.testing.assert_allclose(np.asarray(vp.sample(s, ts + n * length)), base, atol=1e-9)
    np.testing.assert_allclose(np.asarray(vp.evaluate(s, s.period)[0]), s.angles[0], atol=1e-12)


@pytest.mark.parametrize("loop", [False, True])
def test_single_viapoint_is_a_constant_pose(x64, loop):
    s = vp.from_arrays([0.0], np.full((1, 3), 0.25), loop=loop, period=1.0 if loop else None)
    a, v = vp.sample(s, jnp.linspace(-1.0, 3.0, 9), with_velocity=True)
    np.testing.assert_allclose(np.asarray(a), 0.25, atol=1e-15)
    np.testing.assert_allclose(np.asarray(v), 0.0, atol=1e-15)


def perturbed_batch(loop, rule="neighbours", n=8):
    rng = np.random.default_rng(7)
    base = random_set(rng, loop=loop, rule=rule)
    sets = []
    for _ in range(n):
        times = base.times + np.concatenate(
            [[0.0], np.cumsum(rng.uniform(-0.02, 0.02, len(base.times) - 1))]
        )
        angles = base.angles + rng.normal(0.0, 0.05, base.angles.shape)
        period = base.period + rng.uniform(0.0, 0.05) if loop else None
        sets.append(
            vp.from_arrays(times, angles, loop=loop, period=period, velocity_rule=rule, name="test")
        )
    return sets


@pytest.mark.parametrize("loop,rule", CASES)
def test_vmap_over_batch_equals_python_loop(loop, rule):
    sets = perturbed_batch(loop, rule)
    batch = vp.stack(sets)
    assert batch.angles.shape == (8, 7, J) and batch.times.shape == (8, 7)
    assert (batch.period.shape == (8,)) if loop else batch.period is None
    t = 0.77
    ts = jnp.linspace(-0.3, 4.0, 50)
    a_b, v_b = jax.vmap(vp.evaluate, in_axes=(0, None))(batch, t)
    s_b = jax.vmap(vp.sample, in_axes=(0, None))(batch, ts)
    vel_b = jax.vmap(lambda tt, aa, pp: vp.viapoint_velocities(tt, aa, loop, pp, rule))(
        batch.times, batch.angles, batch.period
    )
    assert a_b.shape == (8, J) and s_b.shape == (8, 50, J)
    for i, s in enumerate(sets):
        a, v = vp.evaluate(s, t)
        np.testing.assert_allclose(np.asarray(a_b[i]), np.asarray(a), atol=1e-6)
        np.testing.assert_allclose(np.asarray(v_b[i]), np.asarray(v), atol=1e-5)
        np.testing.assert_allclose(np.asarray(s_b[i]), np.asarray(vp.sample(s, ts)), atol=1e-6)
        vel = vp.viapoint_velocities(s.times, s.angles, loop, s.period, rule)
        np.testing.assert_allclose(np.asarray(vel_b[i]), np.asarray(vel), atol=1e-5)


def test_vmap_batch_matches_scipy_in_float64(x64):
    sets = perturbed_batch(loop=True)
    out = jax.vmap(vp.sample, in_axes=(0, None))(vp.stack(sets), jnp.linspace(0.0, 3.0, 31))
    for i, s in enumerate(sets):
        spline = reference_spline(s, reference_velocities(s))
        ref = spline(reference_time(s, np.linspace(0.0, 3.0, 31)))
        np.testing.assert_allclose(np.asarray(out[i]), ref, atol=TOL)


def test_jit_scan_and_grad():
    s = random_set(np.random.default_rng(8), loop=True)
    # the set as a jit argument (pytree; loop/rule/name static)
    a_jit, v_jit = jax.jit(vp.evaluate)(s, 0.41)
    a, v = vp.evaluate(s, 0.41)
    np.testing.assert_allclose(np.asarray(a_jit), np.asarray(a), atol=1e-6)
    np.testing.assert_allclose(np.asarray(v_jit), np.asarray(v), atol=1e-5)
    assert a.dtype == jnp.float32  # default precision in the trainer
    ts = jnp.arange(100) * 0.04
    np.testing.assert_allclose(
        np.asarray(jax.jit(vp.sample)(s, ts)), np.asarray(vp.sample(s, ts)), atol=1e-6
    )

    # inside a lax.scan rollout at control times
    def rollout(viaset):
        def step(carry, t):
            target, _ = vp.evaluate(viaset, t)
            return carry + jnp.sum(target**2), target

        return jax.lax.scan(step, jnp.float32(0.0), ts)

    total, targets = jax.jit(rollout)(s)
    np.testing.assert_allclose(np.asarray(targets), np.asarray(vp.sample(s, ts)), atol=1e-6)
    assert np.isfinite(float(total))
    # differentiable w.r.t. the via-point angles (what the policy gradient perturbs)
    g = jax.jit(
        jax.grad(lambda ang: rollout(vp.from_arrays(s.times, ang, loop=True, period=s.period))[0])
    )(jnp.asarray(s.angles, jnp.float32))
    assert g.shape == s.angles.shape and bool(jnp.all(jnp.isfinite(g)))
    # a traced set built inside jit
    f = jax.jit(lambda tt, aa, pp: vp.sample(vp.from_arrays(tt, aa, loop=True, period=pp), ts))
    np.testing.assert_allclose(
        np.asarray(f(s.times, s.angles, s.period)), np.asarray(vp.sample(s, ts)), atol=1e-6
    )


def test_float32_close_to_float64():
    s = random_set(np.random.default_rng(9), loop=True)
    ts = np.linspace(0.0, 10.0, 101)
    got = np.asarray(vp.sample(s, ts))
    assert got.dtype == np.float32
    ref = reference_spline(s, reference_velocities(s))(reference_time(s, ts))
    np.testing.assert_allclose(got, ref, atol=2e-5)


def test_pytree_leaves_and_static_fields():
    s = random_set(np.random.default_rng(10), loop=True)
    leaves, treedef = jax.tree_util.tree_flatten(s)
    assert len(leaves) == 3  # times, angles, period
    back = jax.tree_util.tree_unflatten(treedef, leaves)
    assert back.loop and back.velocity_rule == "neighbours" and back.name == "test"
    s2 = random_set(np.random.default_rng(10), loop=False)
    assert len(jax.tree_util.tree_leaves(s2)) == 2 and s2.period is None
    assert s.num_viapoints == 7 and s.num_joints == J
    assert math.isclose(s.duration(), s.period - s.times[0])


def test_from_arrays_rejects_bad_arrays():
    with pytest.raises(ValueError, match="increase strictly"):
        vp.from_arrays([0.0, 0.5, 0.5], np.zeros((3, 2)))
    with pytest.raises(ValueError, match="exceed the last"):
        vp.from_arrays([0.0, 0.5], np.zeros((2, 2)), loop=True, period=0.5)
    with pytest.raises(ValueError, match="needs a period"):
        vp.from_arrays([0.0, 0.5], np.zeros((2, 2)), loop=True)
    with pytest.raises(ValueError, match="finite"):
        vp.from_arrays([0.0, 0.5], np.array([[0.0], [np.nan]]))
    with pytest.raises(ValueError, match="velocity_rule"):
        vp.from_arrays([0.0, 0.5], np.zeros((2, 2)), velocity_rule="spline")
    with pytest.raises(ValueError, match="shapes"):
        vp.from_arrays([0.0, 0.5], np.zeros((3, 2)))


# ------------------------------------------------------------------------------------------
# Files
# ------------------------------------------------------------------------------------------

WALK_JOINTS = ["left_hip_pitch", "left_hip_roll", "left_knee_pitch", "left_ankle_pitch"]


def walk_text(**over) -> str:
    """A valid YAML walk, with fields replaced by `over` (raw YAML text of the value)."""
    fields = {
        "name": "walk",
        "loop": "true",
        "period": "1.2",
        "velocity_rule": "neighbours",
        "steps_per_cycle": "2",
        "joints": "[" + ", ".join(WALK_JOINTS) + "]",
        "viapoints": (
            "\n  - {time: 0.0, angles: [0, 1, 10, -2]}"
            "\n  - {time: 0.3, angles: [5, 0, 40, 3]}"
            "\n  - {time: 0.6, angles: [0, -1, 10, -2]}"
            "\n  - {time: 0.9, angles: [-5, 0, 20.5, 1]}"
        ),
    }
    fields.update(over)
    return "".join(f"{k}: {v}\n" for k, v in fields.items() if v is not None)


def load_text(tmp_path, text, fname="walk.yaml", **kw):
    p = tmp_path / fname
    p.write_text(text, encoding="utf-8")
    return p, vf.load(p, JOINTS, kw.pop("ranges", RANGES), **kw)


def test_load_walk_yaml(tmp_path):
    p, s = load_text(tmp_path, walk_text())
    assert s.name == "walk" and s.loop and s.period == 1.2 and s.steps_per_cycle == 2
    assert s.velocity_rule == "neighbours"
    assert s.times.dtype == np.float64 and s.angles.shape == (4, J)
    np.testing.assert_array_equal(s.times, [0.0, 0.3, 0.6, 0.9])
    knee = JOINTS.index("left_knee_pitch")
    np.testing.assert_allclose(
        s.angles[:, knee], np.deg2rad([10, 40, 10, 20.5]), rtol=0, atol=1e-15
    )
    others = [i for i, n in enumerate(JOINTS) if n not in WALK_JOINTS]
    assert np.all(s.angles[:, others] == 0.0)  # default pose: zeros


def test_load_default_pose_and_defaults(tmp_path):
    text = walk_text(name=None, loop=None, period=None, velocity_rule=None, steps_per_cycle=None)
    _, s = load_text(tmp_path, text, fname="stroll.yml", default_deg={"waist_yaw": 7.5})
    assert s.name == "stroll" and not s.loop and s.period is None and s.steps_per_cycle is None
    assert s.velocity_rule == "neighbours"
    np.testing.assert_allclose(s.angles[:, JOINTS.index("waist_yaw")], np.deg2rad(7.5))
    pose = np.arange(J, dtype=float)
    _, s = load_text(tmp_path, text, fname="stroll.yml", default_deg=pose)
    np.testing.assert_allclose(s.angles[0, JOINTS.index("right_knee_pitch")], np.deg2rad(16.0))
    # YAML 1e-3 is a number (PyYAML alone would read it as a string)
    _, s = load_text(tmp_path, walk_text(viapoints="\n  - {time: 1e-3, angles: [0, 0, 1.5e+1, 0]}"))
    assert s.times[0] == 1e-3 and np.isclose(
        s.angles[0, JOINTS.index("left_knee_pitch")], np.deg2rad(15)
    )


def test_motion_key_names_the_motion_a_style_performs(tmp_path):
    _, s = load_text(tmp_path, walk_text(name="walk_long", motion="walk"))
    assert s.name == "walk_long" and s.motion == "walk" and s.motion_label == "walk"
    _, s = load_text(tmp_path, walk_text())  # no motion key: the name
    assert s.motion is None and s.motion_label == "walk"
    _, s = load_text(tmp_path, walk_text(motion="walk"))  # the same as the name: not kept
    assert s.motion is None
    _, s = load_text(tmp_path, walk_text(name="walk_long", motion="walk"))
    out = tmp_path / "again.yaml"
    vf.save(out, s, JOINTS)
    assert "motion: walk\n" in out.read_text()
    assert vf.load(out, JOINTS, RANGES).motion_label == "walk"


def test_load_json(tmp_path):
    doc = {
        "loop": False,
        "joints": ["right_knee_pitch", "waist_yaw"],
        "viapoints": [{"time": 0, "angles": [0, 0]}, {"time": 0.5, "angles": [90, -10]}],
        "velocity_rule": "zero",
    }
    _, s = load_text(tmp_path, json.dumps(doc), fname="bow.json")
    assert s.name == "bow" and s.velocity_rule == "zero" and not s.loop
    np.testing.assert_allclose(s.angles[1, JOINTS.index("right_knee_pitch")], np.pi / 2)
    np.testing.assert_allclose(s.angles[1, JOINTS.index("waist_yaw")], np.deg2rad(-10))


VP = "\n  - {time: 0.0, angles: [0, 1, 10, -2]}\n  - {time: 0.3, angles: [5, 0, 40, 3]}"

BAD_YAML = {
    "unknown_joint": (
        walk_text(joints="[left_hip_pitch, left_hip_roll, left_nee_pitch, left_ankle_pitch]"),
        "joints[2]: unknown joint 'left_nee_pitch'; did you mean 'left_knee_pitch'?",
    ),
    "duplicate_joint": (
        walk_text(joints="[left_hip_pitch, left_hip_roll, left_knee_pitch, left_hip_pitch]"),
        "joints[3]: duplicate joint 'left_hip_pitch' (also joints[0])",
    ),
    "joint_not_string": (
        walk_text(joints="[left_hip_pitch, 3, left_knee_pitch, left_ankle_pitch]"),
        "joints[1]: expected a joint name, got a number",
    ),
    "missing_joints": (walk_text(joints=None), "missing field 'joints'"),
    "missing_viapoints": (walk_text(viapoints=None), "missing field 'viapoints'"),
    "missing_time": (
        walk_text(viapoints=VP + "\n  - {angles: [0, 0, 0, 0]}"),
        "viapoints[2]: missing field 'time'",
    ),
    "missing_angles": (
        walk_text(viapoints=VP + "\n  - {time: 0.5}"),
        "viapoints[2]: missing field 'angles'",
    ),
    "wrong_count": (
        walk_text(viapoints=VP + "\n  - {time: 0.5, angles: [0, 0, 0]}"),
        "viapoints[2].angles: expected 4 values (one per entry of joints), got 3",
    ),
    "too_many": (
        walk_text(viapoints=VP + "\n  - {time: 0.5, angles: [0, 0, 0, 0, 0]}"),
        "viapoints[2].angles: expected 4 values (one per entry of joints), got 5",
    ),
    "out_of_range": (
        walk_text(
            viapoints=VP
            + "\n  - {time: 0.5, angles: [0, 0, 10, 0]}\n  - {time: 0.7, angles: [0, 0, 130.0, 0]}"
        ),
        "viapoints[3].angles[2] (left_knee_pitch): 130.0 deg outside joint range [-5.0, 120.0]",
    ),
    "below_range": (
        walk_text(viapoints=VP + "\n  - {time: 0.5, angles: [-90.5, 0, 10, 0]}"),
        "viapoints[2].angles[0] (left_hip_pitch): -90.5 deg outside joint range [-90.0, 90.0]",
    ),
    "equal_times": (
        walk_text(viapoints=VP + "\n  - {time: 0.3, angles: [0, 0, 0, 0]}"),
        "viapoints[2].time: 0.3 is not after viapoints[1].time 0.3 (times must increase strictly)",
    ),
    "decreasing_times": (
        walk_text(viapoints=VP + "\n  - {time: 0.1, angles: [0, 0, 0, 0]}"),
        "viapoints[2].time: 0.1 is not after viapoints[1].time 0.3 (times must increase strictly)",
    ),
    "nan_angle": (
        walk_text(viapoints=VP + "\n  - {time: 0.5, angles: [0, .nan, 0, 0]}"),
        "viapoints[2].angles[1] (left_hip_roll): not finite (nan)",
    ),
    "inf_time": (
        walk_text(viapoints=VP + "\n  - {time: .inf, angles: [0, 0, 0, 0]}"),
        "viapoints[2].time: not finite (inf)",
    ),
    "nan_period": (walk_text(period=".nan"), "period: not finite (nan)"),
    "angle_string": (
        walk_text(viapoints=VP + "\n  - {time: 0.5, angles: [0, 0, ten, 0]}"),
        "viapoints[2].angles[2] (left_knee_pitch): expected an angle in degrees, got 'ten'",
    ),
    "time_bool": (
        walk_text(viapoints=VP + "\n  - {time: true, angles: [0, 0, 0, 0]}"),
        "viapoints[2].time: expected a number, got a boolean",
    ),
    "bad_rule": (
        walk_text(velocity_rule="spline"),
        "velocity_rule: unknown rule 'spline' (expected 'neighbours' or 'zero')",
    ),
    "period_equal_last": (
        walk_text(period="0.9"),
        "period: 0.9 must exceed the last via-point time 0.9 (viapoints[3].time)",
    ),
    "period_before_last": (
        walk_text(period="0.5"),
        "period: 0.5 must exceed the last via-point time 0.9 (viapoints[3].time)",
    ),
    "loop_without_period": (
        walk_text(period=None),
        "missing field 'period' (required when loop is true)",
    ),
    "period_without_loop": (walk_text(loop="false"), "period: only allowed when loop is true"),
    "loop_not_bool": (walk_text(loop="'yes'"), "loop: expected true or false, got a string"),
    "empty_list": (
        walk_text(viapoints="[]"),
        "viapoints: empty list (at least one via-point is needed)",
    ),
    "viapoints_not_list": (
        walk_text(viapoints="{time: 0}"),
        "viapoints: expected a list of via-points, got a mapping",
    ),
    "viapoint_not_mapping": (
        walk_text(viapoints="\n  - [0.0, 1, 2, 3, 4]"),
        "viapoints[0]: expected a mapping with 'time' and 'angles', got a list",
    ),
    "unknown_top_key": (
        walk_text(perod="1.2"),
        "unknown key 'perod' (expected name, loop, period, velocity_rule, steps_per_cycle, "
        "joints, viapoints); did you mean 'period'?",
    ),
    "unknown_viapoint_key": (
        walk_text(viapoints=VP + "\n  - {time: 0.5, angle: [0, 0, 0, 0]}"),
        "viapoints[2]: unknown key 'angle' (expected time, angles); did you mean 'angles'?",
    ),
    "bad_steps": (
        walk_text(steps_per_cycle="0"),
        "steps_per_cycle: expected a positive integer, got 0",
    ),
    "name_not_string": (walk_text(name="[a]"), "name: expected a non-empty string, got a list"),
    "motion_not_string": (walk_text(motion="3"), "motion: expected a non-empty string, got a number"),
    "top_level_list": ("- 1\n- 2\n", "expected a mapping at the top level, got a list"),
    "empty_file": ("", "empty file (expected a mapping with joints and viapoints)"),
}


@pytest.mark.parametrize("case", sorted(BAD_YAML))
def test_bad_yaml_files(tmp_path, case):
    text, expected = BAD_YAML[case]
    p = tmp_path / "walk.yaml"
    p.write_text(text, encoding="utf-8")
    with pytest.raises(InputFileError) as e:
        vf.load(p, JOINTS, RANGES)
    assert str(e.value) == f"{p}: {expected}"
    assert e.value.path == str(p)


def test_brief_example_message(tmp_path, monkeypatch):
    """The message of the brief, with a relative path, exactly."""
    monkeypatch.chdir(tmp_path)
    text, _ = BAD_YAML["out_of_range"]
    (tmp_path / "walk.yaml").write_text(text, encoding="utf-8")
    with pytest.raises(InputFileError) as e:
        vf.load("walk.yaml", JOINTS, RANGES)
    assert str(e.value) == (
        "walk.yaml: viapoints[3].angles[2] (left_knee_pitch): "
        "130.0 deg outside joint range [-5.0, 120.0]"
    )
    assert e.value.where == "viapoints[3].angles[2] (left_knee_pitch)"
    assert e.value.reason == "130.0 deg outside joint range [-5.0, 120.0]"


def test_bad_files_other_kinds(tmp_path):
    def msg(fname, text, **kw):
        p = tmp_path / fname
        if text is not None:
            p.write_text(text, encoding="utf-8")
        with pytest.raises(InputFileError) as e:
            vf.load(p, JOINTS, kw.pop("ranges", RANGES), **kw)
        return str(e.value).removeprefix(str(p))

    assert (
        msg("a.yaml", "joints: [a\nviapoints: []\n")
        == ":2: invalid YAML: expected ',' or ']', but got ':'"
    )
    assert msg("b.yaml", walk_text() + "loop: false\n") == ":12: invalid YAML: duplicate key 'loop'"
    assert (
        msg("c.json", '{"joints": [],\n "viapoints": [}')
        == ":2: invalid JSON: Expecting value (column 16)"
    )
    assert msg("d.json", '{"joints": [], "joints": []}') == ": invalid JSON: duplicate key 'joints'"
    assert msg("e.json", '{"joints": [], "viapoints": [{"time": NaN, "angles": []}]}') == (
        ": viapoints[0].time: not finite (nan)"
    )
    assert msg("f.json", '{"joints": [], "viapoints": [{"time": 0, "angles": [Infinity]}]}') == (
        ": viapoints[0].angles: expected 0 values (one per entry of joints), got 1"
    )
    assert msg("g.txt", "x") == ": unsupported file suffix '.txt' (expected .json, .yaml or .yml)"
    assert msg("missing.yaml", None) == ": file not found"
    # the default pose of a joint the file does not list must be in range
    ranges = dict(RANGES, waist_yaw=(10.0, 20.0))
    assert msg("h.yaml", walk_text(), ranges=ranges) == (
        ": joints: joint 'waist_yaw' is not listed and its default 0.0 deg is outside joint range "
        "[10.0, 20.0]"
    )


@pytest.mark.parametrize("fmt", ["json", "yaml", "yml"])
@pytest.mark.parametrize("loop", [False, True])
def test_save_load_round_trip(tmp_path, fmt, loop):
    rng = np.random.default_rng(11)
    lo = np.deg2rad([RANGES[n][0] for n in JOINTS])
    hi = np.deg2rad([RANGES[n][1] for n in JOINTS])
    k = 9
    times = np.concatenate([[1e-5], 1e-5 + np.cumsum(rng.uniform(0.01, 0.3, k - 1))])
    angles = rng.uniform(lo, hi, size=(k, J))
    angles[0, 0] = 1e-14  # tiny values must stay numbers in YAML (no bare 1e-14)
    s = vp.from_arrays(
        times,
        angles,
        loop=loop,
        period=float(times[-1] + 0.1234567) if loop else None,
        velocity_rule="zero" if loop else "neighbours",
        name="walk: fast #1" if fmt == "yaml" else 'ünï "code"',
        steps_per_cycle=3 if loop else None,
    )
    p = tmp_path / f"motion.{fmt}"
    vf.save(p, s, JOINTS)
    back = vf.load(p, JOINTS, RANGES)
    assert (back.name, back.loop, back.velocity_rule, back.steps_per_cycle) == (
        s.name,
        s.loop,
        s.velocity_rule,
        s.steps_per_cycle,
    )
    np.testing.assert_array_equal(back.times, times)  # exactly
    assert back.period == s.period
    assert np.abs(np.rad2deg(back.angles) - np.rad2deg(angles)).max() < 1e-9
    # a second round trip writes the same text
    p2 = tmp_path / f"again.{fmt}"
    vf.save(p2, back, JOINTS)
    assert p2.read_text() == p.read_text()


def test_saved_yaml_is_human_readable(tmp_path):
    _, s = load_text(tmp_path, walk_text())
    out = tmp_path / "out.yaml"
    vf.save(out, s, JOINTS)
    text = out.read_text()
    assert (
        "name: walk\nloop: true\nperiod: 1.2\nvelocity_rule: neighbours\nsteps_per_cycle: 2\n"
        in text
    )
    row = text.splitlines()[-1]
    assert row.startswith("  - {time: 0.9, angles: [0.0, ")
    assert "20.5" in row and "-5.0" in row
    # saved JSON is plain JSON
    vf.save(tmp_path / "out.json", s, JOINTS)
    doc = json.loads((tmp_path / "out.json").read_text())
    assert doc["joints"] == JOINTS and len(doc["viapoints"]) == 4 and doc["period"] == 1.2


def test_save_rejects_a_batch(tmp_path):
    batch = vp.stack(perturbed_batch(loop=True, n=2))
    with pytest.raises(ValueError, match="one set"):
        vf.save(tmp_path / "b.yaml", batch, JOINTS)
