"""The jitted core of the segmentation: link postures in, per-frame labels, S, period, phase out.

:func:`segment_arrays` is a pure JAX function of one recording's link postures [T, 11, 3] and
mask [T], jitted with the :class:`~mjx_imitation.segmentation.config.SegmentationConfig` static
and the :class:`~mjx_imitation.repertoire.Repertoire` a pytree, so it composes with an outer
``jax.jit`` / ``jax.vmap``. The data flow (sliding windows, Eq. 3's tau_m, Eq. 4's phase search
for periodic modules, aligned Eq. 2 for non-periodic ones, the activity mismatch D, the per-frame
Hann-weighted vote and its rules) is described in :mod:`mjx_imitation.segmentation`. No I/O, no
numpy post-processing here (runs, segments: :mod:`mjx_imitation.segmentation.segments`).
"""

from __future__ import annotations

import functools
import math
from typing import NamedTuple

import jax
import jax.numpy as jnp
import numpy as np

from mjx_imitation import similarity as sim
from mjx_imitation import skeleton
from mjx_imitation.repertoire import Repertoire
from mjx_imitation.segmentation.config import NO_VOTE_INDEX, UNKNOWN_INDEX, SegmentationConfig

__all__ = ["SegmentArrays", "segment_arrays", "unknown_frames", "held_posture_unknown", "BODY_LINKS",
           "FOREARM_LINKS", "THIGH_LINKS"]

_ARM_JOINTS = ("SHOULDER_LEFT", "ELBOW_LEFT", "SHOULDER_RIGHT", "ELBOW_RIGHT")
BODY_LINKS: tuple[int, ...] = tuple(i for i, (a, _) in enumerate(skeleton.LINKS)
                                    if a not in _ARM_JOINTS)
"""The trunk and leg links (indices into skeleton.LINKS) that unknown_link_similarity checks."""
FOREARM_LINKS: tuple[int, int] = (skeleton.LINKS.index(("ELBOW_LEFT", "WRIST_LEFT")),
                                  skeleton.LINKS.index(("ELBOW_RIGHT", "WRIST_RIGHT")))
"""The two forearm links (left, right) that unknown_forearm_level reads."""
THIGH_LINKS: tuple[int, int] = (skeleton.LINKS.index(("HIP_LEFT", "KNEE_LEFT")),
                                skeleton.LINKS.index(("HIP_RIGHT", "KNEE_RIGHT")))
"""The two thigh links (left, right) that unknown_thigh_forward reads."""


class SegmentArrays(NamedTuple):
    """Per-frame output of :func:`segment_arrays` (T frames, M modules in ``repertoire.names``).

    label: [T] int32 index into ``names`` (argmax of score); UNKNOWN_INDEX (-2) where that best
      module does not explain the frame (:func:`unknown_frames`); NO_VOTE_INDEX (-1) on frames
      without a vote.
    similarity: [T] Eq. 2 S of the best module (also on unknown frames; NaN without a vote).
    score: [T, M] S - activity_weight * D of every module (NaN without a vote, or where the
      module may not label the frame: min_coverage, still_s).
    s: [T, M] Eq. 2 similarity of every module at its best alignment.
    period: [T] human period (s) for frames labelled with a periodic module: tau_m (the
      Hann-weighted mean over the windows holding the frame that found a period), else the human
      period of the best candidate of the nearest window; NaN for non-periodic labels.
    phase: [T] phase in [0, 1) of the labelled periodic module's cycle at that frame; NaN else.
    tau: [T] that tau_m whatever the label (NaN: no window holding the frame is periodic).
    valid: [T] bool, the frame got a vote.
    link_s: [T, M, N] each link's term of Eq. 2, <phi_h,i, phi_r,i> averaged over the window's
      frames, at the module's best alignment cell (integer grid, before the phase parabola), then
      Hann-weighted over the windows like S (dimensionless, -1..1; NaN without a vote).
    """

    label: jax.Array
    similarity: jax.Array
    score: jax.Array
    s: jax.Array
    period: jax.Array
    phase: jax.Array
    tau: jax.Array
    valid: jax.Array
    link_s: jax.Array


def _smooth_postures(phi, m, smooth_s: float, rate_hz: float):
    half, k = sim.gaussian_kernel(smooth_s, rate_hz)  # the period search's kernel
    if half == 0:  # sigma under a quarter frame
        return phi
    k = jnp.asarray(k, phi.dtype)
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


def _box_sum(x, width: int):
    """Centred moving sum of ``x`` [T, ...] over ``width`` frames along time: frame t sums frames
    t - width // 2 ... t - width // 2 + width - 1 (the box is cut at the ends), O(T width).

    Each sum adds its own box's frames in order, so a frame's value does not depend on where the
    recording starts or how long it is (a running sum's rounding would: in float32 a sum over
    hours of frames no longer resolves one box), and a recording segmented in chunks
    (:mod:`mjx_imitation.segmentation.windows`) gets the same values."""
    pad = ((width // 2, width - width // 2 - 1),) + ((0, 0),) * (x.ndim - 1)
    return jax.lax.reduce_window(x, jnp.zeros((), x.dtype), jax.lax.add, (width,) + (1,) * (x.ndim - 1),
                                 (1,) * x.ndim, pad)


def _local_max_sigma(phi, m, width: int):
    """[T] max over links of the RMS deviation of the link posture from its local mean, over a
    centred box of ``width`` frames (masked; cumulative sums, O(T))."""
    mm = m[:, None, None]
    def box(x):
        return _box_sum(x, width)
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
            return sim.sample_clamped(motion, times * fs_r, length)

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


def _score_windows(phi_w, m_w, phi_pw, m_pw, rep: Repertoire, config: SegmentationConfig,
                   banks=None):
    """All windows at once: tau_m, and per module S, score, best human period and alpha, the
    robot frames the non-periodic modules' best cells align, and the per-link Eq. 2 terms at
    each module's best cell [K, M, N].

    phi_w: [K, W, N, 3] smoothed human windows; m_w: [K, W] masks; phi_pw, m_pw: the period
    windows [K, Wp, ...] with the same centres (tau_m). S of every alignment cell is
    Eq. 2 over the window's valid frames, as one product of the masked windows with the banks
    (``banks``: :func:`_banks` of these windows' length, made here when None).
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
    bank_p, bank_a = _banks(rep, config, w) if banks is None else banks
    hi = jax.lax.Precision.HIGHEST
    a_h = jnp.maximum(sig_h - config.activity_floor, 0.0)  # [K, N] human link activity

    def link_weights(sig_r):  # sig_r [M, N] -> per window and module link weights [K, M, N]
        if config.link_weights == "none":
            return jnp.ones((num_win, sig_r.shape[0], nl), jnp.float32)
        a = a_h[:, None, :]
        if config.link_weights == "union":
            a = jnp.maximum(a, jnp.maximum(sig_r - config.activity_floor, 0.0)[None])
        return config.link_weight_base + jnp.broadcast_to(a, (num_win, sig_r.shape[0], nl))

    def weighted_s(bank, wts):  # bank [M, C', W, N, 3], wts [K, M, N] -> [K, M, C'], sl
        mm, cc = bank.shape[0], int(np.prod(bank.shape[1:-3]))
        bl = jnp.transpose(bank.reshape(mm * cc, w, nl, 3), (2, 0, 1, 3)).reshape(nl, mm * cc, -1)
        sl = jnp.matmul(xl, jnp.transpose(bl, (0, 2, 1)), precision=hi)  # [N, K, M*C']
        sl = sl.reshape(nl, num_win, mm, cc)
        num_ = jnp.einsum("nkmc,kmn->kmc", sl, wts, precision=hi)
        return num_ / (count[:, None, None] * jnp.sum(wts, axis=-1)[:, :, None]), sl

    def cell_links(sl, cell):  # sl [N, K, M, C'], cell [K, M] -> Eq. 2 term per link [K, M, N]
        picked = jnp.take_along_axis(jnp.transpose(sl, (1, 2, 3, 0)), cell[:, :, None, None], 2)
        return picked[:, :, 0] / count[:, None, None]

    num = len(rep.names)
    s_all = jnp.zeros((num_win, num), jnp.float32)
    d_all = jnp.zeros((num_win, num), jnp.float32)
    hp_all = jnp.full((num_win, num), jnp.nan, jnp.float32)
    al_all = jnp.full((num_win, num), jnp.nan, jnp.float32)
    link_all = jnp.zeros((num_win, num, nl), jnp.float32)
    u_a = None
    if bank_p is not None:
        mp, g, a = bank_p.shape[:3]
        s, sl_p = weighted_s(bank_p, link_weights(rep.cyc_sigma[:mp]))
        s = s.reshape(num_win, mp, g, a)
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
        frac = jax.vmap(jax.vmap(lambda r, k: sim.circular_parabola_frac(r, k, a)))(rows, ka)
        hp = big_p[None, :] / speeds[kbest]
        d_p = _activity_mismatch(sig_h[:, None, :], rep.cyc_sigma[None, :mp], config.activity_floor,
                                 config.activity_scales)
        idx = jnp.asarray(rep.cyc_index)
        link_all = link_all.at[:, idx].set(cell_links(sl_p, kbest * a + ka))  # (speed, alpha) cell
        s_all = s_all.at[:, idx].set(s_p)
        d_all = d_all.at[:, idx].set(d_p)
        hp_all = hp_all.at[:, idx].set(hp)
        al_all = al_all.at[:, idx].set(frac)
    if bank_a is not None:
        ma, ns, no = bank_a.shape[:3]
        s, sl_a = weighted_s(bank_a, link_weights(rep.mot_sigma[:ma]))  # [K, Ma, S*O]
        cell = jnp.argmax(s, axis=-1)
        s_a = jnp.max(s, axis=-1)
        d_a = _activity_mismatch(sig_h[:, None, :], rep.mot_sigma[None, :ma], config.activity_floor,
                                 config.activity_scales)
        idx = jnp.asarray(rep.mot_index)
        link_all = link_all.at[:, idx].set(cell_links(sl_a, cell))
        s_all = s_all.at[:, idx].set(s_a)
        d_all = d_all.at[:, idx].set(d_a)
        # robot frame aligned to every window frame by the best cell: [K, Ma, W]
        u_a = _aligned_robot_frames(rep, config, w, cell // no, cell % no)
    score = s_all - config.activity_weight * d_all
    return tau, s_all, score, hp_all, al_all, u_a, link_all


@functools.partial(jax.jit, static_argnames=("config", "nearest_valid"))
def _segment_arrays(link_postures, mask, repertoire, config, nearest_valid=None, banks=None):
    # nearest_valid: how a frame finds the window its period and phase come from; None: the
    # nearest valid window's centre where the [frames, windows] distance matrix is small
    # (<= 4e6 cells), else the nearest window's centre by arithmetic. The windowed pass
    # (mjx_imitation.segmentation.windows) passes the rule the whole recording would get, and
    # the robot banks (_banks, the same for every chunk) made once instead of per chunk.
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
    phi = _smooth_postures(phi, m, config.smooth_s, fs)
    n_win = max(1, -(-(total - w) // hop) + 1)
    starts = np.minimum(np.arange(n_win) * hop, total - w)
    frame_idx = starts[:, None] + np.arange(w)[None, :]  # [n_win, w] static
    phi_w = phi[frame_idx]
    m_w = m[frame_idx]
    centre = starts + (w - 1) // 2
    starts_p = np.clip(centre - (wp - 1) // 2, 0, total - wp)
    idx_p = starts_p[:, None] + np.arange(wp)[None, :]
    tau, s_w, score_w, hp_w, al_w, u_a, link_w = _score_windows(phi_w, m_w, phi[idx_p], m[idx_p],
                                                        repertoire, config, banks)
    win_ok = jnp.sum(m_w, axis=1) >= config.min_window_valid * w

    # per frame: Hann-weighted mean over windows holding the frame
    hann = np.sin(np.pi * (np.arange(w) + 0.5) / w) ** 2
    wt = jnp.asarray(hann, phi.dtype)[None, :] * m_w * win_ok[:, None]  # [n_win, w]
    flat = frame_idx.reshape(-1)
    den = jnp.zeros((total,), phi.dtype).at[flat].add(wt.reshape(-1))
    num_mod = len(repertoire.names)

    def spread(x):  # [n_win, C] -> [total, C]: Hann-weighted sums over the windows per frame
        xs = jnp.where(win_ok[:, None], x, 0.0)
        v = (wt[:, :, None] * xs[:, None, :]).reshape(-1, x.shape[1])
        return jnp.zeros((total, x.shape[1]), phi.dtype).at[flat].add(v)

    ok = (den > 0) & (m > 0)
    dd = jnp.where(den > 0, den, 1.0)[:, None]
    score = jnp.where(ok[:, None], spread(score_w) / dd, jnp.nan)
    s_f = jnp.where(ok[:, None], spread(s_w) / dd, jnp.nan)
    nl = phi.shape[1]  # per-link S terms, spread like S: [total, M, N]
    link_f = spread(link_w.reshape(n_win, num_mod * nl)).reshape(total, num_mod, nl)
    link_f = jnp.where(ok[:, None, None], link_f / dd[:, :, None], jnp.nan)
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
    best = jnp.argmax(jnp.where(ok[:, None] & jnp.isfinite(score), score, -jnp.inf), axis=1)
    lab0 = jnp.where(ok, best, 0)
    similarity = jnp.where(ok, jnp.take_along_axis(s_f, lab0[:, None], axis=1)[:, 0], jnp.nan)
    link_best = jnp.take_along_axis(link_f, lab0[:, None, None], axis=1)[:, 0]  # [total, N]
    unknown = ok & unknown_frames(similarity, link_best, config)
    periodic_label = jnp.asarray(repertoire.periodic, bool)[lab0]
    unknown = unknown | (ok & held_posture_unknown(phi, m, periodic_label, config))
    label = jnp.where(ok, jnp.where(unknown, UNKNOWN_INDEX, best), NO_VOTE_INDEX)

    # period / phase from the nearest valid window centre
    t_idx = jnp.arange(total)
    centres = jnp.asarray(starts + 0.5 * (w - 1), phi.dtype)
    if nearest_valid is None:
        nearest_valid = n_win * total <= 4_000_000
    dist = jnp.abs(t_idx[:, None] - centres[None, :]) if nearest_valid else None
    if dist is not None:
        dist = jnp.where(win_ok[None, :], dist, jnp.inf)
        near = jnp.argmin(dist, axis=1)
    else:
        near = jnp.clip(jnp.round((t_idx - 0.5 * (w - 1)) / hop).astype(jnp.int32), 0, n_win - 1)
    is_per = jnp.asarray(repertoire.periodic, bool)[lab0] & ok & ~unknown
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
        tau=jnp.where(ok, tau_f, jnp.nan)[sl], valid=ok[sl], link_s=link_f[sl],
    )  # fmt: skip


def unknown_frames(similarity, link_best, config: SegmentationConfig):
    """[T] bool: frames the best module does not explain (labelled ``unknown``).

    Args:
      similarity: [T] Eq. 2 S of the best module; link_best: [T, N] its per-link terms
        (``SegmentArrays.link_s`` of that module).
    True where ``similarity < config.unknown_similarity`` (nothing similar enough), or where a
    trunk or leg link (:data:`BODY_LINKS`) has ``link_best < config.unknown_link_similarity``
    (a body posture the module does not have); a threshold set to None is not applied. NaN
    input (no vote) gives False.
    """
    out = jnp.zeros(jnp.shape(similarity), bool)
    if config.unknown_similarity is not None:
        out = out | (similarity < config.unknown_similarity)
    if config.unknown_link_similarity is not None:
        body = jnp.asarray(link_best)[..., np.asarray(BODY_LINKS)]
        out = out | jnp.any(body < config.unknown_link_similarity, axis=-1)
    return out


def held_posture_unknown(link_postures, mask, periodic_label, config: SegmentationConfig):
    """[T] bool: frames whose body posture, held over ``config.unknown_window_s``, belongs to no
    module of the repertoire (labelled ``unknown``; window features, not single frames).

    Args:
      link_postures: [T, 11, 3] human link postures (Eq. 1, unit vectors in the hip frame of
        :func:`mjx_imitation.skeleton.robot_frame`, z up); mask: [T] valid frames (0/1 or bool);
      periodic_label: [T] bool, the frame's best module is periodic (walk, waves).
    Two rules, each a masked mean over a centred box of ``unknown_window_s`` (frames at
    ``config.rate_hz``) of a per-frame posture measure (dimensionless, a sine):
      * forearms level (``unknown_forearm_level``): v(t) = max over the two forearms of
        |phi_z|, the sine of the forearm's elevation. True where mean v < the threshold: neither
        forearm hangs nor is raised; both hands are held in front of the body (carrying,
        clapping, holding, rubbing the hands). Every module keeps one forearm hanging or raised
        (v >= 0.92 over all their frames), and so do people standing, walking, bowing, waving.
      * thighs forward (``unknown_thigh_forward``), only where ``periodic_label`` is False:
        u(t) = |horizontal part of (phi_thigh,L + phi_thigh,R) / 2|; True where mean u > the
        threshold: both thighs swung forward together (sitting down, sitting, standing up,
        squatting to pick something up). Not applied to periodic labels: in walking the thighs
        swing in opposite phase and the Kinect's frontal leg tracking leans both forward at times.
    A threshold set to None is not applied. Frames without valid frames in their box: False.
    """
    phi = jnp.asarray(link_postures)
    m = jnp.asarray(mask).astype(phi.dtype)
    out = jnp.zeros(phi.shape[:1], bool)
    if config.unknown_forearm_level is None and config.unknown_thigh_forward is None:
        return out
    width = max(1, int(round(config.unknown_window_s * config.rate_hz)))
    n = _box_sum(m, width)
    has = n > 0
    n = jnp.maximum(n, 1.0)

    def mean(x):  # [T] masked box mean
        return _box_sum(jnp.where(m > 0, x, 0.0), width) / n

    if config.unknown_forearm_level is not None:
        fa = phi[:, np.asarray(FOREARM_LINKS), 2]  # [T, 2] sine of each forearm's elevation
        level = mean(jnp.max(jnp.abs(fa), axis=1))
        out = out | (has & (level < config.unknown_forearm_level))
    if config.unknown_thigh_forward is not None:
        th = jnp.mean(phi[:, np.asarray(THIGH_LINKS), :2], axis=1)  # [T, 2] mean thigh, horizontal
        fwd = mean(jnp.linalg.norm(th, axis=-1))
        out = out | (has & ~jnp.asarray(periodic_label, bool)
                     & (fwd > config.unknown_thigh_forward))
    return out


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
      :class:`SegmentArrays` (per-frame label index into ``repertoire.names`` or
      UNKNOWN_INDEX / NO_VOTE_INDEX, similarity, score and S of every module, period, phase,
      tau, valid, per-link S terms). No minimum-duration rule here.
    """
    return _segment_arrays(link_postures, mask, repertoire, config or SegmentationConfig())
