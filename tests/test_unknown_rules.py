"""The whole-recording ``unknown`` rules (:mod:`mjx_imitation.segmentation.unknown_rules`) on
hand-made arrays with values worked out by hand, their config checks, and one recording through
:func:`~mjx_imitation.segmentation.segment_recording`. CPU only."""

from __future__ import annotations

import dataclasses
import math
import types

import numpy as np
import pytest

from conftest import demo_recording
from mjx_imitation import demonstrator as dm
from mjx_imitation import segmentation as sg
from mjx_imitation.errors import ConfigError
from mjx_imitation.segmentation import unknown_rules as ur
from mjx_imitation.skeleton import JOINT_INDEX, NUM_JOINTS

U = sg.UNKNOWN_INDEX
# label indices 0..3 -> these motions; periodic as the repertoire's modules are
REP = types.SimpleNamespace(module_motions=("stand", "walk", "bow", "wave_right"),
                            periodic=(False, True, False, True))
CFG = sg.SegmentationConfig()  # rate 30 Hz, unknown_window_s 1 s: boxes of 30 frames


def test_box_mean_and_min_by_hand():
    """Width 3 (frame i: frames i-1..i+1, cut at the ends); frame 5 is masked out."""
    x = np.array([3.0, 1.0, 2.0, 5.0, 4.0, 0.0, 7.0])
    m = np.array([1, 1, 1, 1, 1, 0, 1], bool)
    np.testing.assert_allclose(ur.box_min(x, m, 3), [1, 1, 1, 2, 4, 4, 7])
    np.testing.assert_allclose(ur.box_mean(x, m, 3), [2, 2, 8 / 3, 11 / 3, 4.5, 5.5, 7])
    # width 4: frame i covers i-2..i+1
    np.testing.assert_allclose(ur.box_min(x, m, 4), [1, 1, 1, 1, 2, 4, 4])
    none = np.zeros(7, bool)
    assert np.all(np.isinf(ur.box_min(x, none, 3))) and not ur.box_mean(x, none, 3).any()


def _upright(t):
    """[t, 11, 3]: spine chain up, every other link straight down."""
    phi = np.zeros((t, 11, 3))
    phi[..., 2] = -1.0
    phi[:, :3, 2] = 1.0
    return phi


def test_deep_bow_reads_the_chest_at_its_lowest():
    """Frames 40-44 bend the chest to 80 deg (cos 0.17 < 0.3): every bow frame whose 30-frame box
    holds one of them (26..59) is unknown, no other label and not with the rule off."""
    t = 100
    phi = _upright(t)
    a = math.radians(80.0)
    phi[40:45, 1] = [0.0, math.sin(a), math.cos(a)]
    label = np.full(t, 2)  # bow
    label[:30] = 0  # stand: exempt
    got = ur.deep_bow(label, phi, np.ones(t, bool), REP, CFG)
    want = np.zeros(t, bool)
    want[30:60] = True  # box of frame i: i-15..i+14
    np.testing.assert_array_equal(got, want)
    a = math.radians(70.0)  # cos 0.34: a bow, not a bend
    phi[40:45, 1] = [0.0, math.sin(a), math.cos(a)]
    assert not ur.deep_bow(label, phi, np.ones(t, bool), REP, CFG).any()
    off = dataclasses.replace(CFG, unknown_bow_trunk=None)
    assert not ur.deep_bow(label, _upright(t), np.ones(t, bool), REP, off).any()


def _arms(t, forearm, wrist_gap):
    """Joints and postures with both forearms along ``forearm`` (unit, hip frame) and the wrists
    ``wrist_gap`` m apart, shoulders 0.4 m apart."""
    phi = _upright(t)
    phi[:, [4, 6]] = forearm
    joints = np.zeros((t, NUM_JOINTS, 3))
    joints[:, JOINT_INDEX["SHOULDER_LEFT"], 0] = -0.2
    joints[:, JOINT_INDEX["SHOULDER_RIGHT"], 0] = 0.2
    joints[:, JOINT_INDEX["WRIST_LEFT"], 0] = -wrist_gap / 2
    joints[:, JOINT_INDEX["WRIST_RIGHT"], 0] = wrist_gap / 2
    return joints, phi


def test_hands_features_by_hand():
    """Forearms 45 deg down and ahead: forward = raised magnitude = sin 45; wrists 0.3 m apart over
    shoulders 0.4 m: gap 0.75."""
    s = math.sqrt(0.5)
    joints, phi = _arms(50, [0.0, s, -s], 0.3)
    f = ur.hands_in_front(joints, phi, np.ones(50, bool), CFG)
    np.testing.assert_allclose(f.forward, s)
    np.testing.assert_allclose(f.raised, -s)
    np.testing.assert_allclose(f.gap, 0.75)


@pytest.mark.parametrize("forearm, gap, label, want", [
    ([0.0, math.sqrt(0.5), -math.sqrt(0.5)], 0.3, 1, True),   # walking, carrying a box
    ([0.0, math.sqrt(0.5), -math.sqrt(0.5)], 0.3, 3, True),   # a wave label, hands together
    ([0.0, math.sqrt(0.5), -math.sqrt(0.5)], 0.3, 0, False),  # standing so: exempt
    ([0.0, math.sqrt(0.5), -math.sqrt(0.5)], 0.3, 2, False),  # bowing so: exempt
    ([0.0, math.sqrt(0.5), -math.sqrt(0.5)], 0.7, 1, False),  # wrists 1.75 shoulder widths
    ([0.0, 0.6, 0.8], 0.3, 3, False),  # forearms raised (sin 0.8 > 0.5): waving both hands
    ([0.0, 0.2, -0.98], 0.3, 1, False),  # forearms hanging: forward 0.2 < 0.3
    ([0.0, math.sqrt(0.5), -math.sqrt(0.5)], 0.3, U, False),  # already unknown
])  # fmt: skip
def test_periodic_hands_in_front(forearm, gap, label, want):
    t = 40
    joints, phi = _arms(t, forearm, gap)
    f = ur.hands_in_front(joints, phi, np.ones(t, bool), CFG)
    got = ur.periodic_hands_in_front(np.full(t, label), f, REP, CFG)
    assert got.shape == (t,) and bool(got.all()) == want and bool(got.any()) == want
    off = dataclasses.replace(CFG, unknown_hands_gap=None)
    assert not ur.periodic_hands_in_front(np.full(t, label), f, REP, off).any()


def test_thighs_forward_by_hand():
    """Both thighs 20 deg forward of vertical: sin 20 = 0.342; one forward, one back: 0."""
    t = 10
    phi = _upright(t)
    a = math.radians(20.0)
    phi[:, [7, 9]] = [0.0, math.sin(a), -math.cos(a)]
    np.testing.assert_allclose(ur.thighs_forward(phi, np.ones(t, bool), CFG), math.sin(a))
    phi[:, 9] = [0.0, -math.sin(a), -math.cos(a)]
    np.testing.assert_allclose(ur.thighs_forward(phi, np.ones(t, bool), CFG), 0.0, atol=1e-12)


def test_thighs_forward_is_the_cores_seated_measure():
    """The seated-bow rule reads the measure of the core's thighs-forward rule: on postures whose
    thighs swing forward and back, thresholding it gives the core's mask frame for frame."""
    t = 120
    phi = _upright(t)
    a = np.radians(40.0) * np.sin(np.linspace(0.0, 3 * np.pi, t))  # -40..40 deg
    for k in (7, 9):
        phi[:, k] = np.stack([np.zeros(t), np.sin(a), -np.cos(a)], axis=-1)
    mask = np.ones(t, bool)
    mask[50:55] = False
    cfg = dataclasses.replace(CFG, unknown_forearm_level=None)
    core = np.asarray(sg.held_posture_unknown(phi.astype(np.float32), mask, np.zeros(t, bool), cfg))
    ours = ur.thighs_forward(phi, mask, cfg) > cfg.unknown_thigh_forward
    assert core.any() and not core.all()
    np.testing.assert_array_equal(ours, core)


def test_seated_bow_takes_whole_runs_near_a_seat():
    """Seated frames 45 and 125. Bow runs 10-19 (its last frame 26 frames before the seat: within
    the frame after it + 30 frames = 1 s), 80-89 (35 frames after one seat, 36 before the
    other: too far) and 120-129 (a seated frame inside)."""
    t = 150
    label = np.zeros(t, int)
    label[10:20] = label[80:90] = label[120:130] = 2
    thighs = np.zeros(t)
    thighs[45] = thighs[125] = 0.5
    got = ur.seated_bow(label, thighs, REP, CFG)
    want = np.zeros(t, bool)
    want[10:20] = want[120:130] = True
    np.testing.assert_array_equal(got, want)
    assert not ur.seated_bow(label, thighs, REP, dataclasses.replace(CFG, unknown_seated_gap_s=None)).any()
    assert not ur.seated_bow(label, thighs, REP, dataclasses.replace(CFG, unknown_thigh_forward=None)).any()
    thighs[45] = 0.35  # at the threshold: not seated
    np.testing.assert_array_equal(ur.seated_bow(label, thighs, REP, CFG)[:20], np.zeros(20, bool))


def test_recording_unknown_never_touches_frames_without_a_vote():
    t = 40
    joints, phi = _arms(t, [0.0, math.sqrt(0.5), -math.sqrt(0.5)], 0.3)
    label = np.full(t, 1)
    label[:10] = sg.NO_VOTE_INDEX
    got = ur.recording_unknown(label, phi, joints, np.ones(t, bool), REP, CFG)
    assert not got[:10].any() and got[10:].all()


@pytest.mark.parametrize("field", ["unknown_bow_trunk", "unknown_hands_forward", "unknown_hands_raised"])
@pytest.mark.parametrize("value", [1.5, -2.0, "x"])
def test_posture_thresholds_are_checked(field, value):
    with pytest.raises(ConfigError) as e:
        sg.SegmentationConfig(**{field: value})
    assert str(e.value) == (f"SegmentationConfig.{field} must be None or a number in [-1, 1] "
                            f"(a component of a unit link posture), got {value!r}")


@pytest.mark.parametrize("field", ["unknown_hands_gap", "unknown_seated_gap_s"])
@pytest.mark.parametrize("value", [-0.5, float("inf"), "x"])
def test_gap_thresholds_are_checked(field, value):
    with pytest.raises(ConfigError) as e:
        sg.SegmentationConfig(**{field: value})
    assert str(e.value) == f"SegmentationConfig.{field} must be None or a number >= 0, got {value!r}"


def _hands_together_low(demo):
    """The demonstrator's joints with both forearms pointing 45 deg down and ahead, the wrists
    brought together in front of the belly (forearm length kept): carrying a box low."""
    j = demo.joints.copy()
    hl, hr = j[:, JOINT_INDEX["HIP_LEFT"]], j[:, JOINT_INDEX["HIP_RIGHT"]]
    across = (hr - hl) * [1.0, 1.0, 0.0]
    across /= np.linalg.norm(across, axis=-1, keepdims=True)
    fwd = np.cross([0.0, 0.0, 1.0], across)
    for side, inward in (("LEFT", 1.0), ("RIGHT", -1.0)):
        e, w = JOINT_INDEX[f"ELBOW_{side}"], JOINT_INDEX[f"WRIST_{side}"]
        length = np.linalg.norm(j[:, w] - j[:, e], axis=-1, keepdims=True)
        d = fwd * 0.65 + inward * across * 0.35 - np.array([0.0, 0.0, 0.68])
        j[:, w] = j[:, e] + length * d / np.linalg.norm(d, axis=-1, keepdims=True)
    return dataclasses.replace(demo, joints=j)


def test_walking_with_the_hands_together_in_front_is_unknown(rep):
    """The demonstrator's walk (it travels) with the hands held low together in front: the
    forearms are ~45 deg below level, so the core's forearm-level rule does not see it; the hands
    rule labels it unknown. With that rule off it is a walk again."""
    demo = dm.demonstrate([dm.Segment("walk", 6.0, period=1.1)], seed=3)
    rec = demo_recording(_hands_together_low(demo), "carry-low")
    res = sg.segment_recording(rec, rep)
    assert np.mean(res.label == sg.UNKNOWN) >= 0.9
    off = dataclasses.replace(sg.SegmentationConfig(), unknown_hands_forward=None)
    assert np.mean(sg.segment_recording(rec, rep, off).label == "walk") >= 0.9
