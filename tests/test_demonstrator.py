"""Validity of the procedural human demonstrator (mjx_imitation.demonstrator)."""

from __future__ import annotations

import math

import numpy as np
import pytest

from mjx_imitation import demonstrator as dm
from mjx_imitation.skeleton import JOINT_INDEX, JOINT_NAMES, LINKS, MIRROR_JOINT

J = JOINT_INDEX
LEFT = [i for i, n in enumerate(JOINT_NAMES) if "LEFT" in n]
RIGHT = [i for i, n in enumerate(JOINT_NAMES) if "RIGHT" in n]


@pytest.fixture(scope="module")
def clean():
    """The default script without jitter (sway on)."""
    return dm.demonstrate(dm.default_script(), noise_m=0.0, seed=3)


@pytest.fixture(scope="module")
def noisy():
    return dm.demonstrate(dm.default_script(), seed=3)


def _robot_frame(joints):
    """numpy robot frame (skeleton.robot_frame): origin, rows = x (hip line), y, z axes."""
    hl, hr = joints[..., J["HIP_LEFT"], :], joints[..., J["HIP_RIGHT"], :]
    origin = 0.5 * (hl + hr)
    across = (hr - hl) * np.array([1.0, 1.0, 0.0])
    x = across / np.linalg.norm(across, axis=-1, keepdims=True)
    z = np.broadcast_to([0.0, 0.0, 1.0], x.shape)
    return origin, np.stack([x, np.cross(z, x), z], axis=-2)


def _to_robot(joints):
    origin, rot = _robot_frame(joints)
    return np.einsum("...ij,...kj->...ki", rot, joints - origin[..., None, :])


def _steady(demo, motion):
    """Frames of ``motion`` outside transitions."""
    return np.flatnonzero((demo.label == motion) & ~demo.transition)


def _upward_crossings(t, x):
    """Times where x - mean(x) crosses zero upwards (linear interpolation)."""
    x = x - x.mean()
    i = np.flatnonzero((x[:-1] < 0) & (x[1:] >= 0))
    return t[i] + (t[i + 1] - t[i]) * (-x[i]) / (x[i + 1] - x[i])


def _forward_offset(demo, joint, idx):
    """Forward (heading) coordinate of a joint relative to the pelvis, frames idx."""
    h = np.deg2rad(demo.heading_deg[idx])
    fwd = np.column_stack([-np.sin(h), np.cos(h)])
    rel = demo.joints_true[idx, J[joint], :2] - demo.pelvis[idx, :2]
    return np.sum(rel * fwd, axis=1)


# ----------------------------------------------------------------------------------------------
# Body
# ----------------------------------------------------------------------------------------------


def test_shapes_and_dtypes(clean):
    T = len(clean)
    total = sum(s.duration for s in dm.default_script())
    assert T == round(total * 30.0)
    assert clean.joints.shape == (T, 16, 3) and clean.joints_true.shape == (T, 16, 3)
    assert clean.time.shape == clean.label.shape == clean.period.shape == clean.phase.shape == (T,)
    np.testing.assert_allclose(np.diff(clean.time), 1.0 / 30.0)
    assert clean.time[0] == 0.0
    assert np.all(np.isfinite(clean.joints))
    assert clean.frame == "world" and clean.up == "z"


def test_bones_are_rigid_and_of_human_length(clean):
    expected = clean.body.bone_lengths()
    for a, b in LINKS:
        length = np.linalg.norm(clean.joints[:, J[a]] - clean.joints[:, J[b]], axis=1)
        assert length.std() < 1e-9, (a, b)
        assert length.mean() == pytest.approx(expected[(a, b)], abs=1e-9)
    # Winter's ratios for a 1.70 m body.
    assert expected[("HIP_LEFT", "KNEE_LEFT")] == pytest.approx(0.245 * 1.70)
    assert expected[("KNEE_LEFT", "ANKLE_LEFT")] == pytest.approx(0.246 * 1.70)
    assert expected[("SHOULDER_LEFT", "ELBOW_LEFT")] == pytest.approx(0.186 * 1.70)
    assert expected[("ELBOW_LEFT", "WRIST_LEFT")] == pytest.approx(0.146 * 1.70)
    shoulders = np.linalg.norm(
        clean.joints[:, J["SHOULDER_LEFT"]] - clean.joints[:, J["SHOULDER_RIGHT"]], axis=1
    )
    np.testing.assert_allclose(shoulders, 0.259 * 1.70, atol=1e-9)


def test_noise_level(clean, noisy):
    residual = noisy.joints - clean.joints
    assert residual.std() == pytest.approx(0.01, rel=0.05)
    assert abs(residual.mean()) < 1e-3
    # Bone lengths then fluctuate by about sqrt(2) x noise, no more.
    a, b = J["HIP_LEFT"], J["KNEE_LEFT"]
    length = np.linalg.norm(noisy.joints[:, a] - noisy.joints[:, b], axis=1)
    assert 0.008 < length.std() < 0.02


@pytest.mark.parametrize("height", [1.50, 1.70, 1.90])
def test_body_height(height):
    demo = dm.demonstrate([dm.Segment("stand", 3.0)], noise_m=0.0, height_m=height)
    top = demo.joints[:, J["HEAD"], 2] + demo.body.head_top * height
    assert np.median(top) == pytest.approx(height, rel=0.01)
    hips = 0.5 * (demo.joints[:, J["HIP_LEFT"], 2] + demo.joints[:, J["HIP_RIGHT"], 2])
    assert np.median(hips) == pytest.approx(0.53 * height, rel=0.02)
    span = demo.joints[:, J["HEAD"], 2] - demo.joints[:, J["ANKLE_LEFT"], 2]
    assert np.median(span) == pytest.approx((0.935 - 0.039) * height, rel=0.01)


def test_feet_stay_on_or_above_the_floor(clean):
    ankle_h = clean.body.length("ankle_height")
    ankles = clean.joints[:, [J["ANKLE_LEFT"], J["ANKLE_RIGHT"]], 2]
    assert ankles.min() > ankle_h - 0.01
    # And one foot is always on the floor (no flying).
    assert np.all(ankles.min(axis=1) < ankle_h + 0.01)
    # Every joint stays above the floor.
    assert clean.joints[..., 2].min() > 0.0


def test_left_joints_are_on_the_left(clean):
    local = _to_robot(clean.joints)
    assert np.all(local[:, LEFT, 0] < 0.0)
    assert np.all(local[:, RIGHT, 0] > 0.0)
    # Left/right pairs mirror each other in quiet standing.
    stand = _steady(clean, "stand")[:10]
    mirrored = local[stand][:, list(MIRROR_JOINT)] * np.array([-1.0, 1.0, 1.0])
    np.testing.assert_allclose(mirrored, local[stand], atol=0.02)
    # Standing upright: head above the shoulders above the hips above the knees above the ankles.
    z = clean.joints[stand, :, 2]
    for upper, lower in [("HEAD", "SHOULDER_CENTER"), ("SHOULDER_CENTER", "SPINE"),
                         ("SPINE", "HIP_CENTER"), ("HIP_LEFT", "KNEE_LEFT"),
                         ("KNEE_LEFT", "ANKLE_LEFT")]:  # fmt: skip
        assert np.all(z[:, J[upper]] > z[:, J[lower]])


# ----------------------------------------------------------------------------------------------
# Labels and ground truth
# ----------------------------------------------------------------------------------------------


def test_default_script_labels_in_order(clean):
    lab = clean.label
    runs = [lab[0]] + [lab[i] for i in np.flatnonzero(lab[1:] != lab[:-1]) + 1]
    assert runs == ["stand", "wave_right", "walk", "bow", "wave_left", "stand"]
    assert [s.motion for s in clean.segments] == runs
    starts = [s.start for s in clean.segments]
    np.testing.assert_allclose(starts, [0.0, 3.0, 7.0, 17.0, 20.5, 24.5])
    for span in clean.segments:
        assert set(lab[span.first_frame : span.end_frame]) == {span.motion}
    # ~0.5 s of transition at the start of every segment but the first.
    assert clean.transition.sum() == 5 * 15
    assert not clean.transition[: clean.segments[1].first_frame].any()


def test_transition_label():
    demo = dm.demonstrate(dm.default_script(), noise_m=0.0, transition_label="transition")
    lab = demo.label
    runs = [lab[0]] + [lab[i] for i in np.flatnonzero(lab[1:] != lab[:-1]) + 1]
    assert runs == ["stand", "transition", "wave_right", "transition", "walk", "transition",
                    "bow", "transition", "wave_left", "transition", "stand"]  # fmt: skip
    np.testing.assert_array_equal(lab == "transition", demo.transition)


def test_period_and_phase_ground_truth(clean):
    periodic = np.isin(clean.label, ["walk", "wave_right", "wave_left"])
    assert np.all(np.isnan(clean.period[~periodic])) and np.all(np.isnan(clean.phase[~periodic]))
    assert np.all(np.isfinite(clean.period[periodic]))
    assert np.all((clean.phase[periodic] >= 0.0) & (clean.phase[periodic] < 1.0))
    for motion, period in [("walk", 1.1), ("wave_right", 0.7), ("wave_left", 0.6)]:
        idx = np.flatnonzero(clean.label == motion)
        np.testing.assert_allclose(clean.period[idx], period)
        # The phase advances by dt / period every frame.
        step = np.mod(np.diff(clean.phase[idx]) - (1.0 / 30.0) / period + 0.5, 1.0) - 0.5
        np.testing.assert_allclose(step, 0.0, atol=1e-9)
    # The walking speed is stride / period.
    walk = _steady(clean, "walk")
    np.testing.assert_allclose(clean.speed[walk], clean.stride_length_m / 1.1)
    assert np.all(clean.speed[_steady(clean, "stand")] == 0.0)


def test_walk_phase_zero_is_left_heel_strike(clean):
    idx = _steady(clean, "walk")
    y = _forward_offset(clean, "ANKLE_LEFT", idx)
    peaks = np.flatnonzero((y[1:-1] > y[:-2]) & (y[1:-1] >= y[2:])) + 1
    assert len(peaks) >= 7
    ph = clean.phase[idx[peaks]]
    circ = np.minimum(ph, 1.0 - ph)
    assert np.all(circ < 0.08), ph  # the left foot is furthest forward around phase 0


# ----------------------------------------------------------------------------------------------
# Motions
# ----------------------------------------------------------------------------------------------


@pytest.mark.parametrize("heading", [0.0, 30.0, -120.0])
def test_walk_advances_at_stride_over_period(heading):
    demo = dm.demonstrate([dm.Segment("stand", 2.0), dm.Segment("walk", 10.0, period=1.1)],
                          noise_m=0.0, heading_deg=heading)  # fmt: skip
    stride = demo.stride_length_m
    assert 1.0 < stride < 1.6  # a normal adult stride at 1.70 m
    idx = _steady(demo, "walk")
    idx = idx[len(idx) // 10 :]  # past the start-up
    t = demo.time[idx]
    p = demo.pelvis[idx, :2]
    n_cycles = int((t[-1] - t[0]) / 1.1)
    j = np.searchsorted(t, t[0] + n_cycles * 1.1)  # whole cycles: no within-cycle bias
    disp = p[j] - p[0]
    speed = np.linalg.norm(disp) / (t[j] - t[0])
    assert speed == pytest.approx(stride / 1.1, rel=0.02)
    assert 0.9 < speed < 1.5
    h = math.radians(heading)
    np.testing.assert_allclose(disp / np.linalg.norm(disp), [-math.sin(h), math.cos(h)], atol=0.01)
    # The body faces where it walks.
    local = _to_robot(demo.joints)
    _, rot = _robot_frame(demo.joints[idx])
    facing = rot[:, 1, :2].mean(axis=0)
    np.testing.assert_allclose(facing / np.linalg.norm(facing), [-math.sin(h), math.cos(h)],
                               atol=0.01)  # fmt: skip
    assert np.all(local[idx, J["HEAD"], 2] > 0)
    # The foot in contact (the lower one) barely slides.
    ankles = demo.joints[idx][:, [J["ANKLE_LEFT"], J["ANKLE_RIGHT"]]]
    contact = np.argmin(ankles[:-1, :, 2], axis=1)
    k = np.arange(len(idx) - 1)
    slide = np.linalg.norm(ankles[k + 1, contact, :2] - ankles[k, contact, :2], axis=1)
    assert slide.sum() < 0.15 * np.linalg.norm(p[-1] - p[0])


def test_walk_angles(clean):
    idx = _steady(clean, "walk")
    local = _to_robot(clean.joints_true[idx])
    thigh = local[:, J["KNEE_LEFT"]] - local[:, J["HIP_LEFT"]]
    hip_flex = np.degrees(np.arctan2(thigh[:, 1], -thigh[:, 2]))
    assert 20 < hip_flex.max() < 30 and -25 < hip_flex.min() < -12
    shank = local[:, J["ANKLE_LEFT"]] - local[:, J["KNEE_LEFT"]]
    cos_knee = np.sum(thigh * shank, axis=1) / np.linalg.norm(thigh, axis=1) / np.linalg.norm(
        shank, axis=1
    )
    knee = np.degrees(np.arccos(np.clip(cos_knee, -1, 1)))
    assert 55 < knee.max() < 65 and knee.min() < 8
    # Arms swing opposite to the legs.
    arm = local[:, J["ELBOW_LEFT"]] - local[:, J["SHOULDER_LEFT"]]
    assert np.corrcoef(arm[:, 1], thigh[:, 1])[0, 1] < -0.9
    # Swing foot clearance and pelvis bounce are human-sized.
    ankle_z = clean.joints_true[idx][:, [J["ANKLE_LEFT"], J["ANKLE_RIGHT"]], 2].max()
    assert 0.15 < ankle_z < 0.35
    pz = clean.pelvis[idx, 2]
    assert 0.02 < pz.max() - pz.min() < 0.08


def test_ankle_period_matches_ground_truth(clean):
    idx = _steady(clean, "walk")
    t = clean.time[idx]
    up = _upward_crossings(t, _forward_offset(clean, "ANKLE_LEFT", idx))
    assert len(up) >= 7
    assert np.diff(up).mean() == pytest.approx(1.1, rel=0.01)
    np.testing.assert_allclose(np.diff(up), 1.1, rtol=0.03)
    # The right ankle runs half a cycle behind.
    up_r = _upward_crossings(t, _forward_offset(clean, "ANKLE_RIGHT", idx))
    lag = np.mod(up_r[0] - up[0], 1.1) / 1.1
    assert lag == pytest.approx(0.5, abs=0.05)


def test_speed_change_walk():
    script = dm.speed_change_walk_script()
    assert sum(s.duration for s in script) == pytest.approx(30.0)
    demo = dm.demonstrate(script, noise_m=0.0, seed=1)
    assert np.all(demo.label == "walk")
    # Fast at first, slowing every 10 s.
    for t0, period in [(0.0, 0.8), (10.0, 1.0), (20.0, 1.3)]:
        m = (demo.time > t0 + 1.0) & (demo.time < t0 + 9.0)
        np.testing.assert_allclose(demo.period[m], period)
    assert np.all(np.diff(demo.period) >= 0)
    # Every measured ankle cycle has the ground-truth period at its middle.
    up = _upward_crossings(demo.time, _forward_offset(demo, "ANKLE_LEFT", np.arange(len(demo))))
    measured = np.diff(up)
    truth = np.interp(0.5 * (up[1:] + up[:-1]), demo.time, demo.period)
    np.testing.assert_allclose(measured, truth, rtol=0.05)
    # Speed follows the cadence: the stride stays the same.
    for t0, period in [(0.0, 0.8), (10.0, 1.0), (20.0, 1.3)]:
        a, b = np.searchsorted(demo.time, [t0 + 1.0, t0 + 1.0 + 6 * period])
        v = np.linalg.norm(demo.pelvis[b, :2] - demo.pelvis[a, :2]) / (demo.time[b] - demo.time[a])
        assert v == pytest.approx(demo.stride_length_m / period, rel=0.03)
    # Slow then faster, too.
    faster = dm.demonstrate(dm.speed_change_walk_script(periods=(1.3, 0.9)), noise_m=0.0)
    assert faster.period[0] == pytest.approx(1.3) and faster.period[-1] == pytest.approx(0.9)
    assert len(faster) == 600


def test_period_schedule_callable_and_continuity():
    seg = dm.Segment("walk", 6.0, period=lambda tau: 1.2 - 0.05 * tau)
    demo = dm.demonstrate([seg], noise_m=0.0, sway_deg=0.0)
    np.testing.assert_allclose(demo.period, 1.2 - 0.05 * demo.time)
    # phase = integral of 1/period (analytically -20 ln(1 - t/24)).
    expected = np.mod(-20.0 * np.log(1.0 - demo.time / 24.0), 1.0)
    d = np.mod(demo.phase - expected + 0.5, 1.0) - 0.5
    np.testing.assert_allclose(d, 0.0, atol=1e-4)
    # Two walk segments in a row keep the phase running (no restart at the boundary).
    two = dm.demonstrate([dm.Segment("walk", 3.0, period=1.0), dm.Segment("walk", 3.0, period=1.2)],
                         noise_m=0.0)  # fmt: skip
    step = np.mod(np.diff(two.phase) + 0.5, 1.0) - 0.5
    assert np.all(step > 0) and step.max() < 1.05 / 30.0


@pytest.mark.parametrize("motion,side,period", [("wave_right", "RIGHT", 0.7),
                                                 ("wave_left", "LEFT", 0.6)])  # fmt: skip
def test_wave_hand_oscillates_at_its_period(clean, motion, side, period):
    idx = _steady(clean, motion)
    local = _to_robot(clean.joints_true[idx])
    wrist, elbow = local[:, J[f"WRIST_{side}"]], local[:, J[f"ELBOW_{side}"]]
    shoulder = local[:, J[f"SHOULDER_{side}"]]
    # Raised: elbow near shoulder height, hand above the head's centre level.
    assert np.all(np.abs(elbow[:, 2] - shoulder[:, 2]) < 0.06)
    assert np.all(wrist[:, 2] > shoulder[:, 2] + 0.15)
    # The forearm swings side to side (x) at the wave period.
    lateral = wrist[:, 0] - elbow[:, 0]
    assert np.ptp(lateral) > 0.15  # ~ +-25 degrees of a 0.25 m forearm
    up = _upward_crossings(clean.time[idx], lateral)
    assert len(up) >= 4
    np.testing.assert_allclose(np.diff(up), period, rtol=0.03)
    # The other hand hangs by the hip.
    other = "LEFT" if side == "RIGHT" else "RIGHT"
    assert np.all(local[:, J[f"WRIST_{other}"], 2] < local[:, J[f"HIP_{other}"], 2] + 0.1)


def test_bow(clean):
    span = next(s for s in clean.segments if s.motion == "bow")
    sl = slice(span.first_frame, span.end_frame)
    trunk = clean.joints_true[sl, J["SHOULDER_CENTER"]] - clean.joints_true[sl, J["HIP_CENTER"]]
    _, rot = _robot_frame(clean.joints_true[sl])
    fwd = np.sum(trunk * rot[:, 1], axis=1)
    pitch = np.degrees(np.arctan2(fwd, trunk[:, 2]))
    assert pitch.max() == pytest.approx(46.0, abs=2.0)  # 45 deg bow on a 1 deg stance lean
    assert pitch[0] < 10 and pitch[-1] < 5  # and back up within the segment
    k = np.argmax(pitch)
    assert 1.0 < clean.time[sl][k] - span.start < 2.5
    # Non-periodic: no period or phase; the feet stay put while bowing.
    assert np.all(np.isnan(clean.period[sl])) and np.all(np.isnan(clean.phase[sl]))
    ankles = clean.joints_true[sl][span.end_frame - span.first_frame - 60 :, J["ANKLE_LEFT"]]
    assert np.ptp(ankles[:, :2], axis=0).max() < 0.02
    deeper = dm.demonstrate([dm.Segment("bow", 3.0, params={"depth_deg": 60.0})], noise_m=0.0,
                            sway_deg=0.0)  # fmt: skip
    tr = deeper.joints[:, J["SHOULDER_CENTER"]] - deeper.joints[:, J["HIP_CENTER"]]
    assert np.degrees(np.arctan2(tr[:, 1], tr[:, 2])).max() == pytest.approx(61.0, abs=0.5)


def test_stand_sways_a_little(clean):
    for span in (s for s in clean.segments if s.motion == "stand"):
        head = clean.joints_true[span.first_frame + 15 : span.end_frame, J["HEAD"]]
        assert 0.001 < head[:, :2].std(axis=0).max() < 0.03
        assert np.ptp(head[:, :2], axis=0).max() < 0.1
    still = dm.demonstrate([dm.Segment("stand", 3.0)], noise_m=0.0, sway_deg=0.0)
    assert np.ptp(still.joints, axis=0).max() < 1e-12


def test_motion_is_smooth(clean):
    """No jumps anywhere, transitions included (30 Hz; the fastest joint is the swing ankle)."""
    step = np.linalg.norm(np.diff(clean.joints_true, axis=0), axis=-1)
    assert step.max() < 0.2
    # Accelerations stay bounded through the transitions too.
    acc = np.linalg.norm(np.diff(clean.joints_true, 2, axis=0), axis=-1) * 30.0**2
    assert acc.max() < 120.0


# ----------------------------------------------------------------------------------------------
# Sensor model, determinism
# ----------------------------------------------------------------------------------------------


def test_determinism(noisy):
    again = dm.demonstrate(dm.default_script(), seed=3)
    np.testing.assert_array_equal(again.joints, noisy.joints)
    np.testing.assert_array_equal(again.label, noisy.label)
    other = dm.demonstrate(dm.default_script(), seed=4)
    assert not np.allclose(other.joints - other.joints_true, noisy.joints - noisy.joints_true)
    assert np.abs(other.joints - noisy.joints).mean() > 0.005
    # Ground truth does not depend on the seed.
    np.testing.assert_array_equal(other.label, noisy.label)
    np.testing.assert_array_equal(other.phase, noisy.phase)


def test_dropouts():
    demo = dm.demonstrate(dm.default_script(), seed=5, dropout_prob=0.02, dropout_burst=3)
    dropped = ~demo.valid
    assert 0.01 < dropped.mean() < 0.08
    assert np.all(demo.joints[dropped] == 0.0)
    assert np.all(np.abs(demo.joints[demo.valid]).sum(axis=(1, 2)) > 0)
    np.testing.assert_array_equal(demo.joints_true, dm.demonstrate(
        dm.default_script(), seed=5, dropout_prob=0.02, dropout_burst=3).joints_true)  # fmt: skip
    assert dm.demonstrate(dm.default_script(), seed=5).valid.all()


def test_camera_frame():
    world = dm.demonstrate(dm.default_script(), noise_m=0.0, seed=2)
    cam = dm.demonstrate(dm.default_script(), noise_m=0.0, seed=2, frame="camera",
                         camera_distance_m=3.5, camera_height_m=0.8)  # fmt: skip
    assert cam.frame == "camera" and cam.up == "y"
    back = dm.camera_to_world(cam.joints, cam.camera_rotation, cam.camera_position)
    np.testing.assert_allclose(back, world.joints, atol=1e-12)
    # KINECT axes: y up, z away from the sensor, x to the sensor's left. The person faces the
    # camera at the start, so their left is on the sensor's right (x < 0).
    c = cam.joints[: cam.segments[0].end_frame]  # the first stand, 3.5 m in front of the camera
    assert np.all(c[:, J["HEAD"], 1] > c[:, J["ANKLE_LEFT"], 1] + 1.4)
    assert np.all(c[:, J["HIP_CENTER"], 2] == pytest.approx(3.5, abs=0.05))
    assert np.all(c[:, J["HIP_LEFT"], 0] < 0) and np.all(c[:, J["HIP_RIGHT"], 0] > 0)
    # The readers' y-up -> z-up rotation, (x, y, z) -> (x, -z, y), gives the same robot-frame
    # skeleton as the world recording (it differs by a translation only).
    rot = np.array([[1.0, 0.0, 0.0], [0.0, 0.0, -1.0], [0.0, 1.0, 0.0]])
    np.testing.assert_allclose(_to_robot(cam.joints @ rot.T), _to_robot(world.joints), atol=1e-9)
    # A tilted camera reports the world's up as a vector.
    tilted = dm.demonstrate([dm.Segment("stand", 1.0)], frame="camera", camera_tilt_deg=15.0)
    up = np.asarray(tilted.up)
    assert up == pytest.approx([0.0, math.cos(math.radians(15)), -math.sin(math.radians(15))])


def test_validation():
    with pytest.raises(ValueError):
        dm.Segment("run", 1.0)
    with pytest.raises(ValueError):
        dm.Segment("walk", 0.0)
    with pytest.raises(ValueError):
        dm.Segment("bow", 3.0, period=1.0)
    with pytest.raises(ValueError):
        dm.Segment("walk", 3.0, period=((0.0, 1.0), (1.0, -1.0)))
    with pytest.raises(ValueError):
        dm.Segment("wave_right", 3.0, params={"depth_deg": 10.0})
    with pytest.raises(ValueError):
        dm.demonstrate([])
    with pytest.raises(ValueError):
        dm.demonstrate(dm.default_script(), frame="kinect")


# ----------------------------------------------------------------------------------------------
# Files
# ----------------------------------------------------------------------------------------------


def _read_back(path):
    """Read a native recording with the project's reader (numpy parsing if it is missing)."""
    try:
        from mjx_imitation.mocap import read
    except ImportError:
        read = None
    if read is not None:
        rec = read(path)
        return np.asarray(rec.time), np.asarray(rec.joints)
    data = np.loadtxt(path, delimiter=",", comments="#", skiprows=_header_line(path), ndmin=2)
    data = data[np.any(data[:, 1:] != 0.0, axis=1)]  # all-zero rows are untracked frames
    return data[:, 0], data[:, 1:].reshape(len(data), 16, 3)


def _header_line(path):
    lines = path.read_text().splitlines()
    return 1 + next(i for i, line in enumerate(lines) if not line.startswith("#"))


def test_write_and_read_back(tmp_path, noisy):
    path, sidecar = dm.write(tmp_path / "demo.csv", noisy)
    assert path == tmp_path / "demo.csv"
    assert sidecar == tmp_path / "demo.labels.json" == dm.labels_path(path)
    lines = path.read_text().splitlines()
    header = lines[_header_line(path) - 1].split(",")
    assert header[:4] == ["time", "HIP_CENTER_x", "HIP_CENTER_y", "HIP_CENTER_z"]
    assert header[-1] == "ANKLE_RIGHT_z" and len(header) == 1 + 16 * 3
    assert len(lines) - _header_line(path) == len(noisy)
    time, joints = _read_back(path)
    np.testing.assert_allclose(time, noisy.time, atol=1e-12)
    np.testing.assert_allclose(joints, noisy.joints, atol=1e-8)

    doc = dm.read_labels(path)
    assert doc["rate_hz"] == 30.0 and doc["frame"] == "world" and doc["up"] == "z"
    fr = doc["frames"]
    np.testing.assert_array_equal(fr["label"], noisy.label)
    np.testing.assert_array_equal(fr["period"], noisy.period)  # NaN == NaN here
    np.testing.assert_array_equal(fr["phase"], noisy.phase)
    np.testing.assert_array_equal(fr["transition"], noisy.transition)
    np.testing.assert_array_equal(fr["time"], noisy.time)
    segs = [(s["motion"], s["start"], s["end"]) for s in doc["segments"]]
    assert segs == [(s.motion, s.start, s.end) for s in noisy.segments]
    assert doc["segments"][2]["spec"]["period"] == 1.1


def test_write_camera_frame_and_dropouts(tmp_path):
    """A y-up camera recording with dropped frames reads back as the world one, minus the drops."""
    kw = dict(noise_m=0.0, seed=7, dropout_prob=0.03, dropout_burst=2)
    world = dm.demonstrate(dm.default_script(), **kw)
    cam = dm.demonstrate(dm.default_script(), frame="camera", **kw)
    assert (~cam.valid).sum() > 5
    path, _ = dm.write(tmp_path / "cam.csv", cam)
    assert "# up: y" in path.read_text().splitlines()[:3]
    time, joints = _read_back(path)
    np.testing.assert_allclose(time, cam.time[cam.valid], atol=1e-12)  # untracked rows dropped
    np.testing.assert_allclose(_to_robot(joints), _to_robot(world.joints[world.valid]), atol=1e-7)
    tilted = dm.demonstrate([dm.Segment("stand", 1.0)], frame="camera", camera_tilt_deg=10.0)
    with pytest.raises(ValueError):
        dm.write(tmp_path / "tilted.csv", tilted)


def test_write_npz(tmp_path):
    demo = dm.demonstrate(dm.speed_change_walk_script(), seed=1)
    path, sidecar = dm.write(tmp_path / "fig9.npz", demo)
    with np.load(path) as data:
        np.testing.assert_array_equal(data["time"], demo.time)
        np.testing.assert_array_equal(data["joints"], demo.joints)
    time, joints = _read_back(path)
    np.testing.assert_array_equal(joints, demo.joints)
    doc = dm.read_labels(sidecar)
    np.testing.assert_array_equal(doc["frames"]["period"], demo.period)
    assert doc["segments"][0]["spec"]["period"][0] == [0.0, 0.8]
