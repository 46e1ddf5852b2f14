"""The ``unknown`` rules that read a whole recording: numpy, after the jitted core.

The core (:mod:`mjx_imitation.segmentation.core`) labels each frame with its best module and
already turns some frames ``unknown`` from link postures alone (a similarity too low, a body link
far from the module, a held posture no module has). The rules here need what the core does not
see, the joints in the recording's world frame or whole runs of one label, and are applied by
:func:`mjx_imitation.segmentation.segment_recording` to the core's label indices
(``SegmentArrays.label``) before the ``min_segment_s`` merge. Each returns a [T] bool mask of
the frames it makes unknown; :func:`recording_unknown` combines them, every rule reading the
core's labels (so their order does not matter). What the rules read of each frame is a function
of that frame alone (:class:`FrameMeasures`); the windows and runs come after, so a long
recording measured chunk by chunk and joined gets the same masks (:func:`measures_unknown`).

  travel       a ``walk`` whose pelvis does not travel (:func:`walk_without_travel`)
  deep bend    a ``bow`` whose chest turns more than ~73 deg forward, deeper than a bow
               (:func:`deep_bow`)
  hands front  a periodic label (walk, waves) while both hands are held together in front
               (:func:`hands_in_front`, :func:`periodic_hands_in_front`)
  seated bow   a ``bow`` run that begins or ends seated or squatting (:func:`seated_bow`)

Thresholds are :class:`~mjx_imitation.segmentation.config.SegmentationConfig` fields, each
documented there with how it was chosen; windows are centred boxes of
``config.unknown_window_s`` at ``config.rate_hz`` (the travel rule:
``config.unknown_travel_window_s``).
"""

from __future__ import annotations

from typing import NamedTuple

import numpy as np

from mjx_imitation.repertoire import Repertoire
from mjx_imitation.segmentation.config import SegmentationConfig
from mjx_imitation.skeleton import JOINT_INDEX, LINKS

__all__ = ["HandsFeatures", "FrameMeasures", "pelvis_travel_speed", "travel_speed",
           "walk_without_travel", "box_mean", "box_min", "deep_bow", "hands_in_front",
           "periodic_hands_in_front", "seated_bow", "thighs_forward", "thigh_measure",
           "trunk_height", "frame_measures", "join_measures", "measures_unknown",
           "recording_unknown"]

_UPPER_TRUNK = LINKS.index(("SPINE", "SHOULDER_CENTER"))
_FOREARMS = (LINKS.index(("ELBOW_LEFT", "WRIST_LEFT")), LINKS.index(("ELBOW_RIGHT", "WRIST_RIGHT")))
_THIGHS = (LINKS.index(("HIP_LEFT", "KNEE_LEFT")), LINKS.index(("HIP_RIGHT", "KNEE_RIGHT")))


def _window_bounds(t_len: int, width: int):
    """[T] start (inclusive) and end (exclusive) of the centred box of ``width`` frames around
    each frame, cut at the recording's ends (the box of the core's held-posture rules)."""
    idx = np.arange(t_len)
    return np.clip(idx - width // 2, 0, t_len), np.clip(idx - width // 2 + width, 0, t_len)


def box_mean(x, mask, width: int) -> np.ndarray:
    """[T] float64: the mean of ``x`` [T] over the valid frames (``mask``) of the centred box of
    ``width`` frames around each frame (cut at the ends); 0 where the box holds no valid frame."""
    x = np.where(np.asarray(mask, bool), np.asarray(x, float), 0.0)
    m = np.asarray(mask, float)
    lo, hi = _window_bounds(len(x), max(1, int(width)))
    cx = np.concatenate([[0.0], np.cumsum(x)])
    cm = np.concatenate([[0.0], np.cumsum(m)])
    return (cx[hi] - cx[lo]) / np.maximum(cm[hi] - cm[lo], 1.0)


def box_min(x, mask, width: int) -> np.ndarray:
    """[T] float64: the minimum of ``x`` [T] over the valid frames of the same centred box;
    +inf where the box holds no valid frame."""
    x = np.where(np.asarray(mask, bool), np.asarray(x, float), np.inf)
    width = max(1, int(width))
    pad = np.concatenate([np.full(width // 2, np.inf), x, np.full(width, np.inf)])
    # frame i's box covers frames i - width // 2 ... i - width // 2 + width - 1 (inf outside)
    return np.lib.stride_tricks.sliding_window_view(pad, width)[: len(x)].min(axis=1)


def pelvis_travel_speed(joints, mask, rate_hz: float, window_s: float) -> np.ndarray:
    """[T] float64, m/s: how fast the pelvis travels over the ground around each frame.

    Args:
      joints: [T, J, 3] joint positions (m) in the recording's world frame (z up), at
        ``rate_hz`` (the resampled recording of
        :func:`mjx_imitation.segmentation.human_link_postures`); mask: [T] valid frames (the
        pelvis of an invalid frame is interpolated from the valid ones).
      window_s: the centred window (s); near the recording's ends it is shifted to lie inside
        (a recording shorter than the window: the whole recording).
    The horizontal (x, y) distance between the HIP_CENTER positions at the window's first and
    last frame over the time between them: the straight-line travel, so sensor jitter, which
    adds up along the path, does not count. 0 where no frame is valid.
    """
    return travel_speed(np.asarray(joints, float)[:, JOINT_INDEX["HIP_CENTER"], :2], mask, rate_hz,
                        window_s)


def travel_speed(pelvis_xy, mask, rate_hz: float, window_s: float) -> np.ndarray:
    """[T] float64, m/s: :func:`pelvis_travel_speed` of the pelvis track ``pelvis_xy`` [T, 2]
    (HIP_CENTER x, y in m, world frame) alone."""
    p = np.asarray(pelvis_xy, float)
    t_len = len(p)
    ok = np.asarray(mask, bool) & np.all(np.isfinite(p), axis=1)
    if not ok.any():
        return np.zeros(t_len)
    idx = np.arange(t_len)
    p = np.stack([np.interp(idx, idx[ok], p[ok, c]) for c in range(2)], axis=1)
    w = max(2, int(round(window_s * rate_hz)))
    lo = np.clip(idx - w // 2, 0, max(t_len - w, 0))  # near an end: the window shifted inside
    hi = np.minimum(lo + w - 1, t_len - 1)
    return np.linalg.norm(p[hi] - p[lo], axis=1) * rate_hz / np.maximum(hi - lo, 1)


def _per_label(module_flags, label) -> np.ndarray:
    """[T] bool: ``module_flags`` [M] (one per module) at each label index; False where the label
    is no module (UNKNOWN_INDEX, NO_VOTE_INDEX < 0)."""
    flags = np.array(list(module_flags) + [False], bool)
    label = np.asarray(label)
    return flags[np.where(label >= 0, label, len(flags) - 1)]


def _motion_of_label(label, repertoire: Repertoire, motion: str) -> np.ndarray:
    """[T] bool: the label is a module of ``motion`` (any of its styles)."""
    return _per_label([m == motion for m in repertoire.module_motions], label)


def walk_without_travel(label, travel, repertoire: Repertoire, config: SegmentationConfig):
    """[T] bool: frames labelled ``walk`` (any of its styles) whose pelvis does not travel.

    Args:
      label: [T] int, the core's label indices (``SegmentArrays.label``: module index,
        UNKNOWN_INDEX, NO_VOTE_INDEX); travel: [T] the pelvis's horizontal speed, m/s
        (:func:`pelvis_travel_speed`).
    True where the label's motion is ``walk`` and ``travel < config.unknown_walk_travel``: a
    walk moves the body over the ground; stepping on the spot (jogging in place) or moving
    the legs while standing is not the repertoire's walk. All False when the threshold is None.
    """
    label = np.asarray(label)
    if config.unknown_walk_travel is None:
        return np.zeros(label.shape, bool)
    return _motion_of_label(label, repertoire, "walk") & (np.asarray(travel) < config.unknown_walk_travel)


def _window(config: SegmentationConfig) -> int:
    return max(1, int(round(config.unknown_window_s * config.rate_hz)))


def deep_bow(label, link_postures, mask, repertoire: Repertoire, config: SegmentationConfig):
    """[T] bool: frames labelled ``bow`` whose chest goes down deeper than a bow.

    Args:
      label: [T] the core's label indices; link_postures: [T, 11, 3] (Eq. 1, hip frame, z up);
        mask: [T] valid frames.
    True where the label is ``bow`` and the upper trunk link's (SPINE -> SHOULDER_CENTER)
    vertical component, the cosine of its tilt from vertical, has its minimum over the centred
    ``unknown_window_s`` below ``config.unknown_bow_trunk``: the chest turned more than
    arccos(threshold) forward (0.3: ~73 deg), bending down to the floor. The robot's bow tilts
    the trunk ~35 deg (0.82), people's bows in the shared recordings down to ~0.38. All False
    when the threshold is None.
    """
    return _deep_bow(label, trunk_height(link_postures), mask, repertoire, config)


def _deep_bow(label, trunk_z, mask, repertoire: Repertoire, config: SegmentationConfig):
    label = np.asarray(label)
    if config.unknown_bow_trunk is None:
        return np.zeros(label.shape, bool)
    lowest = box_min(trunk_z, mask, _window(config))
    return _motion_of_label(label, repertoire, "bow") & (lowest < config.unknown_bow_trunk)


class HandsFeatures(NamedTuple):
    """Per-frame measures of where the two hands are, each a box mean over ``unknown_window_s``.

    forward: [T] the smaller of the two forearms' forward components (phi_y of the link
      posture, Eq. 1, hip frame; 1: pointing straight ahead, 0: down, up or sideways).
    raised: [T] the larger of the two forearms' vertical components (phi_z; the sine of the
      higher forearm's elevation; negative when both hang).
    gap: [T] the distance between the wrists over the distance between the shoulders
      (dimensionless, frame-free; ~1.2-2.6 with the arms hanging at the sides).
    """

    forward: np.ndarray
    raised: np.ndarray
    gap: np.ndarray


def hands_in_front(joints, link_postures, mask, config: SegmentationConfig) -> HandsFeatures:
    """:class:`HandsFeatures` of a recording.

    Args:
      joints: [T, 16, 3] joint positions (m, any frame: only distances are read);
        link_postures: [T, 11, 3] (Eq. 1); mask: [T] valid frames.
    """
    return _hands_features(frame_measures(link_postures, joints, mask), mask, config)


def _hands_features(m: "FrameMeasures", mask, config: SegmentationConfig) -> HandsFeatures:
    w = _window(config)
    return HandsFeatures(forward=box_mean(m.forward, mask, w), raised=box_mean(m.raised, mask, w),
                         gap=box_mean(m.gap, m.gap_ok, w))


def periodic_hands_in_front(label, hands: HandsFeatures, repertoire: Repertoire,
                            config: SegmentationConfig):
    """[T] bool: frames with a periodic label (walk, waves) while both hands are held together
    in front of the body.

    True where the label's module is periodic and, over ``unknown_window_s``: both forearms
    point forward (``hands.forward > config.unknown_hands_forward``), neither is raised
    (``hands.raised < config.unknown_hands_raised``) and the wrists are closer together than
    ``config.unknown_hands_gap`` shoulder widths: carrying a box while walking, clapping,
    rubbing the hands, jogging with the fists in front. The robot's walk swings its arms at its
    sides and its waves raise one arm. Stand and bow are exempt: people stand and bow with the
    hands clasped in front. All False when any of the three thresholds is None.
    """
    label = np.asarray(label)
    if None in (config.unknown_hands_forward, config.unknown_hands_raised, config.unknown_hands_gap):
        return np.zeros(label.shape, bool)
    per = _per_label(repertoire.periodic, label)
    return (per & (hands.forward > config.unknown_hands_forward)
            & (hands.raised < config.unknown_hands_raised) & (hands.gap < config.unknown_hands_gap))


def thighs_forward(link_postures, mask, config: SegmentationConfig) -> np.ndarray:
    """[T]: the horizontal part of the mean of the two thighs' postures (Eq. 1), box-averaged over
    ``unknown_window_s``: the measure of the core's thighs-forward rule
    (:func:`mjx_imitation.segmentation.core.held_posture_unknown`), ~0 standing, ~1 seated."""
    return box_mean(thigh_measure(link_postures), mask, _window(config))


def thigh_measure(link_postures) -> np.ndarray:
    """[T] float64: the horizontal part of the mean of the two thighs' postures, per frame (the
    measure :func:`thighs_forward` averages)."""
    phi = np.asarray(link_postures, float)
    return np.linalg.norm(phi[:, np.asarray(_THIGHS), :2].mean(axis=1), axis=-1)


def trunk_height(link_postures) -> np.ndarray:
    """[T] float64: the upper trunk link's vertical component per frame (the cosine of its tilt,
    the measure :func:`deep_bow` takes the minimum of)."""
    return np.asarray(link_postures, float)[:, _UPPER_TRUNK, 2]


def seated_bow(label, thighs, repertoire: Repertoire, config: SegmentationConfig):
    """[T] bool: the frames of every ``bow`` run that begins or ends seated or squatting.

    Args:
      label: [T] the core's label indices; thighs: [T] :func:`thighs_forward`.
    A bow starts and ends standing. A run of ``bow`` labels with a frame whose thighs are
    forward (``thighs > config.unknown_thigh_forward``, the core's seated measure) inside it, on
    the frame just before or after it, or up to ``config.unknown_seated_gap_s`` beyond those
    two frames, is sitting down,
    standing up or squatting to pick something up, whose lean reads as a bow. All False when
    ``unknown_seated_gap_s`` or ``unknown_thigh_forward`` is None.
    """
    label = np.asarray(label)
    out = np.zeros(label.shape, bool)
    if config.unknown_seated_gap_s is None or config.unknown_thigh_forward is None:
        return out
    seated = np.asarray(thighs) > config.unknown_thigh_forward
    gap = int(round(config.unknown_seated_gap_s * config.rate_hz))
    bow = _motion_of_label(label, repertoire, "bow")
    edges = np.flatnonzero(np.diff(np.concatenate([[0], bow.astype(int), [0]])))
    for a, b in zip(edges[::2], edges[1::2]):  # runs [a, b)
        if seated[max(a - 1 - gap, 0): min(b + 1 + gap, len(label))].any():
            out[a:b] = True
    return out


def recording_unknown(label, link_postures, joints, mask, repertoire: Repertoire,
                      config: SegmentationConfig) -> np.ndarray:
    """[T] bool: the frames any rule of this module makes unknown.

    Args:
      label: [T] the core's label indices (``SegmentArrays.label``); link_postures: [T, 11, 3];
        joints: [T, 16, 3] (m, the recording's world frame, z up); mask: [T] valid frames; all
        on the core's analysis grid (``config.rate_hz``).
    Frames without a vote (NO_VOTE_INDEX) are never made unknown (no rule matches them).
    """
    return measures_unknown(label, frame_measures(link_postures, joints, mask), mask, repertoire,
                            config)


class FrameMeasures(NamedTuple):
    """What the rules read of each frame, before any window (float64, [T] each; [T, 2] pelvis).

    pelvis_xy: HIP_CENTER's horizontal position (m, world frame); trunk_z: :func:`trunk_height`;
    forward, raised: the smaller forearm phi_y and the larger forearm phi_z (:class:`HandsFeatures`
    before the box mean); gap: wrist distance over shoulder width, 0 where ``gap_ok`` is False
    (an invalid frame, no wrist, shoulders closer than 1 mm); thighs: :func:`thigh_measure`;
    lower: the smaller forearm phi_z (the measure of
    :mod:`mjx_imitation.segmentation.two_hand_wave`).
    Every field is a function of its own frame only, so the measures of a long recording can be
    computed piece by piece and joined; the windows are applied to the joined arrays
    (:func:`measures_unknown`).
    """

    pelvis_xy: np.ndarray
    trunk_z: np.ndarray
    forward: np.ndarray
    raised: np.ndarray
    gap: np.ndarray
    gap_ok: np.ndarray
    thighs: np.ndarray
    lower: np.ndarray


def frame_measures(link_postures, joints, mask) -> FrameMeasures:
    """:class:`FrameMeasures` of link_postures [T, 11, 3], joints [T, 16, 3] (m, world frame, z
    up) and mask [T] (valid frames)."""
    phi = np.asarray(link_postures, float)
    j = np.asarray(joints, float)
    fa = phi[:, np.asarray(_FOREARMS)]  # [T, 2, 3]
    wrists = np.linalg.norm(j[:, JOINT_INDEX["WRIST_LEFT"]] - j[:, JOINT_INDEX["WRIST_RIGHT"]], axis=-1)
    shoulders = np.linalg.norm(j[:, JOINT_INDEX["SHOULDER_LEFT"]] - j[:, JOINT_INDEX["SHOULDER_RIGHT"]],
                               axis=-1)
    ok = np.asarray(mask, bool) & np.isfinite(wrists) & (shoulders > 1e-3)
    gap = np.where(ok, wrists / np.where(ok, shoulders, 1.0), 0.0)
    # copies, not views: a chunk's measures must not keep its joints and postures alive
    return FrameMeasures(pelvis_xy=j[:, JOINT_INDEX["HIP_CENTER"], :2].copy(),
                         trunk_z=trunk_height(phi).copy(), forward=fa[:, :, 1].min(axis=1),
                         raised=fa[:, :, 2].max(axis=1), gap=gap, gap_ok=ok, thighs=thigh_measure(phi),
                         lower=fa[:, :, 2].min(axis=1))


def join_measures(parts) -> FrameMeasures:
    """The :class:`FrameMeasures` of consecutive stretches of frames, joined in order."""
    parts = list(parts)
    return FrameMeasures(*(np.concatenate([getattr(p, f) for p in parts])
                           for f in FrameMeasures._fields))


def measures_unknown(label, measures: FrameMeasures, mask, repertoire: Repertoire,
                     config: SegmentationConfig) -> np.ndarray:
    """[T] bool: :func:`recording_unknown` from the frames' :class:`FrameMeasures`."""
    label = np.asarray(label)
    out = np.zeros(label.shape, bool)
    if config.unknown_walk_travel is not None:
        travel = travel_speed(measures.pelvis_xy, mask, config.rate_hz, config.unknown_travel_window_s)
        out |= walk_without_travel(label, travel, repertoire, config)
    out |= _deep_bow(label, measures.trunk_z, mask, repertoire, config)
    if None not in (config.unknown_hands_forward, config.unknown_hands_raised, config.unknown_hands_gap):
        out |= periodic_hands_in_front(label, _hands_features(measures, mask, config), repertoire,
                                       config)
    if config.unknown_seated_gap_s is not None and config.unknown_thigh_forward is not None:
        out |= seated_bow(label, box_mean(measures.thighs, mask, _window(config)), repertoire, config)
    return out
