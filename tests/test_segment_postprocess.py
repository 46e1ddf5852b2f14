"""The label rules after the core: a wave with both hands, and the minimum segment duration.

Hand-made arrays for the rules (values worked out by hand), and the shared real UTKinect
recording s01_e01 (a two-hand wave, frames 1834-2064 of ``labels.csv``, on a ~7.5 Hz clock with
gaps). CPU only.
"""

from __future__ import annotations

import jax
import numpy as np
import pytest

from conftest import MOCAP_DIR
from mjx_imitation import mocap, segmentation as sg
from mjx_imitation.errors import ConfigError
from mjx_imitation.segmentation import segments as segments_mod
from mjx_imitation.segmentation import two_hand_wave as twh
from mjx_imitation.segmentation.unknown_rules import recording_unknown

U = sg.UNKNOWN_INDEX
UTK = MOCAP_DIR / "utkinect" / "joints" / "joints_s01_e01.txt"
WAVE_BOTH = (1834, 2064)  # labels.csv: wave_both, UTKinect frame numbers


def _wave_switches(labels) -> int:
    """How often consecutive wave labels change hand (frames of other labels skipped)."""
    waves = [x for x in labels if x in ("wave_right", "wave_left")]
    return sum(a != b for a, b in zip(waves, waves[1:]))


# --------------------------------------------------------------------------- two-hand waves


def test_both_forearms_raised_over_the_box():
    """lower: -1 on frames 0-29, +1 on 30-59; the 30-frame box of frame i holds frames
    i-15 .. i+14, so for 15 <= i <= 45 its mean is (2i - 60) / 30: above 0 from frame 31 on
    (frame 30: exactly 0); past frame 45 the box holds +1 only."""
    cfg = sg.SegmentationConfig(two_hand_raised=0.0)
    lower = np.r_[-np.ones(30), np.ones(30)]
    mask = np.ones(60, bool)
    np.testing.assert_array_equal(twh.two_hand_frames(lower, mask, cfg), np.arange(60) >= 31)
    mask[40] = False  # an invalid frame is never a two-hand frame
    assert not twh.two_hand_frames(lower, mask, cfg)[40]
    off = sg.SegmentationConfig(two_hand_raised=None)
    assert not twh.two_hand_frames(lower, np.ones(60, bool), off).any()


def test_lower_forearm_is_the_lower_of_the_two():
    phi = np.zeros((2, 11, 3))
    left, right = twh._FOREARMS
    phi[:, left, 2] = [0.9, -1.0]
    phi[:, right, 2] = [0.2, 0.8]
    np.testing.assert_allclose(twh.lower_forearm(phi), [0.2, -1.0])


def test_a_wave_with_both_hands_is_the_right_arm_wave_throughout(rep):
    names = rep.names
    S, R, L = names.index("stand"), names.index("wave_right"), names.index("wave_left")
    LS, RS = names.index("wave_left_sweep"), names.index("wave_right_sweep")
    label = np.array([S, S, L, L, R, LS, L, S, L, L, U, L])
    both = np.zeros(12, bool)
    both[4] = True  # both forearms up on one frame of the first wave (frames 2-6)
    flip = twh.two_hand_waves(label, both, rep)
    np.testing.assert_array_equal(np.flatnonzero(flip), [2, 3, 5, 6])  # a later wave keeps its hand
    score = np.full((12, len(names)), 0.1)
    score[:, RS] = 0.2  # the sweep style of the right arm's wave fits best ...
    score[3, R] = 0.5  # ... but on frame 3 the plain style
    score[6, [R, RS]] = np.nan  # no right-arm module may label frame 6: it keeps its label
    out = twh.one_hand_label(label, score, flip, rep)
    np.testing.assert_array_equal(out, [S, S, RS, R, R, RS, L, S, L, L, U, L])
    np.testing.assert_array_equal(twh.two_hand_wave(label, score, np.full(12, -1.0),
                                                    np.ones(12, bool), rep, sg.SegmentationConfig()),
                                  label)  # both arms hanging: nothing changes


def test_two_hand_threshold_is_checked():
    with pytest.raises(ConfigError) as err:
        sg.SegmentationConfig(two_hand_raised=1.5)
    assert str(err.value) == ("SegmentationConfig.two_hand_raised must be None or a number in "
                              "[-1, 1] (a component of a unit link posture), got 1.5")


# --------------------------------------------------------------------------- the minimum duration


def test_a_run_is_measured_on_the_file_clock():
    """walk (module 1) 30 frames, stand (0) n frames, walk 30 frames, at 30 Hz; stand scores
    higher everywhere. On a 30 Hz clock a 16-frame run lasts 15/30 = 0.5 s and stays, a 15-frame
    one 0.467 s and joins the walk; on a 7.5 Hz clock (every 4th grid frame) the 16 frames
    30-45 hold source frames 32, 36, 40, 44: 0.4 s, and join the walk."""

    def merged(n, step):
        label = np.r_[np.ones(30), np.zeros(n), np.ones(30)].astype(int)
        score = np.tile([0.6, 0.5], (len(label), 1))
        frames = np.arange(0, len(label), step)
        return segments_mod.merge_short_runs(label, score, frames, frames / 30.0, 0.5)

    assert (merged(16, 1) == 0).sum() == 16
    np.testing.assert_array_equal(merged(15, 1), np.ones(75))
    np.testing.assert_array_equal(merged(16, 4), np.ones(76))


def test_every_short_run_is_merged_however_many():
    """300 alternating runs of 2 frames (1/30 s each) before a long walk: the first joins its
    only neighbour, every later one its preceding neighbour (equal scores: the earlier wins)."""
    label = np.r_[np.tile([0, 0, 1, 1], 150), np.ones(60)].astype(int)
    score = np.tile([0.5, 0.5], (len(label), 1))
    frames = np.arange(len(label))
    out = segments_mod.merge_short_runs(label, score, frames, frames / 30.0, 0.5)
    np.testing.assert_array_equal(out, np.ones(len(label)))


def test_a_short_style_run_at_a_change_of_motion_joins_the_better_neighbour(rep):
    """A wave (20 frames of the plain style, 10 of the sweep) then a walk: the sweep's 10 frames
    (0.3 s) join the walk, which scores higher there than the plain wave."""
    names = rep.names
    R, RS, W = names.index("wave_right"), names.index("wave_right_sweep"), names.index("walk")
    label = np.r_[np.full(20, R), np.full(10, RS), np.full(30, W)]
    score = np.full((60, len(names)), 0.1)
    score[20:30, W], score[20:30, R] = 0.5, 0.4
    frames = np.arange(60)
    out = segments_mod.merge_short_runs(label, score, frames, frames / 30.0, 0.5)
    np.testing.assert_array_equal(out, np.r_[np.full(20, R), np.full(40, W)])


def test_a_short_run_without_a_labelled_neighbour_stays():
    label = np.array([-1] * 20 + [0] * 5 + [-1] * 20)
    frames = np.arange(45)
    out = segments_mod.merge_short_runs(label, np.zeros((45, 1)), frames, frames / 30.0, 0.5)
    np.testing.assert_array_equal(out, label)


# --------------------------------------------------------------------------- a real recording


@pytest.fixture(scope="module")
def utk(rep):
    if not UTK.exists():
        pytest.skip("shared mocap data not present")
    rec = mocap.read(UTK)
    return rec, sg.segment_recording(rec, rep)


def test_real_two_hand_wave_keeps_one_hand(rep, utk):
    """The core's labels flip between the hands inside UTKinect s01_e01's two-hand wave; the
    segmentation labels the whole wave the right arm's, without a switch."""
    rec, res = utk
    a, b = WAVE_BOTH
    inside = (res.source_frame >= a) & (res.source_frame <= b)
    assert inside.sum() > 40
    assert _wave_switches(res.label[inside]) == 0
    assert np.mean(res.label[inside] == "wave_right") > 0.9
    # the core alone (and the unknown rules), on the same analysis grid, flips hands 6 times
    cfg = sg.SegmentationConfig()
    phi, mask, grid = sg.human_link_postures(rec, cfg)
    t_len = len(phi)
    phi_p, mask_p = sg.pad_to(phi, mask, sg.bucket_length(t_len))
    core = jax.device_get(sg.segment_arrays(phi_p, mask_p, rep, cfg))
    label = np.asarray(core.label)[:t_len]
    label = np.where(recording_unknown(label, phi, grid.joints, mask, rep, cfg), U, label)
    sel = (grid.time >= res.time[inside][0]) & (grid.time <= res.time[inside][-1])
    motions = np.array(rep.module_motions + ("",), dtype=object)
    assert _wave_switches(motions[np.where(label >= 0, label, -1)][sel]) >= 3


def test_real_recording_has_no_segment_under_half_a_second(utk):
    """UTKinect s01_e01 (a ~7.5 Hz clock, no clock gap, tracked throughout): every segment,
    from its first to its last frame, lasts at least min_segment_s."""
    _, res = utk
    assert len(res.segments) > 10
    short = [(s.motion, s.start, s.end) for s in res.segments if s.end - s.start < 0.5 - 1e-6]
    assert short == []
