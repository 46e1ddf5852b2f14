"""The rules of the segmentation and their defaults (:class:`SegmentationConfig`).

One frozen dataclass, hashable, so that it is a static argument of the jitted core
(:mod:`mjx_imitation.segmentation.core`); the post-processing
(:mod:`mjx_imitation.segmentation.segments`) reads its label rules. Checked on construction
(ConfigError naming the field).
"""

from __future__ import annotations

import dataclasses
import math

from mjx_imitation.errors import ConfigError

__all__ = ["SegmentationConfig", "UNKNOWN", "UNKNOWN_INDEX", "NO_VOTE_INDEX"]

UNKNOWN = "unknown"
"""The label of frames that no repertoire module explains (see SegmentationConfig)."""
UNKNOWN_INDEX = -2
"""The core's label index for :data:`UNKNOWN` (module indices are >= 0)."""
NO_VOTE_INDEX = -1
"""The core's label index of a frame without a vote (padding, a long tracking gap)."""


@dataclasses.dataclass(frozen=True)
class SegmentationConfig:
    """Every rule of the segmentation, with its default (hashable: a jit static argument).

    Sampling and windows:
      rate_hz: the analysis rate (Hz); recordings are resampled to it (default 30, KINECT's).
      window_s: sliding window over which S and the link activity are scored (s), 2.0: short
        enough to resolve a 1 s stand between two bows, long enough for ~2 wave cycles.
      period_window_s: the window, centred like the scoring window, on which tau_m is found
        (s), 3.0: two cycles of the slowest period searched (max_period_s).
      hop_s: step between window starts (s), 0.3 (rounded to whole frames).
      max_gap_s: a resampled frame farther than this from every source frame (a tracking gap)
        is masked out (s), 0.35.
      min_window_valid: a window with fewer valid frames than this fraction of its length does
        not vote (0.3). A recording without one voting window (at the defaults: under 0.6 s of
        tracked frames) is refused as too short; any longer clip is labelled.
      min_cycle_s: 1.0 s, one cycle of the repertoire's slowest loop (walk, P = 1 s): a
        recording shorter than this is labelled, but its segments get no period (null): less
        than one cycle cannot show one. Non-periodic motions need no cycle.
      smooth_s: Gaussian sigma (s) of the temporal smoothing of the human link postures
        (renormalised), against sensor jitter; 0.05 s.

    Period (Eq. 3, passed to :func:`mjx_imitation.similarity.period`):
      min_period_s, max_period_s: the search range, 0.35 to 1.5 s (waves ~0.4-1 s, walking
        strides ~0.9-1.4 s); min_strength 0.3 (rho at the peak; below it: not periodic);
        period_smooth_s 0.05, min_prominence 0.1, harmonic_ratio 0.8 (see that function).

    Periodic modules (Eq. 4):
      num_alpha: phase grid size (16, refined by a parabola).
      num_periods: the robot cycle is pre-warped (Eq. 4) at this many human periods
        P / speed, speeds geometric in [min_speed, max_speed] (28: ~6 % apart); tau_m uses the
        nearest one (the reported period is tau_m itself).
      speeds: extra human periods tried as P / speed, besides tau_m: (0.6, 0.8, 1.0, 1.25),
        so a window without a period (or with a wrong one) is still compared fairly.
      min_speed, max_speed: 0.5, 2.5 (robot seconds per human second; also the bow's range).

    Non-periodic modules (aligned Eq. 2):
      num_speeds 7, num_offsets 17 (grid of :func:`mjx_imitation.similarity.aligned_similarity`).

    Score:
      activity_weight: weight of the link-activity mismatch D (1.0; 0 gives the paper's plain
        argmax of S).
      activity_floor: deviation (RMS of unit-vector differences) below which a link counts as
        still: sensor noise and sway (0.05, about 3 degrees).
      activity_scales: D compares the human's link activity with the module's scaled by the
        best of these factors (1, 1.5, 2, 3): a person strides and swings the arms two to three
        times as far as the 0.34 m robot's walk does, so the PATTERN of moving links is compared
        up to a common scale; (1.0,) compares magnitudes as they are.
      link_weights: how Eq. 2 weighs the 11 links within a window. "human" (default): link i
        weighs link_weight_base + relu(sigma_h,i - activity_floor), the SAME weights for every
        module of the window, so the links the person moves decide which module matches (a
        one-arm wave is 2 of 11 links: with equal weights the other 9 make "stand" win);
        "union": max of the human's and the module's own link activity (per module); "none":
        equal weights, the paper's Eq. 2.
      link_weight_base: weight of a still link (0.05, the noise floor's scale): with no link
        moving every weight is equal and S is Eq. 2.
      min_coverage: a non-periodic module with a moving part (bow: its start and end hold the
        standing posture) votes for a frame only through windows whose best alignment puts the
        frame on that moving part (robot frames farther than activity_floor, RMS over links, from
        both end postures), and may label the frame only when those windows hold at least this
        fraction of the frame's window weight (0.5; 0 disables). A module without a moving part
        (stand) is not restricted.
      still_s: a frame where every link's RMS deviation from its mean over still_s seconds around
        it is below activity_floor is "still", and periodic modules (which move their links
        through the whole cycle) may not label it (0.5 s; 0 disables) ...
      still_margin: ... unless the frame's posture alone picks the periodic module: its Eq. 2 S
        beats the best non-periodic module's S by at least this much (0.05, the mean over 11
        links, i.e. about one link turned by a right angle; None: no exception). A raised hand
        waved only from the wrist has no moving link but keeps the wave's pose; a person
        standing still has no walking phase whose pose beats standing by that much.

    Unknown motions (label ``unknown``, :data:`UNKNOWN`): the repertoire does not explain the
    frame, so nothing is imitated there.
      unknown_similarity: a frame whose best module's S (Eq. 2 with the link weights above) is
        below this is unknown: no module is similar enough (0.15; None: off). Real people doing
        a repertoire motion score down to about 0.2 (a two-hand wave against the one-hand
        modules), so this only catches what is far from every module (an upside-down or
        collapsed skeleton).
      unknown_link_similarity: a frame is unknown when, at the best module's alignment, one of
        the person's trunk or leg links (the 7 links that do not belong to an arm) has a mean
        Eq. 2 term below this over the windows holding the frame (0.3, i.e. the link about 73
        degrees or more from the module's; None: off): the module has no such body posture
        (seated, crouched, bent far deeper than a bow, lying). The arms are not checked: people
        wave with one hand or two and swing or bend their arms in many styles that still count
        as the repertoire's motions.
        Both defaults were chosen on the shared real recordings (``scripts/bench_segmentation.py``,
        ``docs/perf.md``) so that no labelled repertoire frame there becomes unknown; 0.31 for
        the link threshold already costs frames.
      Held postures (:func:`mjx_imitation.segmentation.core.held_posture_unknown`): two
      per-frame posture measures (sines of angles, dimensionless), each averaged over a centred
      box of unknown_window_s (1.0 s, about one cycle; a motion, not a single frame):
      unknown_forearm_level: unknown where max over the two forearms of |phi_z| (the sine of
        the forearm's elevation) averages below this (0.3, both forearms within ~17 deg of
        horizontal; None: off): the hands are held in front of the body (carrying, clapping,
        holding, pushing a cart). Every module keeps one forearm hanging or raised (>= 0.92 over
        all their frames), and so do people standing, walking, bowing and waving.
      unknown_thigh_forward: where the best module is NOT periodic (stand, bow), unknown when
        the horizontal part of the mean of the two thighs' postures averages above this (0.35,
        both thighs ~20 deg forward of vertical together; None: off): sitting down, seated,
        standing up, squatting. Periodic labels are exempt: a stride swings the thighs in
        opposite phase, and the Kinect's frontal leg tracking leans both forward at times
        (applied to walk frames too, 0.35 costs 0.20 of walk recall).
        Both thresholds were chosen on one half of the labelled files (md5 of the file name,
        even) and checked on the other. Measured (docs/perf.md, 2-core CPU, 2026-12-15): frames
        of the other / bend / jog_in_place rows labelled unknown 4.5 % -> 22.4 % (accuracy
        0.932 -> 0.931, mean recall 0.924 -> 0.923; held-out half 21.2 %); 0.4 for the forearm
        rule gives 19.4 % alone at accuracy 0.923. The target of 70 % is not met: jogging in
        place (0 %), the arm gestures labelled waves (push, pull, throw) and the walking part of
        carry/pickUp keep repertoire-like postures; see docs/perf.md.
      Travel (:func:`mjx_imitation.segmentation.unknown_rules.walk_without_travel`, on the pelvis
      track of the recording, :func:`mjx_imitation.segmentation.unknown_rules.pelvis_travel_speed`;
      applied by
      :func:`segment_recording`, not by :func:`segment_arrays`, which sees link postures only):
      unknown_walk_travel: a frame labelled ``walk`` is unknown where the pelvis (HIP_CENTER)
        travels horizontally, in the recording's world frame, less than this speed (m/s) over
        the centred unknown_travel_window_s (0.12 m/s; None: off): stepping on the spot
        (jogging in place), or a person who stands, bends or picks something up while their
        legs and arms move like a walk's. A real walk travels (the people of the shared
        recordings: 0.2-1.5 m/s, median per row 0.4 m/s toward the camera; the procedural
        demonstrator ~1 m/s); a walk on a treadmill does not and is labelled unknown.
      unknown_travel_window_s: the window of that speed (s), 2.0: the straight-line distance
        between the pelvis positions at its two ends over the time between them, so sensor
        jitter does not add up as it would along the path.
        Chosen on the md5-even half of the labelled files and checked on the other half.
        Measured (docs/perf.md, 2-core CPU, 2026-12-15): non-repertoire frames labelled unknown
        22.4 % -> 39.8 % (jogging in place 0 -> 56 %; held-out half 38.5 %), accuracy 0.931 ->
        0.930, mean recall 0.923 -> 0.922 (6 walk frames). Still not 70 %: push, pull, throw and
        jogging labelled as a wave keep a wave's arm postures.
      Whole-recording rules (:mod:`mjx_imitation.segmentation.unknown_rules`, applied by
      :func:`segment_recording` like the travel rule; the windows are unknown_window_s boxes):
      unknown_bow_trunk: a frame labelled ``bow`` is unknown where the upper trunk link's
        vertical component (the cosine of its tilt) has its minimum over the window below this
        (0.3: the chest more than ~73 deg forward, the scale of unknown_link_similarity; None:
        off): bending down to the floor, deeper than a bow (the robot's bow tilts the trunk
        ~35 deg, the people's bows of the shared recordings down to ~0.38).
      unknown_hands_forward, unknown_hands_raised, unknown_hands_gap: a frame with a periodic
        label (walk, waves) is unknown where, averaged over the window, both forearms point
        forward (the smaller forward component phi_y above unknown_hands_forward, 0.3), neither
        is raised (the larger phi_z below unknown_hands_raised, 0.5) and the wrists are closer
        than unknown_hands_gap shoulder widths (1.5): the hands held together in front,
        carrying a box while walking, clapping, jogging with the fists in front. The robot's
        walk swings the arms at its sides, its waves raise one arm. Stand and bow are exempt
        (people stand and bow with the hands clasped). Any of the three None: off.
      unknown_seated_gap_s: a ``bow`` run is unknown where a frame within this many seconds of
        its ends (or inside it) is seated: its thighs-forward measure above
        unknown_thigh_forward (1.0 s; None: off). A bow starts and ends standing; sitting
        down, standing up and squatting to pick something up lean forward like one.
        Chosen on the md5-even half of the labelled files (the largest gain costing at most
        0.003 of accuracy and 0.005 of mean recall there) and checked on the other half; for
        unknown_bow_trunk that half could not tell 0.25-0.35 apart and preferred 0.4, which the
        other half refutes (people's bows there reach 0.35-0.4), so the link scale 0.3 was kept.
        Measured (docs/perf.md, 2-core CPU, 2026-12-15): non-repertoire frames labelled unknown
        39.8 % -> 73.7 % (held-out half 70.7 %), accuracy 0.930 -> 0.925, mean recall 0.922 ->
        0.921. Push, pull, throw and a raised hand held still keep a wave's arm postures.

    Labels:
      two_hand_raised: a wave (a run of frames labelled wave_right or wave_left, any style)
        with a frame where both forearms point up (the lower forearm's vertical component
        phi_z, averaged over the unknown_window_s box, above this: -0.3, neither forearm more
        than ~17 deg below horizontal; None: off) is a wave with both hands and is labelled
        ``wave_right`` throughout (:mod:`mjx_imitation.segmentation.two_hand_wave`): one stable
        answer where the two one-hand modules match about equally. In the shared recordings the resting
        forearm of a one-hand wave averages -0.66 or lower, the two-hand waves' median -0.37 to
        0.87 per clip.
      min_segment_s: runs of one label (a module, or unknown) shorter than this are merged
        into a neighbouring run (0.5 s), shortest first: the neighbour whose module's mean score
        for that stretch is higher; a run next to an unknown stretch joins its other neighbour
        where that module may label it, else the unknown stretch. A run is measured as a
        segment is, from its first to its last frame on the file's clock, so no segment is
        shorter; a run with no labelled neighbour (between tracking gaps or clock gaps, or a
        whole recording) stays. Applied by :func:`segment_recording`, not by
        :func:`segment_arrays` (:func:`mjx_imitation.segmentation.segments.merge_short_runs`).
    """

    rate_hz: float = 30.0
    window_s: float = 2.0
    period_window_s: float = 3.0
    hop_s: float = 0.3
    max_gap_s: float = 0.35
    min_window_valid: float = 0.3
    min_cycle_s: float = 1.0
    smooth_s: float = 0.05
    min_period_s: float = 0.35
    max_period_s: float = 1.5
    min_strength: float = 0.3
    period_smooth_s: float = 0.05
    min_prominence: float = 0.1
    harmonic_ratio: float = 0.8
    num_alpha: int = 16
    num_periods: int = 28
    speeds: tuple[float, ...] = (0.6, 0.8, 1.0, 1.25)
    min_speed: float = 0.5
    max_speed: float = 2.5
    num_speeds: int = 7
    num_offsets: int = 17
    activity_weight: float = 1.0
    activity_floor: float = 0.05
    activity_scales: tuple[float, ...] = (1.0, 1.5, 2.0, 3.0)
    link_weights: str = "human"
    link_weight_base: float = 0.05
    min_coverage: float = 0.5
    still_s: float = 0.5
    still_margin: float | None = 0.05
    unknown_similarity: float | None = 0.15
    unknown_link_similarity: float | None = 0.3
    unknown_forearm_level: float | None = 0.3
    unknown_thigh_forward: float | None = 0.35
    unknown_window_s: float = 1.0
    unknown_walk_travel: float | None = 0.12
    unknown_travel_window_s: float = 2.0
    unknown_bow_trunk: float | None = 0.3
    unknown_hands_forward: float | None = 0.3
    unknown_hands_raised: float | None = 0.5
    unknown_hands_gap: float | None = 1.5
    unknown_seated_gap_s: float | None = 1.0
    two_hand_raised: float | None = -0.3
    min_segment_s: float = 0.5

    def __post_init__(self):
        object.__setattr__(self, "speeds", tuple(float(s) for s in self.speeds))
        scales = self.activity_scales
        scales = (scales,) if isinstance(scales, (int, float)) else scales
        object.__setattr__(self, "activity_scales", tuple(float(s) for s in scales))
        pos = ("rate_hz", "window_s", "period_window_s", "hop_s", "min_period_s", "max_period_s", "min_speed",
               "max_speed", "min_cycle_s", "unknown_window_s", "unknown_travel_window_s")  # fmt: skip
        for name in pos:
            v = getattr(self, name)
            if not (isinstance(v, (int, float)) and math.isfinite(v) and v > 0):
                raise ConfigError(f"SegmentationConfig.{name} must be a positive number, got {v!r}")
        if self.min_speed > self.max_speed:
            raise ConfigError("SegmentationConfig: min_speed must be <= max_speed")
        if any(not s > 0 for s in self.speeds):
            raise ConfigError("SegmentationConfig.speeds must be positive")
        if not self.activity_scales or any(not s > 0 for s in self.activity_scales):
            raise ConfigError("SegmentationConfig.activity_scales must be positive numbers")
        if self.period_window_frames < 2 * math.ceil(self.min_period_s * self.rate_hz) + 2:
            raise ConfigError("SegmentationConfig.period_window_s is too short for min_period_s")
        if self.link_weights not in ("human", "union", "none"):
            raise ConfigError("SegmentationConfig.link_weights must be 'human', 'union' or 'none'")
        if self.num_alpha < 1 or self.num_speeds < 1 or self.num_offsets < 1:
            raise ConfigError("SegmentationConfig grid sizes must be >= 1")
        for name in ("unknown_forearm_level", "unknown_thigh_forward"):
            v = getattr(self, name)
            if v is not None and not (isinstance(v, (int, float)) and 0.0 <= v <= 1.0):
                raise ConfigError(f"SegmentationConfig.{name} must be None or a number in "
                                  f"[0, 1] (the sine of an angle), got {v!r}")
        for name in ("unknown_bow_trunk", "unknown_hands_forward", "unknown_hands_raised",
                     "two_hand_raised"):
            v = getattr(self, name)
            if v is not None and not (isinstance(v, (int, float)) and -1.0 <= v <= 1.0):
                raise ConfigError(f"SegmentationConfig.{name} must be None or a number in "
                                  f"[-1, 1] (a component of a unit link posture), got {v!r}")
        for name in ("unknown_hands_gap", "unknown_seated_gap_s"):
            v = getattr(self, name)
            if v is not None and not (isinstance(v, (int, float)) and math.isfinite(v) and v >= 0):
                raise ConfigError(f"SegmentationConfig.{name} must be None or a number >= 0, "
                                  f"got {v!r}")
        v = self.unknown_walk_travel
        if v is not None and not (isinstance(v, (int, float)) and math.isfinite(v) and v >= 0):
            raise ConfigError("SegmentationConfig.unknown_walk_travel must be None or a number "
                              f">= 0 (a speed in m/s), got {v!r}")
        for name in ("unknown_similarity", "unknown_link_similarity"):
            v = getattr(self, name)
            if v is not None and not (isinstance(v, (int, float)) and -1.0 <= v <= 1.0):
                raise ConfigError(f"SegmentationConfig.{name} must be None or a number in "
                                  f"[-1, 1] (an Eq. 2 similarity), got {v!r}")

    @property
    def window_frames(self) -> int:
        return int(round(self.window_s * self.rate_hz))

    @property
    def period_window_frames(self) -> int:
        return int(round(self.period_window_s * self.rate_hz))

    @property
    def hop_frames(self) -> int:
        return max(1, int(round(self.hop_s * self.rate_hz)))

