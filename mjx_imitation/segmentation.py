"""Motion recognition and segmentation against the robot's repertoire (paper Sec. 3, Fig. 2).

Data flow::

  Recording --resample (config.rate_hz) + hip frame--> human link postures phi_h[T, 11, 3]
    --sliding windows (window_s, hop_s)--> per window: the human period tau_m (Eq. 3, robust
      peak rule of :func:`mjx_imitation.similarity.period`, on a longer window period_window_s
      with the same centre), and for every module of the
      repertoire the best alignment and its similarity S:
        * periodic modules (walk, waves): the phase search of Eq. 4 (time warp of one robot
          cycle P onto a human period), tried at the human period tau_m AND at a small fixed
          set of speeds (human period = P / speed), the best kept: so a periodic module is
          still compared fairly when tau_m is missing (a window that is not periodic) or off;
        * non-periodic modules (stand, bow): :func:`mjx_imitation.similarity.aligned_similarity`
          (Eq. 2, best over speed and time offset: a bow is time-aligned, not compared at one
          fixed speed);
      (S here weighs links by the human's link activity in the window, config.link_weights);
      then the window's score of module m is
          score_m = S_m - activity_weight * D_m,
          D_m = min_c 1/N sum_i | relu(sigma_h,i - floor) - c relu(sigma_r,i - floor) |,
          c in config.activity_scales (people move their links more than the small robot),
      with sigma_i the RMS deviation of link i's posture from its mean (dimensionless), over the
      human window (sigma_h) and over the module's cycle / whole motion (sigma_r). Eq. 2 alone
      says which POSTURES match; D says whether the same LINKS move by about as much (standing,
      waving and walking differ mostly in which links move, and a bow starts and ends in the
      standing posture, so S alone cannot tell "standing" from "the held ends of a bow").
    --per frame--> each module's score and S are the Hann-weighted mean over the windows that
      hold the frame (a bow's score only over windows aligning the frame to its moving part,
      config.min_coverage; periodic modules barred from locally still frames, config.still_s, unless
      the pose alone picks them, config.still_margin);
      label = argmax score; period = the Hann-weighted mean of the tau_m found
      by those windows; phase from the nearest window (advanced to the frame).
    Every alignment grid cell is pre-computed once per call as a bank of robot postures
    (sim.sample_cycle for Eq. 4's warp, the aligned_similarity grid for non-periodic modules),
    so scoring all windows against all cells is one matrix product (tests check it equals
    sim.phase / sim.aligned_similarity cell by cell).
  then (numpy, :func:`segment_recording`): runs shorter than ``min_segment_s`` are merged into a
  neighbour; frames are mapped back to the source file's frames and clock; segments.

A motion may have several modules, its styles (a via-point file's ``motion`` key: the waves
are also performed as an arm sweep in front of the body): modules are scored separately, a frame
is labelled with the motion of the best module, and a segment is a run of one motion.

Rules and defaults are in :class:`SegmentationConfig` (documented field by field). No threshold
there is fitted to a particular recording; they are physical scales (seconds, a noise floor of
link postures) chosen once.

The core is :func:`segment_arrays`, a pure function jitted with the config static and the
repertoire a pytree: it can be called under a user's own ``jax.jit`` / ``jax.vmap`` (for example
over recordings padded to one length). :func:`segment_recording` pads each recording to a length
bucket (:func:`bucket_length`) so that many files compile a handful of times, not once each.
"""

from __future__ import annotations

import dataclasses
import functools
import math
from typing import Any, NamedTuple, Sequence

import jax
import jax.numpy as jnp
import numpy as np

from mjx_imitation import similarity as sim
from mjx_imitation import skeleton
from mjx_imitation.errors import ConfigError, RecordingTooShortError

__all__ = [
    "SegmentationConfig",
    "Repertoire",
    "SegmentArrays",
    "SegmentationResult",
    "Segment",
    "build_repertoire",
    "human_link_postures",
    "segment_arrays",
    "segment_recording",
    "bucket_length",
    "pad_to",
]


# ----------------------------------------------------------------------------------------------
# Config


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
        not vote (0.3). Recordings shorter than ``min_recording_s`` are refused as too short.
      min_recording_s: 1.0 s, one cycle of the repertoire's slowest loop (walk, P = 1 s).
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

    Labels:
      min_segment_s: runs of one label shorter than this are merged into the neighbouring run
        whose mean score for that stretch is higher (0.5 s); applied by
        :func:`segment_recording`, not by :func:`segment_arrays`.
    """

    rate_hz: float = 30.0
    window_s: float = 2.0
    period_window_s: float = 3.0
    hop_s: float = 0.3
    max_gap_s: float = 0.35
    min_window_valid: float = 0.3
    min_recording_s: float = 1.0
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
    min_segment_s: float = 0.5

    def __post_init__(self):
        object.__setattr__(self, "speeds", tuple(float(s) for s in self.speeds))
        scales = self.activity_scales
        scales = (scales,) if isinstance(scales, (int, float)) else scales
        object.__setattr__(self, "activity_scales", tuple(float(s) for s in scales))
        pos = ("rate_hz", "window_s", "period_window_s", "hop_s", "min_period_s", "max_period_s", "min_speed",
               "max_speed", "min_recording_s")  # fmt: skip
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

    @property
    def window_frames(self) -> int:
        return int(round(self.window_s * self.rate_hz))

    @property
    def period_window_frames(self) -> int:
        return int(round(self.period_window_s * self.rate_hz))

    @property
    def hop_frames(self) -> int:
        return max(1, int(round(self.hop_s * self.rate_hz)))


# ----------------------------------------------------------------------------------------------
# Repertoire


@dataclasses.dataclass(frozen=True, eq=False)
class Repertoire:
    """The robot's motion modules, stacked and padded (a pytree: vmap/jit friendly).

    Periodic and non-periodic modules are kept in two stacks (they are compared differently);
    ``names`` gives the order of the modules in every per-module output, and ``cyc_index`` /
    ``mot_index`` map the entries of each stack to positions in ``names``.

    Array fields (leaves):
      cyc_phi: [Mp, Lp, 11, 3] one robot cycle of each periodic module, frame k at robot time
        k P / cyc_len (padding beyond cyc_len); cyc_len: [Mp] int; cyc_period_s: [Mp] P (s);
        cyc_sigma: [Mp, 11] per-link RMS deviation over the cycle.
      mot_phi: [Ma, La, 11, 3] each non-periodic module's whole motion at ``robot_rate_hz``;
        mot_len: [Ma] int; mot_duration_s: [Ma] (s); mot_sigma: [Ma, 11].
    Static fields (pytree metadata): names (all modules, in output order), periodic (bool per
    name), cyc_index / mot_index (position in ``names`` of each stack entry), robot_rate_hz,
    motions (the motion each module performs, the label it gives: its via-point file's
    ``motion`` key, else its name; several modules may be styles of one motion, e.g.
    wave_right and wave_right_sweep both perform wave_right; empty: the names).
    """

    cyc_phi: Any
    cyc_len: Any
    cyc_period_s: Any
    cyc_sigma: Any
    mot_phi: Any
    mot_len: Any
    mot_duration_s: Any
    mot_sigma: Any
    names: tuple[str, ...] = ()
    periodic: tuple[bool, ...] = ()
    cyc_index: tuple[int, ...] = ()
    mot_index: tuple[int, ...] = ()
    robot_rate_hz: float = 50.0
    motions: tuple[str, ...] = ()

    @property
    def num_modules(self) -> int:
        return len(self.names)

    @property
    def module_motions(self) -> tuple[str, ...]:
        """The motion (label) of every module, in ``names`` order."""
        return tuple(self.motions) if self.motions else tuple(self.names)

    @property
    def motion_names(self) -> tuple[str, ...]:
        """The distinct motions (labels), in the order of their first module."""
        return tuple(dict.fromkeys(self.module_motions))

    def period_of(self, name: str) -> float | None:
        """P (s) of a periodic module, None for a non-periodic one."""
        i = self.names.index(name)
        if not self.periodic[i]:
            return None
        return float(np.asarray(self.cyc_period_s)[self.cyc_index.index(i)])


jax.tree_util.register_dataclass(
    Repertoire,
    data_fields=["cyc_phi", "cyc_len", "cyc_period_s", "cyc_sigma", "mot_phi", "mot_len",
                 "mot_duration_s", "mot_sigma"],
    meta_fields=["names", "periodic", "cyc_index", "mot_index", "robot_rate_hz", "motions"],
)  # fmt: skip


def _link_sigma(phi: np.ndarray) -> np.ndarray:
    """[11] RMS deviation of each link's posture from its mean posture."""
    c = phi.mean(axis=0)
    return np.sqrt(np.mean(np.sum((phi - c) ** 2, axis=-1), axis=0))


def _pad_stack(seqs: list[np.ndarray]) -> tuple[np.ndarray, np.ndarray]:
    n = max([len(s) for s in seqs], default=1)
    out = np.zeros((max(len(seqs), 1), n, skeleton.NUM_LINKS, 3), np.float32)
    out[..., 2] = 1.0  # padding holds unit vectors (never read: lengths mask it)
    for k, s in enumerate(seqs):
        out[k, : len(s)] = s
    return out, np.asarray([len(s) for s in seqs] or [1], np.int32)


@functools.lru_cache(maxsize=4)
def _build_cached(names: tuple[str, ...], cycles: int) -> Repertoire:
    from mjx_imitation import playback, robot, rollout

    physics = robot.PhysicsConfig()
    model = robot.load_model(physics)
    dt = physics.control_dt
    cyc, cyc_p, cyc_idx, mot, mot_d, mot_idx, periodic = [], [], [], [], [], [], []
    motions = []
    for i, name in enumerate(names):
        viaset = playback.load_motion(name, model)
        motions.append(viaset.motion_label)
        if viaset.loop:
            period = float(viaset.duration())
            frames = int(round(period / dt))
            spec = rollout.RolloutSpec.from_seconds(cycles * period, physics)
            lp = np.asarray(rollout.play_mujoco(model, viaset, spec)["link_postures"])
            # control step k holds the state at time (k + 1) dt: the last whole cycle, frame 0
            # at robot time (cycles - 1) P == 0 (mod P).
            start = (cycles - 1) * frames - 1
            cycle = lp[start : start + frames]
            cyc.append(cycle)
            cyc_p.append(frames * dt)
            cyc_idx.append(i)
            periodic.append(True)
        else:
            duration = float(viaset.times[-1])
            spec = rollout.RolloutSpec.from_seconds(duration, physics)
            lp = np.asarray(rollout.play_mujoco(model, viaset, spec)["link_postures"])
            mot.append(lp)
            mot_d.append(len(lp) * dt)
            mot_idx.append(i)
            periodic.append(False)
    cyc_phi, cyc_len = _pad_stack(cyc)
    mot_phi, mot_len = _pad_stack(mot)
    cyc_sigma = np.stack([_link_sigma(c) for c in cyc]) if cyc else np.zeros((1, 11))
    mot_sigma = np.stack([_link_sigma(m) for m in mot]) if mot else np.zeros((1, 11))
    return Repertoire(
        cyc_phi=jnp.asarray(cyc_phi),
        cyc_len=jnp.asarray(cyc_len),
        cyc_period_s=jnp.asarray(np.asarray(cyc_p or [1.0], np.float32)),
        cyc_sigma=jnp.asarray(cyc_sigma, jnp.float32),
        mot_phi=jnp.asarray(mot_phi),
        mot_len=jnp.asarray(mot_len),
        mot_duration_s=jnp.asarray(np.asarray(mot_d or [1.0], np.float32)),
        mot_sigma=jnp.asarray(mot_sigma, jnp.float32),
        names=tuple(names),
        periodic=tuple(periodic),
        cyc_index=tuple(cyc_idx),
        mot_index=tuple(mot_idx),
        robot_rate_hz=1.0 / dt,
        motions=tuple(motions),
    )


def build_repertoire(names: Sequence[str] | None = None, *, cycles: int = 3) -> Repertoire:
    """The repertoire modules, recorded by playing each via-point file on the simulated robot.

    Every via-point file in ``assets/motions`` is a module (``playback.repertoire_names()``), or
    only ``names``. Each motion is played with MuJoCo C (``rollout.play_mujoco``, 50 Hz control
    steps) from its first via-point's stance; a loop motion plays ``cycles`` cycles and its LAST
    cycle (steady state) is the module, with its period P; a non-periodic motion plays once to its
    last via-point and the whole of it is the module. Cached per (names, cycles): build once.
    """
    from mjx_imitation import playback

    names = tuple(playback.repertoire_names() if names is None else names)
    if not names:
        raise ConfigError("the repertoire is empty: no via-point files")
    if cycles < 2:
        raise ConfigError("cycles must be >= 2 (the first cycle starts from rest)")
    return _build_cached(names, int(cycles))


# ----------------------------------------------------------------------------------------------
# The jitted core


class SegmentArrays(NamedTuple):
    """Per-frame output of :func:`segment_arrays` (T frames, M modules in ``repertoire.names``).

    label: [T] int32 index into ``names`` (argmax of score; -1 on frames without a vote).
    similarity: [T] Eq. 2 S of the labelled module (NaN without a vote).
    score: [T, M] S - activity_weight * D of every module (NaN without a vote, or where the
      module may not label the frame: min_coverage, still_s).
    s: [T, M] Eq. 2 similarity of every module at its best alignment.
    period: [T] human period (s) for frames labelled with a periodic module: tau_m (the
      Hann-weighted mean over the windows holding the frame that found a period), else the human
      period of the best candidate of the nearest window; NaN for non-periodic labels.
    phase: [T] phase in [0, 1) of the labelled periodic module's cycle at that frame; NaN else.
    tau: [T] that tau_m whatever the label (NaN: no window holding the frame is periodic).
    valid: [T] bool, the frame got a vote.
    """

    label: jax.Array
    similarity: jax.Array
    score: jax.Array
    s: jax.Array
    period: jax.Array
    phase: jax.Array
    tau: jax.Array
    valid: jax.Array


def _smooth_postures(phi, m, sigma_frames: float):
    if sigma_frames < 0.25:
        return phi
    half = int(math.ceil(3 * sigma_frames))
    k = np.exp(-0.5 * (np.arange(-half, half + 1) / sigma_frames) ** 2)
    k = jnp.asarray(k / k.sum(), phi.dtype)
    x = (phi * m[:, None, None]).reshape(phi.shape[0], -1)
    conv = jax.vmap(lambda col: jnp.convolve(col, k, mode="same"), in_axes=1, out_axes=1)
    out = conv(x).reshape(phi.shape)
    out = out / jnp.maximum(jnp.linalg.norm(out, axis=-1, keepdims=True), 1e-9)
    return jnp.where(m[:, None, None] > 0, out, phi)


def _window_sigma(phi, m):
    """[N] RMS deviation of each link from its masked mean posture."""
    cnt = jnp.maximum(jnp.sum(m), 1.0)
    c = jnp.sum(phi * m[:, None, None], axis=0) / cnt
    d2 = jnp.sum((phi - c) ** 2, axis=-1)
    return jnp.sqrt(jnp.sum(d2 * m[:, None], axis=0) / cnt)


def _local_max_sigma(phi, m, width: int):
    """[T] max over links of the RMS deviation of the link posture from its local mean, over a
    centred box of ``width`` frames (masked; cumulative sums, O(T))."""
    mm = m[:, None, None]
    def box(x):  # centred moving sum over the time axis
        c = jnp.concatenate([jnp.zeros((1,) + x.shape[1:], x.dtype), jnp.cumsum(x, axis=0)])
        t = jnp.arange(x.shape[0])
        lo = jnp.clip(t - width // 2, 0, x.shape[0])
        hi = jnp.clip(t - width // 2 + width, 0, x.shape[0])
        return c[hi] - c[lo]
    n = jnp.maximum(box(m[:, None])[:, 0], 1.0)
    mean = box(phi * mm) / n[:, None, None]
    sq = box(jnp.sum(phi * phi, axis=-1)[..., None] * mm)[..., 0] / n[:, None]
    var = jnp.maximum(sq - jnp.sum(mean * mean, axis=-1), 0.0)  # [T, N]
    return jnp.where(n > 2, jnp.sqrt(jnp.max(var, axis=-1)), jnp.inf)


def _activity_mismatch(sig_h, sig_r, floor, scales=(1.0,)):
    """D: mean over links of |a_h - c a_r|, a = relu(sigma - floor), at the best c of ``scales``
    (people move their links more than the small robot does: the pattern of which links move
    counts, up to a common scale)."""
    a = jnp.maximum(sig_h - floor, 0.0)
    b = jnp.maximum(sig_r - floor, 0.0)
    d = [jnp.mean(jnp.abs(a - c * b), axis=-1) for c in scales]
    return functools.reduce(jnp.minimum, d)


def _period_speeds(config: SegmentationConfig) -> np.ndarray:
    """The speed grid (robot s per human s) at which periodic modules are pre-warped."""
    n = config.num_periods
    if n == 1:
        return np.array([math.sqrt(config.min_speed * config.max_speed)])
    return np.geomspace(config.min_speed, config.max_speed, n)


def _nearest_speed_index(speed, config: SegmentationConfig):
    """Index of the grid speed nearest to ``speed`` (in log), clipped to the grid."""
    n = config.num_periods
    if n == 1:
        return jnp.zeros(jnp.shape(speed), jnp.int32)
    step = math.log(config.max_speed / config.min_speed) / (n - 1)
    k = jnp.round(jnp.log(speed / config.min_speed) / step)
    return jnp.clip(jnp.nan_to_num(k, nan=0.0), 0, n - 1).astype(jnp.int32)


def _banks(rep: Repertoire, config: SegmentationConfig, num_frames: int):
    """Robot postures aligned onto a window of ``num_frames`` human frames, for every cell of the
    alignment grids, so that scoring a window against all of them is one matrix product.

    periodic: [Mp, G, A, W, N, 3], Eq. 4's warp r_phi(t P / h + alpha) (sim.sample_cycle) for the
      human periods h = P / speed on the speed grid (G = num_periods) and alpha = a P / A.
    aperiodic: [Ma, S, O, W, N, 3], the aligned_similarity grid (robot time = centre_o + speed_s
      (t - t_mid), ends held), with the offsets placed at the window's middle frame t_mid.
    """
    fs = config.rate_hz
    t_h = jnp.arange(num_frames, dtype=jnp.float32) / fs
    out_p = out_a = None
    if rep.cyc_index:
        n = len(rep.cyc_index)
        speeds = jnp.asarray(_period_speeds(config), jnp.float32)
        fr = jnp.arange(config.num_alpha, dtype=jnp.float32) / config.num_alpha

        def one(cycle, length, big_p):
            times = (speeds[:, None, None] * t_h[None, None, :]
                     + (fr * big_p)[None, :, None])  # [G, A, W] robot seconds
            return sim.sample_cycle.jitted(cycle, times, big_p, length)

        out_p = jax.vmap(one)(rep.cyc_phi[:n], rep.cyc_len[:n], rep.cyc_period_s[:n])
    if rep.mot_index:
        n = len(rep.mot_index)
        sp, offs = _aperiodic_grid(config)
        sp = jnp.asarray(sp, jnp.float32)
        t_mid = 0.5 * (num_frames - 1) / fs
        fs_r = rep.robot_rate_hz

        def one_a(motion, length):
            centres = jnp.asarray(offs, jnp.float32) * (length - 1).astype(jnp.float32) / fs_r
            times = centres[None, :, None] + sp[:, None, None] * (t_h - t_mid)[None, None, :]
            return sim._sample_clamped(motion, times * fs_r, length)

        out_a = jax.vmap(one_a)(rep.mot_phi[:n], rep.mot_len[:n])
    return out_p, out_a


def _aperiodic_grid(config: SegmentationConfig):
    """The (speeds, offsets) grid of the non-periodic alignment (as aligned_similarity)."""
    if config.num_speeds == 1:
        sp = np.array([math.sqrt(config.min_speed * config.max_speed)])
    else:
        sp = np.geomspace(config.min_speed, config.max_speed, config.num_speeds)
    offs = np.array([0.5]) if config.num_offsets == 1 else np.linspace(0, 1, config.num_offsets)
    return sp, offs


def _aligned_robot_frames(rep: Repertoire, config: SegmentationConfig, num_frames: int, ks, ko):
    """Robot frame (float, clamped to the motion) that grid cell (speed ks, offset ko) [K, Ma]
    aligns to each of the ``num_frames`` window frames: [K, Ma, W] (the bank's time map)."""
    fs = config.rate_hz
    sp, offs = _aperiodic_grid(config)
    t_h = jnp.arange(num_frames, dtype=jnp.float32) / fs
    t_mid = 0.5 * (num_frames - 1) / fs
    n = len(rep.mot_index)
    length = rep.mot_len[:n].astype(jnp.float32)  # [Ma]
    centre = jnp.asarray(offs, jnp.float32)[ko] * (length - 1.0)[None, :] / rep.robot_rate_hz
    u = (centre[..., None] + jnp.asarray(sp, jnp.float32)[ks][..., None]
         * (t_h - t_mid)[None, None, :]) * rep.robot_rate_hz
    return jnp.clip(u, 0.0, (length - 1.0)[None, :, None])


def _moving_part(rep: Repertoire, floor: float):
    """[Ma, La] bool: robot frames of each non-periodic module that are part of its MOVING part,
    i.e. whose RMS link-posture distance to both end postures (first and last frame) exceeds
    ``floor``; a module with no such frame (stand: one held posture) is all True."""
    n = len(rep.mot_index)
    phi = rep.mot_phi[:n]
    last = rep.mot_len[:n] - 1
    first_p = phi[:, :1]
    last_p = jnp.take_along_axis(phi, last[:, None, None, None], axis=1)
    def dev(ref):
        return jnp.sqrt(jnp.mean(jnp.sum((phi - ref) ** 2, axis=-1), axis=-1))
    mov = jnp.minimum(dev(first_p), dev(last_p)) > floor
    mov = mov & (jnp.arange(phi.shape[1])[None, :] <= last[:, None])
    return jnp.where(jnp.any(mov, axis=1, keepdims=True), mov, True)


def _parabola_frac(row, k, num):
    """Sub-grid argmax on a circular grid of ``num`` values (as similarity.phase)."""
    y0 = row[jnp.mod(k - 1, num)]
    y1 = row[k]
    y2 = row[jnp.mod(k + 1, num)]
    den = y0 - 2.0 * y1 + y2
    if num >= 3:
        delta = jnp.where(den < 0, 0.5 * (y0 - y2) / jnp.where(den < 0, den, -1.0), 0.0)
        delta = jnp.clip(delta, -0.5, 0.5)
    else:
        delta = jnp.zeros_like(y1)
    return jnp.mod((k + delta) / num, 1.0)


def _score_windows(phi_w, m_w, phi_pw, m_pw, rep: Repertoire, config: SegmentationConfig):
    """All windows at once: tau_m, and per module S, score, best human period and alpha.

    phi_w: [K, W, N, 3] smoothed human windows; m_w: [K, W] masks; phi_pw, m_pw: the period
    windows [K, Wp, ...] with the same centres (tau_m). S of every alignment cell is
    Eq. 2 over the window's valid frames, as one product of the masked windows with the banks.
    """
    fs = config.rate_hz
    num_win, w = phi_w.shape[0], phi_w.shape[1]
    nl = phi_w.shape[2]

    def per(p, m):
        return sim.period.jitted(
            p, m, frame_rate_hz=fs, min_period_s=config.min_period_s,
            max_period_s=config.max_period_s, smooth_s=config.period_smooth_s,
            min_prominence=config.min_prominence, harmonic_ratio=config.harmonic_ratio,
            min_strength=config.min_strength,
        ).period_s  # fmt: skip

    tau = jax.vmap(per)(phi_pw, m_pw)  # [K], on the (longer) period windows
    sig_h = jax.vmap(_window_sigma)(phi_w, m_w)  # [K, N]
    count = jnp.maximum(jnp.sum(m_w, axis=1), 1.0)  # [K]
    # per-link sums of Eq. 2's dot products: [N, K, W*3] x [N, C, W*3] -> [N, K, C]
    xl = jnp.transpose(phi_w * m_w[:, :, None, None], (2, 0, 1, 3)).reshape(nl, num_win, -1)
    bank_p, bank_a = _banks(rep, config, w)
    hi = jax.lax.Precision.HIGHEST
    a_h = jnp.maximum(sig_h - config.activity_floor, 0.0)  # [K, N] human link activity

    def link_weights(sig_r):  # sig_r [M, N] -> per window and module link weights [K, M, N]
        if config.link_weights == "none":
            return jnp.ones((num_win, sig_r.shape[0], nl), jnp.float32)
        a = a_h[:, None, :]
        if config.link_weights == "union":
            a = jnp.maximum(a, jnp.maximum(sig_r - config.activity_floor, 0.0)[None])
        return config.link_weight_base + jnp.broadcast_to(a, (num_win, sig_r.shape[0], nl))

    def weighted_s(bank, wts):  # bank [M, C', W, N, 3], wts [K, M, N] -> [K, M, C']
        mm, cc = bank.shape[0], int(np.prod(bank.shape[1:-3]))
        bl = jnp.transpose(bank.reshape(mm * cc, w, nl, 3), (2, 0, 1, 3)).reshape(nl, mm * cc, -1)
        sl = jnp.matmul(xl, jnp.transpose(bl, (0, 2, 1)), precision=hi)  # [N, K, M*C']
        sl = sl.reshape(nl, num_win, mm, cc)
        num_ = jnp.einsum("nkmc,kmn->kmc", sl, wts, precision=hi)
        return num_ / (count[:, None, None] * jnp.sum(wts, axis=-1)[:, :, None])

    num = len(rep.names)
    s_all = jnp.zeros((num_win, num), jnp.float32)
    d_all = jnp.zeros((num_win, num), jnp.float32)
    hp_all = jnp.full((num_win, num), jnp.nan, jnp.float32)
    al_all = jnp.full((num_win, num), jnp.nan, jnp.float32)
    u_a = None
    if bank_p is not None:
        mp, g, a = bank_p.shape[:3]
        s = weighted_s(bank_p, link_weights(rep.cyc_sigma[:mp])).reshape(num_win, mp, g, a)
        big_p = rep.cyc_period_s[:mp]
        speeds = jnp.asarray(_period_speeds(config), jnp.float32)
        # candidates: the grid speed nearest P / tau_m (when tau_m exists) and the fixed speeds
        k_tau = _nearest_speed_index(big_p[None, :] / tau[:, None], config)  # [K, Mp]
        grid = _period_speeds(config)
        fixed = np.unique([int(np.argmin(np.abs(np.log(grid / v)))) for v in config.speeds])
        s_best_a = jnp.max(s, axis=3)  # [K, Mp, G]
        c_tau = jnp.where(jnp.isfinite(tau)[:, None],
                          jnp.take_along_axis(s_best_a, k_tau[:, :, None], 2)[:, :, 0], -jnp.inf)
        cands_s = [c_tau] + [s_best_a[:, :, int(f)] for f in fixed]
        cands_k = [k_tau] + [jnp.full_like(k_tau, int(f)) for f in fixed]
        cs = jnp.stack(cands_s, axis=-1)
        ck = jnp.stack(cands_k, axis=-1)
        j = jnp.argmax(cs, axis=-1)
        kbest = jnp.take_along_axis(ck, j[..., None], -1)[..., 0]  # [K, Mp]
        s_p = jnp.take_along_axis(cs, j[..., None], -1)[..., 0]
        rows = jnp.take_along_axis(s, kbest[:, :, None, None], 2)[:, :, 0, :]  # [K, Mp, A]
        ka = jnp.argmax(rows, axis=-1)
        frac = jax.vmap(jax.vmap(lambda r, k: _parabola_frac(r, k, a)))(rows, ka)
        hp = big_p[None, :] / speeds[kbest]
        d_p = _activity_mismatch(sig_h[:, None, :], rep.cyc_sigma[None, :mp], config.activity_floor,
                                 config.activity_scales)
        idx = jnp.asarray(rep.cyc_index)
        s_all = s_all.at[:, idx].set(s_p)
        d_all = d_all.at[:, idx].set(d_p)
        hp_all = hp_all.at[:, idx].set(hp)
        al_all = al_all.at[:, idx].set(frac)
    if bank_a is not None:
        ma, ns, no = bank_a.shape[:3]
        s = weighted_s(bank_a, link_weights(rep.mot_sigma[:ma]))  # [K, Ma, S*O]
        cell = jnp.argmax(s, axis=-1)
        s_a = jnp.max(s, axis=-1)
        d_a = _activity_mismatch(sig_h[:, None, :], rep.mot_sigma[None, :ma], config.activity_floor,
                                 config.activity_scales)
        idx = jnp.asarray(rep.mot_index)
        s_all = s_all.at[:, idx].set(s_a)
        d_all = d_all.at[:, idx].set(d_a)
        # robot frame aligned to every window frame by the best cell: [K, Ma, W]
        u_a = _aligned_robot_frames(rep, config, w, cell // no, cell % no)
    score = s_all - config.activity_weight * d_all
    return tau, s_all, score, hp_all, al_all, u_a


@functools.partial(jax.jit, static_argnames=("config",))
def _segment_arrays(link_postures, mask, repertoire, config):
    phi = jnp.asarray(link_postures, jnp.float32)
    t_len = phi.shape[0]
    m = jnp.asarray(mask).astype(phi.dtype)
    w = config.window_frames
    wp = max(config.period_window_frames, w)
    hop = config.hop_frames
    fs = config.rate_hz
    if t_len < wp:  # pad to one period window (static)
        phi = jnp.concatenate([phi, jnp.broadcast_to(phi[-1:], (wp - t_len,) + phi.shape[1:])])
        m = jnp.concatenate([m, jnp.zeros((wp - t_len,), m.dtype)])
    total = phi.shape[0]
    phi = _smooth_postures(phi, m, config.smooth_s * fs)
    n_win = max(1, -(-(total - w) // hop) + 1)
    starts = np.minimum(np.arange(n_win) * hop, total - w)
    frame_idx = starts[:, None] + np.arange(w)[None, :]  # [n_win, w] static
    phi_w = phi[frame_idx]
    m_w = m[frame_idx]
    centre = starts + (w - 1) // 2
    starts_p = np.clip(centre - (wp - 1) // 2, 0, total - wp)
    idx_p = starts_p[:, None] + np.arange(wp)[None, :]
    tau, s_w, score_w, hp_w, al_w, u_a = _score_windows(phi_w, m_w, phi[idx_p], m[idx_p],
                                                        repertoire, config)
    win_ok = jnp.sum(m_w, axis=1) >= config.min_window_valid * w

    # per frame: Hann-weighted mean over windows holding the frame
    hann = np.sin(np.pi * (np.arange(w) + 0.5) / w) ** 2
    wt = jnp.asarray(hann, phi.dtype)[None, :] * m_w * win_ok[:, None]  # [n_win, w]
    flat = frame_idx.reshape(-1)
    den = jnp.zeros((total,), phi.dtype).at[flat].add(wt.reshape(-1))
    num_mod = len(repertoire.names)

    def spread(x):  # [n_win, M] -> [total, M]
        xs = jnp.where(win_ok[:, None], x, 0.0)
        v = (wt[:, :, None] * xs[:, None, :]).reshape(-1, num_mod)
        return jnp.zeros((total, num_mod), phi.dtype).at[flat].add(v)

    ok = (den > 0) & (m > 0)
    dd = jnp.where(den > 0, den, 1.0)[:, None]
    score = jnp.where(ok[:, None], spread(score_w) / dd, jnp.nan)
    s_f = jnp.where(ok[:, None], spread(s_w) / dd, jnp.nan)
    if u_a is not None and config.min_coverage > 0:
        # a non-periodic module votes for a frame only through windows whose best alignment puts
        # the frame on the module's MOVING part; it may label the frame only when such windows
        # hold at least min_coverage of the frame's window weight.
        mov = _moving_part(repertoire, config.activity_floor)  # [Ma, La]
        ui = jnp.round(u_a).astype(jnp.int32)  # [K, Ma, W]
        cov = jax.vmap(lambda mv, u: mv[u], in_axes=(0, 1), out_axes=1)(mov, ui)
        cov = cov.astype(phi.dtype) * jnp.where(win_ok[:, None, None], 1.0, 0.0)
        ma = cov.shape[1]
        wc = wt[:, None, :] * cov  # [K, Ma, W]
        den_c = jnp.zeros((total, ma), phi.dtype).at[flat].add(
            jnp.transpose(wc, (0, 2, 1)).reshape(-1, ma))
        idx_a = np.asarray(repertoire.mot_index)
        sc_a = jnp.where(win_ok[:, None], score_w[:, idx_a], 0.0)  # [K, Ma]
        num_c = jnp.zeros((total, ma), phi.dtype).at[flat].add(
            jnp.transpose(wc * sc_a[:, :, None], (0, 2, 1)).reshape(-1, ma))
        frac_c = den_c / dd
        sc_cov = jnp.where(frac_c >= config.min_coverage,
                           num_c / jnp.where(den_c > 0, den_c, 1.0), jnp.nan)
        score = score.at[:, idx_a].set(jnp.where(ok[:, None], sc_cov, jnp.nan))
    if config.still_s > 0 and repertoire.cyc_index:
        # a periodic module moves its links through the whole cycle: it may not label a frame
        # where the human is locally still (every link's RMS deviation from its mean posture over
        # still_s around the frame below activity_floor, i.e. within sensor noise).
        still = _local_max_sigma(phi, m, max(1, int(round(config.still_s * fs)))) \
            < config.activity_floor
        idx_c = np.asarray(repertoire.cyc_index)
        barred = still[:, None]
        if repertoire.mot_index and config.still_margin is not None:
            # ... unless the frame's POSTURE alone says so: its S with the periodic module beats
            # every non-periodic module's S by still_margin (a hand held up, waving from the
            # wrist, which no link of the table sees, still has the wave's pose; a person
            # standing still has no walking pose that beats the standing one by that much).
            s_best_still = jnp.max(s_f[:, np.asarray(repertoire.mot_index)], axis=1)
            barred = barred & (s_f[:, idx_c] < s_best_still[:, None] + config.still_margin)
        score = score.at[:, idx_c].set(jnp.where(barred, jnp.nan, score[:, idx_c]))
    label = jnp.where(ok, jnp.argmax(jnp.where(ok[:, None] & jnp.isfinite(score), score, -jnp.inf),
                                     axis=1), -1)
    lab0 = jnp.maximum(label, 0)
    similarity = jnp.where(ok, jnp.take_along_axis(s_f, lab0[:, None], axis=1)[:, 0], jnp.nan)

    # period / phase from the nearest valid window centre
    t_idx = jnp.arange(total)
    centres = jnp.asarray(starts + 0.5 * (w - 1), phi.dtype)
    dist = jnp.abs(t_idx[:, None] - centres[None, :]) if n_win * total <= 4_000_000 else None
    if dist is not None:
        dist = jnp.where(win_ok[None, :], dist, jnp.inf)
        near = jnp.argmin(dist, axis=1)
    else:
        near = jnp.clip(jnp.round((t_idx - 0.5 * (w - 1)) / hop).astype(jnp.int32), 0, n_win - 1)
    is_per = jnp.asarray(repertoire.periodic, bool)[lab0] & ok
    hp = hp_w[near, lab0]
    # tau_m per frame: Hann-weighted mean over the windows holding the frame that found one
    fin = jnp.isfinite(tau) & win_ok
    wt_t = wt * fin[:, None]
    den_t = jnp.zeros((total,), phi.dtype).at[flat].add(wt_t.reshape(-1))
    num_t = jnp.zeros((total,), phi.dtype).at[flat].add(
        (wt_t * jnp.where(fin, tau, 0.0)[:, None]).reshape(-1))
    tau_f = jnp.where(den_t > 0, num_t / jnp.where(den_t > 0, den_t, 1.0), jnp.nan)
    period = jnp.where(is_per, jnp.where(jnp.isfinite(tau_f), tau_f, hp), jnp.nan)
    start_t = jnp.asarray(starts, phi.dtype)[near]
    ph = jnp.mod(al_w[near, lab0] + (t_idx - start_t) / (fs * hp), 1.0)
    phase = jnp.where(is_per, ph, jnp.nan)
    sl = slice(0, t_len)
    return SegmentArrays(
        label=label[sl].astype(jnp.int32), similarity=similarity[sl], score=score[sl],
        s=s_f[sl], period=period[sl], phase=phase[sl],
        tau=jnp.where(ok, tau_f, jnp.nan)[sl], valid=ok[sl],
    )  # fmt: skip


def segment_arrays(link_postures, mask, repertoire: Repertoire,
                   config: SegmentationConfig | None = None) -> SegmentArrays:
    """Label every frame of a link-posture sequence with the most similar module (jitted).

    Pure JAX; jitted with ``config`` static, so it composes with an outer ``jax.jit`` or
    ``jax.vmap`` (e.g. over recordings padded to one length with :func:`pad_to`). It compiles
    once per (T, repertoire structure, config).

    Args:
      link_postures: [T, 11, 3] human link postures (Eq. 1) at ``config.rate_hz`` (see
        :func:`human_link_postures`).
      mask: [T] bool/0-1, valid frames (padding and tracking gaps 0).
      repertoire: from :func:`build_repertoire`.
      config: :class:`SegmentationConfig` (default: its defaults).
    Returns:
      :class:`SegmentArrays` (per-frame label index into ``repertoire.names``, similarity,
      score and S of every module, period, phase, tau, valid). No minimum-duration rule here.
    """
    return _segment_arrays(link_postures, mask, repertoire, config or SegmentationConfig())


# ----------------------------------------------------------------------------------------------
# Recordings


def human_link_postures(recording, config: SegmentationConfig | None = None):
    """A recording resampled to ``config.rate_hz``: (phi [T, 11, 3] float32, mask [T], resampled).

    ``mask`` is False on frames in a tracking gap (farther than ``max_gap_s`` from every source
    frame). The resampled :class:`~mjx_imitation.mocap.Recording` keeps the map to the source.
    """
    config = config or SegmentationConfig()
    res = recording.resample(config.rate_hz)
    phi = np.asarray(skeleton.link_postures(jnp.asarray(res.joints, jnp.float32)))
    src_t = recording.time
    idx = np.clip(np.searchsorted(src_t, res.time), 1, max(len(src_t) - 1, 1))
    if len(src_t) > 1:
        gap = np.minimum(np.abs(res.time - src_t[idx - 1]), np.abs(src_t[idx] - res.time))
    else:
        gap = np.zeros(len(res.time))
    mask = gap <= config.max_gap_s
    mask &= np.all(np.isfinite(phi), axis=(1, 2))
    return phi.astype(np.float32), mask, res


def bucket_length(n: int, minimum: int = 128) -> int:
    """The padded length for ``n`` frames: ``minimum`` * 2^(k/4) rounded up to a multiple of 32.

    Buckets grow by ~19 %, so padding wastes at most about a fifth and a process that segments
    many files compiles once per bucket it meets.
    """
    if n <= minimum:
        return minimum
    k = math.ceil(4 * math.log2(n / minimum) - 1e-9)
    b = int(math.ceil(minimum * 2 ** (k / 4) / 32) * 32)
    return max(b, n)


def pad_to(phi, mask, length: int):
    """Pad (phi [T, 11, 3], mask [T]) to ``length`` frames (padding: last posture, mask 0)."""
    phi = np.asarray(phi, np.float32)
    mask = np.asarray(mask, bool)
    t = phi.shape[0]
    if length < t:
        raise ValueError(f"cannot pad {t} frames to {length}")
    if length == t:
        return phi, mask
    pad = np.broadcast_to(phi[-1:], (length - t,) + phi.shape[1:])
    return np.concatenate([phi, pad]), np.concatenate([mask, np.zeros(length - t, bool)])


@dataclasses.dataclass(frozen=True)
class Segment:
    """A run of one motion (the label).

    start, end: s on the file's clock, the run's first and last frame. similarity: mean S.
    period: mean period (s); phase: the module's cycle phase at the first frame that module
    labels; both None for a non-periodic motion. module: the repertoire entry (a style of the
    motion; the same as ``motion`` unless a via-point file names another motion; when several
    styles label parts of the run, the one labelling most frames). period_source: where the
    period comes from, "autocorrelation" (tau_m, Eq. 3, found on some frames of the run) or
    "alignment" (no tau_m anywhere in the run: the human period of the best Eq. 4 time warp, on
    the coarse grid of candidate speeds; an estimate, not a measurement); None if not periodic.
    """

    motion: str
    start: float
    end: float
    similarity: float
    period: float | None
    phase: float | None
    module: str = ""
    period_source: str | None = None

    def __post_init__(self):
        if not self.module:  # one style per motion: the module is the motion
            object.__setattr__(self, "module", self.motion)

    def to_json(self) -> dict:
        return dataclasses.asdict(self)


@dataclasses.dataclass(frozen=True, eq=False)
class SegmentationResult:
    """Segmentation of one recording, per kept source frame.

    Attributes:
      path: the recording's file.
      repertoire: module names (the order of ``scores`` columns).
      motions: the motion (label) each module performs, in ``repertoire`` order.
      time: [F] s, the source frames' times (file clock). source_frame: [F] their frame numbers.
      label: [F] str, the motion ('' where no window voted, e.g. in a long tracking gap).
      module: [F] str, the module (style) that gave the label ('' likewise).
      similarity: [F] Eq. 2 S of the label (NaN without a vote).
      scores: [F, M] S of every module; period, phase: [F] (NaN if not periodic).
      segments: contiguous runs (:class:`Segment`).
      analysis: the resampled-grid arrays (time, label index, score [T, M], s, period, phase,
        tau) for plots.
    """

    path: str
    repertoire: tuple[str, ...]
    time: np.ndarray
    source_frame: np.ndarray
    label: np.ndarray
    similarity: np.ndarray
    scores: np.ndarray
    period: np.ndarray
    phase: np.ndarray
    segments: tuple[Segment, ...]
    analysis: dict
    motions: tuple[str, ...] = ()
    module: np.ndarray | None = None

    def __post_init__(self):  # one style per motion unless told: modules are the motions
        if not self.motions:
            object.__setattr__(self, "motions", tuple(self.repertoire))
        if self.module is None:
            object.__setattr__(self, "module", np.asarray(self.label, dtype=object).copy())

    def to_json(self) -> dict:
        """``{"frames": [{time, label, similarity}], "segments": [...], "repertoire": [...],
        "motion_of": {module: motion}}``."""

        def num(x):
            x = float(x)
            return round(x, 6) if math.isfinite(x) else None

        frames = [
            {"time": num(t), "label": (str(lab) or None), "similarity": num(s)}
            for t, lab, s in zip(self.time, self.label, self.similarity)
        ]
        return {
            "frames": frames,
            "segments": [s.to_json() for s in self.segments],
            "repertoire": list(self.repertoire),
            "motion_of": dict(zip(self.repertoire, self.motions)),
        }


def _min_duration(label: np.ndarray, score: np.ndarray, valid: np.ndarray, min_frames: int):
    """Merge runs shorter than ``min_frames`` into the neighbour run scoring higher over them."""
    label = label.copy()
    for _ in range(50):
        runs = _runs(label)
        short = [(a, b) for a, b in runs if b - a < min_frames and label[a] >= 0]
        if not short:
            break
        a, b = min(short, key=lambda r: r[1] - r[0])
        cands = []
        if a > 0 and label[a - 1] >= 0:
            cands.append(label[a - 1])
        if b < len(label) and label[b] >= 0:
            cands.append(label[b])
        if not cands:
            break  # an isolated short run between gaps stays
        def run_score(k):  # mean score over the run; a module not eligible there loses
            v = score[a:b, k]
            v = v[np.isfinite(v)]
            return float(v.mean()) if len(v) and len(v) * 2 >= b - a else -np.inf

        best = max(cands, key=run_score)
        if best == label[a]:
            break
        label[a:b] = best
    return label


def _runs(label: np.ndarray) -> list[tuple[int, int]]:
    if len(label) == 0:
        return []
    cut = np.flatnonzero(np.diff(label) != 0) + 1
    edges = np.concatenate([[0], cut, [len(label)]])
    return [(int(a), int(b)) for a, b in zip(edges[:-1], edges[1:])]


def segment_recording(recording, repertoire: Repertoire | None = None,
                      config: SegmentationConfig | None = None) -> SegmentationResult:
    """Segment a :class:`~mjx_imitation.mocap.Recording` (convenience wrapper, numpy out).

    Resamples to ``config.rate_hz`` (:func:`human_link_postures`), pads to
    :func:`bucket_length`, runs :func:`segment_arrays`, applies the ``min_segment_s`` rule, maps
    the resampled frames back to every source frame kept by the reader (nearest in time) and
    builds the segments. Raises RecordingTooShortError (naming the file) when the recording
    lasts less than ``config.min_recording_s`` or holds no analysable frame.
    """
    config = config or SegmentationConfig()
    repertoire = repertoire if repertoire is not None else build_repertoire()
    if recording.duration < config.min_recording_s:
        raise RecordingTooShortError(
            f"{recording.path}: too short to segment: {recording.duration:.3f} s of frames "
            f"({len(recording)} kept), needs at least {config.min_recording_s:g} s (one cycle)"
        )
    phi, mask, res = human_link_postures(recording, config)
    t_len = len(phi)
    bucket = bucket_length(t_len)
    phi_p, mask_p = pad_to(phi, mask, bucket)
    out = jax.device_get(segment_arrays(phi_p, mask_p, repertoire, config))
    out = {k: np.asarray(v)[:t_len] for k, v in out._asdict().items()}
    if not out["valid"].any():
        raise RecordingTooShortError(
            f"{recording.path}: no analysable stretch: tracking gaps leave no window with "
            f"{config.min_window_valid:.0%} valid frames"
        )
    min_frames = int(round(config.min_segment_s * config.rate_hz))
    lab = _min_duration(out["label"], out["score"], out["valid"], min_frames)
    names = repertoire.names
    # map back: each source frame -> the nearest resampled frame
    k = np.clip(np.round((recording.time - res.time[0]) * config.rate_hz).astype(int), 0,
                t_len - 1)
    f_lab_i = lab[k]
    motion_of = repertoire.module_motions
    f_module = np.array([names[i] if i >= 0 else "" for i in f_lab_i], dtype=object)
    f_label = np.array([motion_of[i] if i >= 0 else "" for i in f_lab_i], dtype=object)
    lab0 = np.maximum(lab, 0)
    s_lab = np.where(lab >= 0, np.take_along_axis(out["s"], lab0[:, None], 1)[:, 0], np.nan)
    periodic = np.array(repertoire.periodic)
    per_ok = (lab >= 0) & periodic[lab0]
    # period/phase of the (possibly relabelled) module: tau_m, else nan; phase only if unchanged
    period = np.where(per_ok, np.where(np.isfinite(out["tau"]), out["tau"], out["period"]), np.nan)
    phase = np.where(per_ok & (lab == out["label"]), out["phase"], np.nan)
    f_sim = s_lab[k]
    f_period = period[k]
    f_tau = np.where(per_ok, out["tau"], np.nan)[k]  # tau_m (Eq. 3) alone, NaN where none
    f_phase = phase[k]
    segments = []
    motion_idx = {m: j for j, m in enumerate(dict.fromkeys(motion_of))}
    f_motion_i = np.array([motion_idx[motion_of[i]] if i >= 0 else -1 for i in f_lab_i], int)
    for a, b in _runs(f_motion_i):  # one segment per run of one MOTION (any of its styles)
        if f_motion_i[a] < 0:
            continue
        mods, counts = np.unique(f_lab_i[a:b], return_counts=True)
        i = int(mods[np.argmax(counts)])  # the style that labels most of the run
        # the period: the mean tau_m (Eq. 3) over the frames that have one; only when no frame
        # of the run has one, the human period of the best Eq. 4 alignment (a coarse grid),
        # flagged by period_source so that nobody takes it for a measurement
        tau_run = f_tau[a:b]
        if np.isfinite(tau_run).any():
            p, source = tau_run, "autocorrelation"
        else:
            p, source = f_period[a:b], "alignment"
        ph = np.where(f_lab_i[a:b] == i, f_phase[a:b], np.nan)  # phase of that module's cycle
        segments.append(
            Segment(
                motion=motion_of[i],
                module=names[i],
                start=float(recording.time[a]),
                end=float(recording.time[b - 1]),
                similarity=float(np.nanmean(f_sim[a:b])),
                period=(float(np.nanmean(p)) if periodic[i] and np.isfinite(p).any() else None),
                phase=(float(ph[np.isfinite(ph)][0]) if periodic[i] and np.isfinite(ph).any()
                       else None),
                period_source=(source if periodic[i] and np.isfinite(p).any() else None),
            )
        )
    analysis = {
        "time": res.time, "label": lab, "raw_label": out["label"], "score": out["score"],
        "s": out["s"], "period": period, "phase": phase, "tau": out["tau"],
        "valid": out["valid"],
    }  # fmt: skip
    return SegmentationResult(
        path=recording.path, repertoire=names, time=np.asarray(recording.time),
        source_frame=np.asarray(recording.source_frame), label=f_label, module=f_module,
        motions=motion_of, similarity=f_sim,
        scores=out["s"][k], period=f_period, phase=f_phase, segments=tuple(segments),
        analysis=analysis,
    )  # fmt: skip
