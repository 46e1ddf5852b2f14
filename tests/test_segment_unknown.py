"""The ``unknown`` label (frames no repertoire module explains) and clips shorter than a cycle.

The rule itself and the minimum-duration merge are checked on hand-made arrays; whole
recordings use the procedural demonstrator (exact ground truth) and, where present, the shared
real MSR Action3D clip a11_s05_e02 (0.93 s of tracked frames). CPU only.
"""

from __future__ import annotations

import dataclasses

import numpy as np
import pytest

from conftest import MOCAP_DIR, demo_recording
from mjx_imitation import demonstration, demonstrator as dm, mocap, playback, robot
from mjx_imitation import segmentation as sg
from mjx_imitation.errors import ConfigError, RecordingTooShortError
from mjx_imitation.segmentation import segments as segments_mod
from mjx_imitation.segmentation.core import BODY_LINKS
from mjx_imitation.skeleton import JOINT_INDEX, LINK_NAMES

U = sg.UNKNOWN_INDEX


# ------------------------------------------------------------------------------- the rule


def test_body_links_are_trunk_and_legs():
    assert [LINK_NAMES[i] for i in BODY_LINKS] == [
        "HIP_CENTER->SPINE", "SPINE->SHOULDER_CENTER", "SHOULDER_CENTER->HEAD",
        "HIP_LEFT->KNEE_LEFT", "KNEE_LEFT->ANKLE_LEFT", "HIP_RIGHT->KNEE_RIGHT",
        "KNEE_RIGHT->ANKLE_RIGHT"]  # fmt: skip


def test_unknown_frames_thresholds():
    cfg = sg.SegmentationConfig(unknown_similarity=0.15, unknown_link_similarity=0.3)
    links = np.ones((5, 11), np.float32)
    links[2, 8] = 0.2  # a shank 78 deg from the module's: unknown
    links[3, 6] = -1.0  # a forearm pointing the other way: arms are not checked
    links[4, 0] = 0.3  # exactly at the threshold: still known
    sim = np.array([0.1, 0.9, 0.9, 0.9, 0.9], np.float32)  # frame 0: not similar enough
    got = np.asarray(sg.unknown_frames(sim, links, cfg))
    np.testing.assert_array_equal(got, [True, False, True, False, False])
    off = sg.SegmentationConfig(unknown_similarity=None, unknown_link_similarity=None)
    assert not np.asarray(sg.unknown_frames(sim, links, off)).any()
    nan = np.asarray(sg.unknown_frames(np.full(2, np.nan), np.full((2, 11), np.nan), cfg))
    assert not nan.any()  # no vote is not unknown


def _standing_phi(t=40):
    """[t, 11, 3] an upright person's link postures: every link straight down except the spine
    chain (up)."""
    phi = np.zeros((t, 11, 3), np.float32)
    phi[..., 2] = -1.0
    phi[:, :3, 2] = 1.0
    return phi


def test_held_posture_rules_on_hand_made_postures():
    cfg = sg.SegmentationConfig(unknown_forearm_level=0.3, unknown_thigh_forward=0.35,
                                unknown_window_s=0.5)  # 15 frames at 30 Hz
    t = 40
    mask = np.ones(t, bool)
    aper = np.zeros(t, bool)
    phi = _standing_phi(t)
    assert not np.asarray(sg.held_posture_unknown(phi, mask, aper, cfg)).any()
    # both forearms level in front (0.1 rad down) from frame 20 on: unknown there
    held = phi.copy()
    held[20:, [4, 6]] = np.array([0.0, np.cos(0.1), -np.sin(0.1)], np.float32)
    got = np.asarray(sg.held_posture_unknown(held, mask, aper, cfg))
    assert got[28:].all() and not got[:12].any()
    # ... but not with one forearm still hanging (one hand carries, one hangs), nor raised
    one = held.copy()
    one[:, 4] = phi[:, 4]
    assert not np.asarray(sg.held_posture_unknown(one, mask, aper, cfg)).any()
    one[:, 4] = -phi[:, 4]  # the left forearm up: a wave
    assert not np.asarray(sg.held_posture_unknown(one, mask, aper, cfg)).any()
    # thighs both forward 60 deg (squatting): unknown for a non-periodic label, not a periodic one
    sq = phi.copy()
    sq[:, [7, 9]] = np.array([0.0, np.sin(1.05), -np.cos(1.05)], np.float32)
    assert np.asarray(sg.held_posture_unknown(sq, mask, aper, cfg)).all()
    assert not np.asarray(sg.held_posture_unknown(sq, mask, ~aper, cfg)).any()
    # thighs in opposite phase (a stride) average to vertical: known
    st = phi.copy()
    st[:, 7] = np.array([0.0, 0.5, -np.sqrt(0.75)], np.float32)
    st[:, 9] = np.array([0.0, -0.5, -np.sqrt(0.75)], np.float32)
    assert not np.asarray(sg.held_posture_unknown(st, mask, aper, cfg)).any()
    # off, and masked frames: nothing
    off = sg.SegmentationConfig(unknown_forearm_level=None, unknown_thigh_forward=None)
    assert not np.asarray(sg.held_posture_unknown(held, mask, aper, off)).any()
    assert not np.asarray(sg.held_posture_unknown(held, np.zeros(t, bool), aper, cfg)).any()


@pytest.mark.parametrize("field", ["unknown_forearm_level", "unknown_thigh_forward"])
def test_held_posture_thresholds_are_checked(field):
    with pytest.raises(ConfigError, match=f"SegmentationConfig.{field} must be None or a number"):
        sg.SegmentationConfig(**{field: -0.1})
    with pytest.raises(ConfigError, match="unknown_window_s"):
        sg.SegmentationConfig(unknown_window_s=0.0)


@pytest.mark.parametrize("field", ["unknown_similarity", "unknown_link_similarity"])
def test_unknown_thresholds_are_checked(field):
    with pytest.raises(ConfigError, match=f"SegmentationConfig.{field} must be None or a number"):
        sg.SegmentationConfig(**{field: 1.5})
    with pytest.raises(ConfigError, match=field):
        sg.SegmentationConfig(**{field: "high"})


def _merge(label, score, min_frames=3):
    """The merge on a clock of one source frame per grid frame, 1 s apart: a run of n frames
    lasts n - 1 s, so runs of fewer than ``min_frames`` frames are short."""
    label = np.asarray(label)
    frames = np.arange(len(label))
    return segments_mod.merge_short_runs(label, np.asarray(score, float), frames,
                                         frames.astype(float), min_frames - 1)


def test_min_duration_merges_unknown_like_any_label():
    # a short unknown run between two walk runs joins them
    lab = [1, 1, 1, U, U, 1, 1, 1]
    sc = [[0.0, 0.8]] * 8
    np.testing.assert_array_equal(_merge(lab, sc), [1] * 8)
    # a short module run inside an unknown stretch becomes unknown
    np.testing.assert_array_equal(_merge([U, U, U, 0, U, U, U], [[0.8, 0.1]] * 7), [U] * 7)
    # next to an unknown stretch and a module that may label it: the module takes it
    lab = [U, U, U, 0, 0, 1, 1, 1]
    np.testing.assert_array_equal(_merge(lab, [[0.5, 0.4]] * 8), [U, U, U, 1, 1, 1, 1, 1])
    # ... but not a module barred there (NaN score): then the unknown stretch does
    sc = np.array([[0.5, 0.4]] * 8)
    sc[3:5, 1] = np.nan
    np.testing.assert_array_equal(_merge(lab, sc), [U, U, U, U, U, 1, 1, 1])
    # frames without a vote are no neighbour
    np.testing.assert_array_equal(_merge([-1, -1, -1, U, -1, -1], [[0.5, 0.4]] * 6),
                                  [-1, -1, -1, U, -1, -1])


# --------------------------------------------------------------------------- recordings


def test_lying_person_is_unknown(rep):
    """A person lying on the back, arms and legs as when standing: every trunk and leg link is
    ~90 deg from every module's upright one; labelled unknown, one unknown segment."""
    demo = dm.demonstrate([dm.Segment("stand", 4.0)], seed=2)
    j = demo.joints.copy()
    hip = j[:, JOINT_INDEX["HIP_CENTER"]][:, None, :]
    rel = j - hip
    lying = np.stack([rel[..., 0], rel[..., 2], -rel[..., 1]], axis=-1) + hip  # head along +y
    lying[..., 2] += 0.2
    lying_rec = demo_recording(dataclasses.replace(demo, joints=lying), "lying")
    res = sg.segment_recording(lying_rec, rep)
    assert np.mean(res.label == sg.UNKNOWN) >= 0.95
    assert [s.motion for s in res.segments] == [sg.UNKNOWN]
    seg = res.segments[0]
    assert seg.module == sg.UNKNOWN and seg.period is None and seg.phase is None
    assert seg.to_json()["motion"] == "unknown"
    # standing, the same person is no unknown at all
    res = sg.segment_recording(demo_recording(demo), rep)
    assert not np.any(res.label == sg.UNKNOWN)
    # and with the rule off the lying person is forced into the repertoire, as before
    off = sg.SegmentationConfig(unknown_similarity=None, unknown_link_similarity=None,
                                unknown_forearm_level=None, unknown_thigh_forward=None,
                                unknown_bow_trunk=None, unknown_hands_forward=None)
    forced = sg.segment_recording(lying_rec, rep, off)
    assert not np.any(forced.label == sg.UNKNOWN)


def _carrying(demo):
    """The demonstrator's joints with both forearms held level in front of the body (wrists
    straight ahead of the elbows, forearm length kept): a person carrying a box."""
    j = demo.joints.copy()
    for side in ("LEFT", "RIGHT"):
        e, w = JOINT_INDEX[f"ELBOW_{side}"], JOINT_INDEX[f"WRIST_{side}"]
        length = np.linalg.norm(j[:, w] - j[:, e], axis=-1, keepdims=True)
        hl, hr = j[:, JOINT_INDEX["HIP_LEFT"]], j[:, JOINT_INDEX["HIP_RIGHT"]]
        across = hr - hl
        fwd = np.stack([-across[:, 1], across[:, 0], np.zeros(len(j))], -1)  # z x across
        fwd /= np.linalg.norm(fwd, axis=-1, keepdims=True)
        j[:, w] = j[:, e] + length * fwd
    return dataclasses.replace(demo, joints=j)


def test_carrying_and_squatting_are_unknown(rep):
    """Motions the robot does not have, built from the demonstrator: standing with both hands
    held in front (carrying) and walking so (forearm rule); a deep squat held still (thigh
    rule). Labelled unknown with the defaults; forced into the repertoire with both rules off."""
    off = sg.SegmentationConfig(unknown_forearm_level=None, unknown_thigh_forward=None,
                                unknown_hands_forward=None)
    for script in ([dm.Segment("stand", 4.0)], [dm.Segment("walk", 5.0, period=1.1)]):
        carry = demo_recording(_carrying(dm.demonstrate(script, seed=3)), "carry")
        res = sg.segment_recording(carry, rep)
        assert np.mean(res.label == sg.UNKNOWN) >= 0.9, script
        assert not np.any(sg.segment_recording(carry, rep, off).label == sg.UNKNOWN)
    demo = dm.demonstrate([dm.Segment("stand", 4.0)], seed=5)
    j = demo.joints.copy()
    for side in ("LEFT", "RIGHT"):  # knees 0.35 m ahead of the hips, at hip height - 0.2 m
        h, k, a = (JOINT_INDEX[f"{n}_{side}"] for n in ("HIP", "KNEE", "ANKLE"))
        hl, hr = j[:, JOINT_INDEX["HIP_LEFT"]], j[:, JOINT_INDEX["HIP_RIGHT"]]
        fwd = np.stack([-(hr - hl)[:, 1], (hr - hl)[:, 0], np.zeros(len(j))], -1)
        fwd /= np.linalg.norm(fwd, axis=-1, keepdims=True)
        j[:, k] = j[:, h] + 0.35 * fwd - np.array([0.0, 0.0, 0.2])
        j[:, a] = j[:, k] - np.array([0.0, 0.0, 0.4])
    squat = demo_recording(dataclasses.replace(demo, joints=j), "squat")
    res = sg.segment_recording(squat, rep)
    assert np.mean(res.label == sg.UNKNOWN) >= 0.9
    link_off = dataclasses.replace(off, unknown_link_similarity=None)
    assert not np.any(sg.segment_recording(squat, rep, link_off).label == sg.UNKNOWN)


def test_the_training_demonstration_still_finds_its_walk(rep, tmp_path):
    """The procedural demonstrator's recording that training folds (stand 2 s, walk 12 s at
    P = 1.1 s, stand 2 s): no frame unknown, the walk found with its period."""
    path = demonstration.procedural_recording(tmp_path / "demo.csv", seed=0)
    rec = mocap.read(path)
    res = sg.segment_recording(rec, rep)
    assert not np.any(res.label == sg.UNKNOWN)
    walks = [s for s in res.segments if s.motion == "walk"]
    assert len(walks) == 1 and walks[0].end - walks[0].start > 10.0
    assert walks[0].period == pytest.approx(1.1, rel=0.05)
    model = robot.load_model()
    demo = demonstration.from_recording(rec, playback.load_motion("walk", model), repertoire=rep)
    assert demo.period_s == pytest.approx(1.1, rel=0.05)
    assert demo.end_s - demo.start_s > 10.0


def test_clip_shorter_than_a_cycle_is_labelled_without_a_period(rep):
    """0.8 s of walking (less than the walk's 1 s cycle) is labelled, with period null."""
    demo = dm.demonstrate([dm.Segment("walk", 3.0, period=1.1)], seed=4)
    keep = (demo.time >= 1.0) & (demo.time <= 1.8)
    rec = demo_recording(demo, "short-walk", keep)
    res = sg.segment_recording(rec, rep)
    assert np.all(res.label != "")
    assert res.segments and all(s.period is None and s.period_source is None
                                for s in res.segments)
    assert all(d["period"] is None for d in res.to_json()["segments"])


def test_clip_under_a_voting_window_is_refused(rep):
    demo = dm.demonstrate([dm.Segment("stand", 0.5)], seed=0)
    keep = demo.time <= 0.4
    rec = demo_recording(demo, "tiny.csv", keep)
    with pytest.raises(RecordingTooShortError,
                       match=r"tiny.csv: too short to segment: 0.400 s of frames \(13 kept\), "
                             r"needs at least 0.6 s \(30% of a 2 s window\)"):
        sg.segment_recording(rec, rep)


@pytest.mark.skipif(not (MOCAP_DIR / "msr_action3d" / "a11_s05_e02_skeleton3D.txt").exists(),
                    reason="shared mocap data not present")
def test_real_short_msr_clip_is_labelled(rep):
    """MSR Action3D a11_s05_e02, a two-hand wave with 15 tracked frames over 0.93 s: labelled a
    wave (either hand, as the benchmark counts a two-hand wave), no period, once the hands rule
    is off. With the defaults the clip is unknown, a cost of that rule (docs/perf.md): in under
    a second the hands rise and fall through the front, and the clip's 1 s box averages them as
    held together in front (forearms forward 0.4-0.5, neither raised above 0.3 on average)."""
    rec = mocap.read(MOCAP_DIR / "msr_action3d" / "a11_s05_e02_skeleton3D.txt")
    assert rec.duration < 1.0
    no_hands = sg.SegmentationConfig(unknown_hands_forward=None)
    res = sg.segment_recording(rec, rep, no_hands)
    assert np.all(np.isin(res.label, ["wave_right", "wave_left"]))
    assert all(s.period is None for s in res.segments)
    assert np.all(sg.segment_recording(rec, rep).label == sg.UNKNOWN)


# ------------------------------------------------------------------ a walk travels


def test_pelvis_travel_speed_is_straight_line_travel():
    """0.5 m/s forward with 2 cm of sensor jitter reads ~0.5 m/s; jitter alone (stepping on the
    spot) reads near 0 although the jittery path is long; vertical motion does not count."""
    rate, t_len = 30.0, 120
    rng = np.random.default_rng(0)
    joints = np.zeros((t_len, len(JOINT_INDEX), 3))
    hip = JOINT_INDEX["HIP_CENTER"]
    jitter = rng.normal(0.0, 0.02, (t_len, 2))
    joints[:, hip, :2] = jitter
    joints[:, hip, 2] = 1.0 + 0.05 * np.sin(np.arange(t_len))  # bobbing up and down
    mask = np.ones(t_len, bool)
    still = sg.pelvis_travel_speed(joints, mask, rate, 2.0)
    assert still.shape == (t_len,) and np.all(still < 0.05)
    joints[:, hip, 1] += 0.5 * np.arange(t_len) / rate
    moving = sg.pelvis_travel_speed(joints, mask, rate, 2.0)
    np.testing.assert_allclose(moving, 0.5, atol=0.05)
    joints[40:60, hip] = np.nan  # a tracking gap is bridged
    mask[40:60] = False
    np.testing.assert_allclose(sg.pelvis_travel_speed(joints, mask, rate, 2.0), 0.5, atol=0.05)
    assert not sg.pelvis_travel_speed(joints, np.zeros(t_len, bool), rate, 2.0).any()


def test_walk_without_travel_only_touches_walk_labels():
    import types

    rep_ = types.SimpleNamespace(module_motions=("stand", "walk", "wave_right", "walk"))
    cfg = sg.SegmentationConfig(unknown_walk_travel=0.12)
    label = np.array([0, 1, 1, 2, 3, 3, U, -1])
    travel = np.array([0.0, 0.05, 0.5, 0.0, 0.11, 0.12, 0.0, 0.0])
    np.testing.assert_array_equal(sg.walk_without_travel(label, travel, rep_, cfg),
                                  [False, True, False, False, True, False, False, False])
    off = sg.SegmentationConfig(unknown_walk_travel=None)
    assert not sg.walk_without_travel(label, travel, rep_, off).any()


@pytest.mark.parametrize("value", [-0.1, float("nan"), "fast"])
def test_walk_travel_threshold_is_checked(value):
    with pytest.raises(ConfigError) as e:
        sg.SegmentationConfig(unknown_walk_travel=value)
    assert str(e.value) == ("SegmentationConfig.unknown_walk_travel must be None or a number >= 0 "
                            f"(a speed in m/s), got {value!r}")
    with pytest.raises(ConfigError, match="unknown_travel_window_s must be a positive number"):
        sg.SegmentationConfig(unknown_travel_window_s=0.0)


def _on_the_spot(demo):
    """The demonstrator's motion with the pelvis's horizontal travel taken out (every joint
    shifted back): walking becomes stepping on the spot, as jogging in place does."""
    j = demo.joints.copy()
    hip = j[:, JOINT_INDEX["HIP_CENTER"], :2]
    j[..., :2] -= (hip - hip[:1])[:, None, :]
    return dataclasses.replace(demo, joints=j)


def test_stepping_on_the_spot_is_unknown_a_travelling_walk_and_waves_are_not(rep):
    """The demonstrator's stand, wave, walk, bow, wave, stand (its walker travels ~1 m/s): no frame
    unknown. The same with the pelvis held in place: the walk (its legs still stride in the hip
    frame) is unknown; every frame not labelled walk before (waves, stand, bow: they do not
    travel anyway) keeps its label. With the travel rule off the walk on the spot is a walk."""
    demo = dm.demonstrate(dm.default_script(), seed=1)
    moving = sg.segment_recording(demo_recording(demo, "demo"), rep)
    assert not np.any(moving.label == sg.UNKNOWN)
    walk = demo.label == "walk"
    assert np.mean(moving.label[walk] == "walk") >= 0.95
    for motion in ("wave_right", "wave_left"):
        assert np.mean(moving.label[demo.label == motion] == motion) >= 0.95, motion
    spot = demo_recording(_on_the_spot(demo), "on-the-spot")
    res = sg.segment_recording(spot, rep)
    assert np.mean(res.label[walk] == sg.UNKNOWN) >= 0.9
    kept = moving.label != "walk"
    np.testing.assert_array_equal(res.label[kept], moving.label[kept])
    off = sg.SegmentationConfig(unknown_walk_travel=None)
    res = sg.segment_recording(spot, rep, off)
    assert np.mean(res.label[walk] == "walk") >= 0.95
