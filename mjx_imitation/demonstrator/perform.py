"""The performance: a script played by a body in time, blended from one motion to the next,
seen by a KINECT-like sensor (camera frame, jitter, dropped frames), with its ground truth."""

from __future__ import annotations

import dataclasses
import math
from typing import Sequence

import numpy as np

from mjx_imitation.demonstrator.body import Body, _forward_kinematics, _gait_profile, _pelvis_speed_factor
from mjx_imitation.demonstrator.motions import ANGLES, MOTIONS, _D, _smootherstep
from mjx_imitation.demonstrator.script import Segment, SegmentSpan


# ----------------------------------------------------------------------------------------------
# Demonstration
# ----------------------------------------------------------------------------------------------


@dataclasses.dataclass(frozen=True)
class Demonstration:
    """A generated recording and its ground truth.

    Attributes:
      time: [T] seconds from 0 at ``rate_hz``.
      joints: [T, 16, 3] metres, JOINT_NAMES order; z-up world (``frame == "world"``) or KINECT
        camera coordinates (``frame == "camera"``, y up); jitter added; dropped frames are zeros.
      joints_true: [T, 16, 3] the same without jitter and dropouts.
      label: [T] str, the motion of the segment each frame belongs to (a transition frame
        belongs to the motion it enters), or ``transition_label`` on transition frames if that
        was given.
      period: [T] cycle period (s) of the labelled motion; NaN when it is not periodic.
      phase: [T] phase in [0, 1) of the labelled motion's cycle; NaN when it is not periodic.
        Walk: 0 = left heel strike (left thigh furthest forward); wave: 0 = the forearm upright-ish
        (elbow at its mean angle) and moving towards the head.
      transition: [T] bool, frames within a blend from the previous motion.
      valid: [T] bool, False on dropped (all-zero) frames.
      speed: [T] ground-truth walking speed, stride / period (m/s; 0 when not walking, blended
        in transitions). The pelvis itself speeds up and slows down around it within a cycle.
      pelvis: [T, 3] ground-truth hip midpoint (world, z up, m), before sway.
      heading_deg: [T] ground-truth facing direction (deg, counter-clockwise from world +y).
      segments: where each Segment of the script landed.
    """

    time: np.ndarray
    joints: np.ndarray
    joints_true: np.ndarray
    label: np.ndarray
    period: np.ndarray
    phase: np.ndarray
    transition: np.ndarray
    valid: np.ndarray
    speed: np.ndarray
    pelvis: np.ndarray
    heading_deg: np.ndarray
    segments: tuple[SegmentSpan, ...]
    rate_hz: float
    seed: int
    noise_m: float
    body: Body
    frame: str
    stride_length_m: float
    camera_rotation: np.ndarray
    camera_position: np.ndarray

    @property
    def up(self) -> str | tuple[float, float, float]:
        """The vertical of ``joints``: "z" (world), "y" (level camera) or the world's up as a
        3-vector in camera coordinates (tilted camera), as the mocap readers' ``up_axis`` takes."""
        if self.frame == "world":
            return "z"
        v = self.camera_rotation[:, 2]
        if np.allclose(v, [0.0, 1.0, 0.0], atol=1e-12):
            return "y"
        return (float(v[0]), float(v[1]), float(v[2]))

    @property
    def height_m(self) -> float:
        return self.body.height_m

    def __len__(self) -> int:
        return len(self.time)


def camera_to_world(joints_cam, rotation, position) -> np.ndarray:
    """KINECT camera coordinates [..., 3] -> world (z up) with the camera's pose.

    ``rotation`` has the camera's x, y, z axes (in world coordinates) as rows, ``position`` is the
    camera centre in the world, so p_cam = rotation @ (p_world - position).
    """
    return np.einsum("...i,ij->...j", np.asarray(joints_cam), rotation) + position


def _camera_pose(distance_m: float, height_m: float, tilt_deg: float):
    t = tilt_deg * _D
    forward = np.array([0.0, -math.cos(t), -math.sin(t)])  # optical axis, towards the subject
    up = np.array([0.0, -math.sin(t), math.cos(t)])
    left = np.cross(up, forward)  # the sensor's left, x = y cross z
    return np.stack([left, up, forward]), np.array([0.0, distance_m, height_m])


def _sway_signal(rng: np.random.Generator, time: np.ndarray, rms_deg: float) -> np.ndarray:
    """A smooth random angle (rad): three sinusoids between 0.1 and 0.6 Hz with the given rms."""
    freqs = rng.uniform(0.1, 0.6, size=3)
    phases = rng.uniform(0.0, 2.0 * np.pi, size=3)
    amps = rng.uniform(0.5, 1.0, size=3)
    amps *= rms_deg * _D / math.sqrt(0.5 * np.sum(amps**2))
    return np.sum(amps * np.sin(2.0 * np.pi * freqs * time[:, None] + phases), axis=1)


@dataclasses.dataclass(frozen=True)
class Options:
    """How :func:`demonstrate` performs and records a script (every keyword it takes but ``seed``).

    Performer:
      height_m: body height (m); the segment lengths follow :class:`Body`.
      body: proportions; None: ``Body(height_m)``.
      heading_deg: facing/walking direction (deg, counter-clockwise from world +y) for segments
        that do not set their own.
      start_xy: pelvis position on the floor at t = 0 (world, m).
      transition_s: length of the blend between consecutive motions (s).
      sway_deg: rms of the quiet-standing sway angle, forward and sideways (deg); 0: none.
    Sensor:
      rate_hz: frame rate (KINECT v1: 30 Hz).
      noise_m: std of the Gaussian jitter added to every coordinate of every joint (m); 0: none.
      dropout_prob: probability that a frame starts a dropout (all-zero rows, as when KINECT
        loses the skeleton); 0: none.
      dropout_burst: dropouts last 1..dropout_burst frames (uniform).
      frame: "world" (z up) or "camera" (KINECT camera coordinates, y up).
      camera_distance_m, camera_height_m, camera_tilt_deg: the camera's pose (see module doc).
    Ground truth:
      transition_label: None labels transition frames with the motion they enter; a string
        (e.g. "transition") labels them with that string instead (period and phase stay those of
        the entered motion).
    """

    rate_hz: float = 30.0
    noise_m: float = 0.01
    height_m: float = 1.70
    heading_deg: float = 0.0
    transition_s: float = 0.5
    transition_label: str | None = None
    sway_deg: float = 0.5
    dropout_prob: float = 0.0
    dropout_burst: int = 1
    frame: str = "world"
    camera_distance_m: float = 3.5
    camera_height_m: float = 0.8
    camera_tilt_deg: float = 0.0
    start_xy: tuple[float, float] = (0.0, 0.0)
    body: Body | None = None

    def __post_init__(self):
        if not self.rate_hz > 0:
            raise ValueError(f"rate_hz must be > 0, got {self.rate_hz}")
        if self.noise_m < 0 or self.sway_deg < 0 or self.transition_s < 0:
            raise ValueError("noise_m, sway_deg and transition_s must be >= 0")
        if not 0.0 <= self.dropout_prob < 1.0 or self.dropout_burst < 1:
            raise ValueError("need 0 <= dropout_prob < 1 and dropout_burst >= 1")
        if self.frame not in ("world", "camera"):
            raise ValueError(f"frame must be 'world' or 'camera', got {self.frame!r}")

    @property
    def performer(self) -> Body:
        """The body that performs: ``body``, else ``Body(height_m)``."""
        return self.body or Body(height_m=self.height_m)


def demonstrate(
    script: Sequence[Segment], *, seed: int = 0, options: Options | None = None, **overrides
) -> Demonstration:
    """Generate a recording of ``script`` with its per-frame ground truth.

    Args:
      script: the motions in order; each one blends in over its first ``transition_s``.
      seed: seeds np.random.default_rng; the same seed gives the same output.
      options: how the script is performed and recorded (:class:`Options`; default ``Options()``).
      **overrides: :class:`Options` fields that replace those of ``options``, e.g.
        ``demonstrate(script, seed=3, noise_m=0.0, frame="camera")``.
    Returns:
      a :class:`Demonstration`.
    """
    script = list(script)
    if not script:
        raise ValueError("script is empty")
    if not all(isinstance(s, Segment) for s in script):
        raise TypeError("script must be a sequence of Segment")
    opts = Options(**overrides) if options is None else dataclasses.replace(options, **overrides)
    body = opts.performer
    stride, gait = _gait_profile(body)

    sway_rng, noise_rng, drop_rng = np.random.default_rng(seed).spawn(3)
    clock = _Timeline.of(script, opts.rate_hz, opts.transition_s)
    phases, periods = _cycle_phases(script, clock)
    heading = _heading(script, clock.weights, opts.heading_deg)
    motion = _perform(script, clock, phases, periods, stride, gait)

    pelvis_xy = _pelvis_path(motion.pelvis_speed, heading, opts.start_xy, opts.rate_hz)
    sway = _sway(sway_rng, clock.time, opts.sway_deg, motion.sway_weight)
    world, pelvis_gt = _forward_kinematics(
        motion.pose, body, pelvis_xy, heading, sway if opts.sway_deg > 0 else None
    )
    cam_r, cam_p = _camera_pose(opts.camera_distance_m, opts.camera_height_m, opts.camera_tilt_deg)
    true = world if opts.frame == "world" else np.einsum("ij,ntj->nti", cam_r, world - cam_p)
    joints, valid = _sense(true, noise_rng, drop_rng, opts)
    label, period, phase, transition = _ground_truth(
        script, clock, phases, periods, opts.transition_label
    )

    return Demonstration(
        time=clock.time, joints=joints, joints_true=true, label=label, period=period, phase=phase,
        transition=transition, valid=valid, speed=motion.speed, pelvis=pelvis_gt,
        heading_deg=heading / _D, segments=clock.spans(script), rate_hz=float(opts.rate_hz),
        seed=int(seed), noise_m=float(opts.noise_m), body=body, frame=opts.frame,
        stride_length_m=stride, camera_rotation=cam_r, camera_position=cam_p,
    )  # fmt: skip


@dataclasses.dataclass(frozen=True)
class _Timeline:
    """Where the K segments of a script fall on the N frames, and how they blend.

    Attributes:
      time: [N] frame times (s), ``arange(N) / rate_hz``.
      rate_hz: the frame rate (Hz).
      starts: [K + 1] segment start times (s); the last entry is the script's total duration.
      first, end: [K] int, the frames [first, end) that belong to each segment.
      blends: [K] length (s) of each segment's blend-in (0 for the first segment).
      weights: [K, N] each segment's blend weight at each frame (each column sums to 1).
    """

    time: np.ndarray
    rate_hz: float
    starts: np.ndarray
    first: np.ndarray
    end: np.ndarray
    blends: list[float]
    weights: np.ndarray

    @classmethod
    def of(cls, script: Sequence[Segment], rate_hz: float, transition_s: float) -> "_Timeline":
        """The frames of ``script`` at ``rate_hz`` (Hz), each segment blending in over its first
        ``transition_s`` (s; the whole segment if shorter) with a smootherstep."""
        starts = np.concatenate([[0.0], np.cumsum([s.duration for s in script])])
        total = float(starts[-1])
        n = int(round(total * rate_hz))
        if n < 2:
            raise ValueError(f"script of {total} s at {rate_hz} Hz gives fewer than two frames")
        time = np.arange(n) / rate_hz
        first = np.searchsorted(time, starts[:-1] - 1e-9)
        end = np.append(first[1:], n)
        # Blend weights: segment k rises over its first blend_k seconds and hands over to k + 1.
        blends = [0.0] + [min(transition_s, s.duration) for s in script[1:]]
        rise = np.ones((len(script) + 1, n))
        rise[-1] = 0.0
        for k in range(1, len(script)):
            rise[k] = (
                _smootherstep((time - starts[k]) / blends[k]) if blends[k] > 0
                else (time >= starts[k]).astype(float)
            )  # fmt: skip
        return cls(time, rate_hz, starts, first, end, blends, rise[:-1] - rise[1:])

    def spans(self, script: Sequence[Segment]) -> tuple[SegmentSpan, ...]:
        """Where each segment landed (seconds and frames)."""
        s0, f0, f1 = self.starts, self.first, self.end
        return tuple(
            SegmentSpan(s.motion, float(s0[k]), float(s0[k + 1]), int(f0[k]), int(f1[k]), s)
            for k, s in enumerate(script)
        )


def _cycle_phases(script: Sequence[Segment], clock: _Timeline) -> tuple[list, list]:
    """Each periodic segment's cycle phase and period at every frame.

    The phase is the integral of 1/period from the segment's start (cycles, unwrapped; negative
    before the start, extrapolated at the first period), continued from the previous segment when
    that one is the same motion; it is integrated on a grid 8x finer than the frames for accuracy.

    Returns:
      (phases, periods): K-lists, each entry [N] (phase in cycles; period in s) for a periodic
      segment and None for the others.
    """
    time, starts, rate_hz = clock.time, clock.starts, clock.rate_hz
    n = len(time)
    sub = 8
    fine = np.arange((n - 1) * sub + 1) / (rate_hz * sub) if n > 1 else np.zeros(1)
    phases, periods = [], []
    prev_fine = None  # the previous segment's phase on the fine grid, if periodic
    for k, seg in enumerate(script):
        if not seg.periodic:
            phases.append(None)
            periods.append(None)
            prev_fine = None
            continue
        tau_f = np.maximum(fine - starts[k], 0.0)
        freq = 1.0 / seg.period_at(tau_f)
        cum = np.concatenate([[0.0], np.cumsum(0.5 * (freq[1:] + freq[:-1]) * np.diff(fine))])
        ph = cum - np.interp(starts[k], fine, cum)
        ph = ph + np.minimum(fine - starts[k], 0.0) * freq[0]  # before the start: extrapolate
        if k > 0 and script[k - 1].motion == seg.motion and prev_fine is not None:
            ph = ph + np.interp(starts[k], fine, prev_fine)
        prev_fine = ph
        phases.append(ph[::sub])
        periods.append(seg.period_at(np.maximum(time - starts[k], 0.0)))
    return phases, periods


def _heading(script: Sequence[Segment], weights: np.ndarray, heading_deg: float) -> np.ndarray:
    """[N] facing direction (rad): the segments' headings (``heading_deg`` where a segment sets
    none) blended by ``weights`` [K, N], each unwrapped from the previous so blends turn the
    short way."""
    head = []
    for seg in script:
        h = heading_deg if seg.heading_deg is None else float(seg.heading_deg)
        if head:
            h = head[-1] + ((h - head[-1] + 180.0) % 360.0) - 180.0
        head.append(h)
    return np.einsum("kn,k->n", weights, np.asarray(head)) * _D


@dataclasses.dataclass(frozen=True)
class _Performance:
    """The blended motion of a script, frame by frame (N frames).

    Attributes:
      pose: every angle of :data:`ANGLES` (rad), [N] each.
      speed: [N] mean walking speed (m/s; ground truth), stride / period blended.
      pelvis_speed: [N] instantaneous pelvis speed (m/s), with the within-cycle fluctuation.
      sway_weight: [N] how much of the quiet-standing sway the blended motion carries (0..1).
    """

    pose: dict[str, np.ndarray]
    speed: np.ndarray
    pelvis_speed: np.ndarray
    sway_weight: np.ndarray


def _segment_pose(seg: Segment, tau: np.ndarray, phase, blend_s: float) -> dict[str, np.ndarray]:
    """A segment's own angles (rad, [M] each) at the M frames where it is active.

    ``tau``: [M] segment times (s); ``phase``: [M] cycle phase of a periodic segment (None
    otherwise); ``blend_s``: the segment's blend-in (a bow starts after it).
    """
    return MOTIONS[seg.motion].pose(seg, tau, phase, blend_s)


def _perform(script: Sequence[Segment], clock: _Timeline, phases: list, periods: list,
             stride: float, gait: np.ndarray) -> _Performance:
    """Blend the angles, walking speeds and sway weights of every segment by ``clock.weights``.

    ``phases`` / ``periods``: from :func:`_cycle_phases`; ``stride`` (m) and ``gait`` (the
    pelvis speed profile over a cycle, mean 1): from :func:`_gait_profile` of the body.
    """
    time, n = clock.time, len(clock.time)
    pose = {name: np.zeros(n) for name in ANGLES}
    speed = np.zeros(n)
    pelvis_speed = np.zeros(n)
    sway_w = np.zeros(n)
    for k, seg in enumerate(script):
        w = clock.weights[k]
        active = w > 0
        if not np.any(active):
            continue
        ph = phases[k][active] if seg.periodic else None
        p = _segment_pose(seg, time[active] - clock.starts[k], ph, clock.blends[k])
        if MOTIONS[seg.motion].travels:
            mean_speed = stride / periods[k][active]
            speed[active] += w[active] * mean_speed
            pelvis_speed[active] += w[active] * mean_speed * _pelvis_speed_factor(gait, ph)
        for name in ANGLES:
            pose[name][active] += w[active] * p[name]
        sway_w[active] += w[active] * MOTIONS[seg.motion].sway_weight
    return _Performance(pose, speed, pelvis_speed, sway_w)


def _pelvis_path(pelvis_speed: np.ndarray, heading: np.ndarray, start_xy,
                 rate_hz: float) -> np.ndarray:
    """[N, 2] pelvis position on the floor plan (world, m): the speed [N] (m/s) integrated along
    the heading [N] (rad) from ``start_xy`` (trapezoid rule at ``rate_hz``)."""
    n = len(heading)
    direction = np.column_stack([-np.sin(heading), np.cos(heading)])
    vel = pelvis_speed[:, None] * direction
    return np.asarray(start_xy, dtype=float) + np.concatenate(
        [np.zeros((1, 2)), np.cumsum(0.5 * (vel[1:] + vel[:-1]) / rate_hz, axis=0)]
    )[:n]


def _sway(rng: np.random.Generator, time: np.ndarray, sway_deg: float,
          weight: np.ndarray) -> np.ndarray:
    """[N, 2] sway angles (rad), forward (rms ``sway_deg``) and sideways (0.6 of it), scaled by
    the motion's sway weight [N]. Draws from ``rng`` even when ``sway_deg`` is 0."""
    return np.column_stack(
        [_sway_signal(rng, time, sway_deg), _sway_signal(rng, time, 0.6 * sway_deg)]
    ) * weight[:, None]


def _sense(true: np.ndarray, noise_rng: np.random.Generator, drop_rng: np.random.Generator,
           opts: Options) -> tuple[np.ndarray, np.ndarray]:
    """What the sensor reports of the true joints [N, 16, 3] (m): Gaussian jitter of std
    ``opts.noise_m`` and all-zero dropped frames. Returns (joints [N, 16, 3], valid [N] bool)."""
    n = len(true)
    joints = true.copy()
    if opts.noise_m > 0:
        joints += noise_rng.normal(0.0, opts.noise_m, size=joints.shape)
    valid = np.ones(n, dtype=bool)
    if opts.dropout_prob > 0:
        starts_drop = np.flatnonzero(drop_rng.random(n) < opts.dropout_prob)
        lengths = drop_rng.integers(1, opts.dropout_burst + 1, size=len(starts_drop))
        for i0, m in zip(starts_drop, lengths):
            valid[i0 : i0 + m] = False
        joints[~valid] = 0.0
    return joints, valid


def _ground_truth(script: Sequence[Segment], clock: _Timeline, phases: list, periods: list,
                  transition_label: str | None):
    """Per-frame ground truth from the segment each frame belongs to.

    Returns (label [N] str, period [N] s (NaN: not periodic), phase [N] in [0, 1) (NaN: not
    periodic), transition [N] bool: within the blend from the previous segment).
    """
    time, n = clock.time, len(clock.time)
    seg_of = np.repeat(np.arange(len(script)), clock.end - clock.first)
    label = np.array([script[k].motion for k in seg_of], dtype=str)
    tau_of = time - clock.starts[seg_of]
    transition = (seg_of > 0) & (tau_of < np.asarray(clock.blends)[seg_of] - 1e-9)
    if transition_label is not None:
        label = label.astype(object)
        label[transition] = transition_label
        label = label.astype(str)
    period = np.full(n, np.nan)
    phase = np.full(n, np.nan)
    for k, seg in enumerate(script):
        mask = seg_of == k
        if seg.periodic:
            period[mask] = periods[k][mask]
            phase[mask] = np.mod(phases[k][mask], 1.0)
    phase = np.where(phase >= 1.0, 0.0, phase)
    return label, period, phase, transition
