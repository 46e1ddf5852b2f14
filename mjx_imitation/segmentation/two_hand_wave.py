"""A wave with both hands gets one stable label: numpy, after the jitted core.

The repertoire waves with one arm (``wave_right``, ``wave_left`` and their styles). A person
waving with both hands matches both one-hand modules about equally, so the best module, frame
by frame, flips between the two hands. Here a wave (a run of frames labelled either hand's
wave) during which both forearms point up is labelled ``wave_right`` throughout (each frame the
best-scoring module of that motion): a two-hand wave is always read as the right arm's wave,
which the robot performs; a one-hand wave keeps its hand, because the other forearm hangs.

Applied by :func:`mjx_imitation.segmentation.segment_recording` (in one piece or chunk by
chunk, :mod:`mjx_imitation.segmentation.windows`) and by the live segmenter
(:mod:`mjx_imitation.segmentation.live`) to the core's label indices after the ``unknown``
rules and before the ``min_segment_s`` merge. The measure is a function of each frame alone
(:func:`lower_forearm`), averaged over the centred box of ``config.unknown_window_s``; the
runs are read after (:func:`two_hand_waves`).
"""

from __future__ import annotations

import numpy as np

from mjx_imitation.repertoire import Repertoire
from mjx_imitation.segmentation.config import SegmentationConfig
from mjx_imitation.segmentation.unknown_rules import box_mean
from mjx_imitation.skeleton import LINKS

__all__ = ["ONE_HAND", "OTHER_HAND", "lower_forearm", "two_hand_frames", "two_hand_waves",
           "one_hand_label", "two_hand_wave"]

ONE_HAND = "wave_right"
"""The motion a wave with both hands is labelled."""
OTHER_HAND = "wave_left"
"""The motion whose frames become :data:`ONE_HAND` where both hands wave."""

_FOREARMS = (LINKS.index(("ELBOW_LEFT", "WRIST_LEFT")), LINKS.index(("ELBOW_RIGHT", "WRIST_RIGHT")))


def lower_forearm(link_postures) -> np.ndarray:
    """[T] float64: the smaller of the two forearms' vertical components (phi_z of the link
    posture, Eq. 1: the sine of the lower forearm's elevation; > 0 when both hands are above
    their elbows, about -1 with an arm hanging). link_postures: [T, 11, 3]."""
    return np.asarray(link_postures, float)[:, np.asarray(_FOREARMS), 2].min(axis=1)


def two_hand_frames(lower, mask, config: SegmentationConfig) -> np.ndarray:
    """[T] bool: frames where both forearms are raised, the box mean of ``lower`` [T]
    (:func:`lower_forearm`) over the valid frames (``mask`` [T]) of the centred
    ``config.unknown_window_s`` above ``config.two_hand_raised``. All False when that is None."""
    lower = np.asarray(lower, float)
    if config.two_hand_raised is None:
        return np.zeros(lower.shape, bool)
    width = max(1, int(round(config.unknown_window_s * config.rate_hz)))
    ok = np.asarray(mask, bool)
    return ok & (box_mean(lower, ok, width) > config.two_hand_raised)


def two_hand_waves(label, both, repertoire: Repertoire) -> np.ndarray:
    """[T] bool: the :data:`OTHER_HAND` frames of every wave with both hands.

    Args:
      label: [T] the core's label indices (module index, UNKNOWN_INDEX, NO_VOTE_INDEX);
        both: [T] :func:`two_hand_frames`.
    A wave is a run of frames labelled either hand's wave (any style); it is a wave with both
    hands when ``both`` holds on one of its frames. The whole run counts, not only those
    frames: people lower their arms for a moment between bursts of waving, and the hand that
    fits best there flips as it does everywhere else in a two-hand wave.
    """
    label = np.asarray(label)
    motions = repertoire.module_motions
    pad = len(motions)

    def of(names):
        flags = np.array([m in names for m in motions] + [False], bool)
        return flags[np.where(label >= 0, label, pad)]

    other = of((OTHER_HAND,))
    wave = of((ONE_HAND, OTHER_HAND))
    out = np.zeros(label.shape, bool)
    if ONE_HAND not in motions or not other.any():
        return out
    both = np.asarray(both, bool)
    edges = np.flatnonzero(np.diff(np.concatenate([[0], wave.astype(int), [0]])))
    for a, b in zip(edges[::2], edges[1::2]):  # wave runs [a, b)
        if both[a:b].any():
            out[a:b] = other[a:b]
    return out


def one_hand_label(label, score, flip, repertoire: Repertoire) -> np.ndarray:
    """[T] int32: ``label`` with every frame where ``flip`` [T] holds (:func:`two_hand_waves`)
    relabelled with the :data:`ONE_HAND` module of the highest ``score`` [T, M] at that frame
    (left as it is where no such module has a finite score). label: [T] the core's label
    indices."""
    label = np.asarray(label).astype(np.int32)
    target = [i for i, m in enumerate(repertoire.module_motions) if m == ONE_HAND]
    flip = np.asarray(flip, bool)
    if not target or not flip.any():
        return label
    s = np.asarray(score, float)[:, target]
    s = np.where(np.isfinite(s), s, -np.inf)
    best = np.asarray(target)[np.argmax(s, axis=1)]
    flip = flip & np.isfinite(s.max(axis=1))
    return np.where(flip, best, label).astype(np.int32)


def two_hand_wave(label, score, lower, mask, repertoire: Repertoire,
                  config: SegmentationConfig) -> np.ndarray:
    """[T] int32: the core's labels with the waves of both hands read as :data:`ONE_HAND`.

    Args:
      label: [T] the core's label indices (after the ``unknown`` rules); score: [T, M] every
        module's score (``SegmentArrays.score``, NaN where a module may not label the frame);
        lower: [T] :func:`lower_forearm`; mask: [T] valid frames; all on the analysis grid.
    """
    flip = two_hand_waves(label, two_hand_frames(lower, mask, config), repertoire)
    return one_hand_label(label, score, flip, repertoire)
