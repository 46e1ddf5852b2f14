"""Tests of mjx_imitation.similarity (paper Eqs. 2-4) against plain float64 NumPy references.

JAX runs in its default float32; the references loop in float64. Tolerances: 1e-5 absolute
(values are O(1)) for Eq. 2 / Eq. 3 / Eq. 4 grids on random unit vectors, 2e-5 where linear
interpolation at float32 fractional frames is involved. Shapes are kept few so that each jitted
function compiles only a handful of times.
"""

from __future__ import annotations

import math

import jax
import jax.numpy as jnp
import numpy as np
import pytest

from mjx_imitation import similarity as sm
from mjx_imitation.errors import RecordingTooShortError

FS = 30.0  # Hz, KINECT frame rate
T = 150  # frames per window (5 s)
N = 11
PERIOD_KW = dict(frame_rate_hz=FS, min_period_s=0.3, max_period_s=2.5)
TOL = 1e-5


# ----------------------------------------------------------------------------------------------
# float64 NumPy references, written as loops straight from the equations


def ref_similarity(h, r, mask=None):
    """Eq. 2: S = 1/(N T) sum_t sum_i h_i(t).r_i(t), mean over valid frames."""
    tlen, nlinks = h.shape[:2]
    mask = np.ones(tlen) if mask is None else np.asarray(mask, float)
    total, count = 0.0, 0.0
    for t in range(tlen):
        if mask[t] == 0:
            continue
        acc = 0.0
        for i in range(nlinks):
            acc += float(np.dot(h[t, i], r[t, i]))
        total += acc / nlinks
        count += 1
    return total / count


def ref_autocorrelation(phi, max_lag, mask=None, centred=False):
    """Eq. 3, unbiased: each lag averaged over its valid overlapping pairs (t, t + tau)."""
    tlen, nlinks = phi.shape[:2]
    mask = np.ones(tlen) if mask is None else np.asarray(mask, float)
    x = np.array(phi, dtype=np.float64)
    if centred:
        mean = np.zeros((nlinks, 3))
        for t in range(tlen):
            if mask[t]:
                mean += x[t]
        x = x - mean / mask.sum()
    g = np.zeros(max_lag + 1)
    for tau in range(max_lag + 1):
        acc, pairs = 0.0, 0
        for t in range(tlen - tau):
            if mask[t] and mask[t + tau]:
                for i in range(nlinks):
                    acc += float(np.dot(x[t, i], x[t + tau, i]))
                pairs += 1
        g[tau] = acc / (nlinks * pairs)
    return g / g[0] if centred else g


def ref_nlerp(frames, u, length, wrap):
    """Posture at fractional frame u: linear interpolation, renormalised."""
    if wrap:
        u = u % length
        i0 = int(math.floor(u))
        w = u - i0
        i0 %= length
        i1 = (i0 + 1) % length
    else:
        u = min(max(u, 0.0), length - 1)
        i0 = int(math.floor(u))
        w = u - i0
        i1 = min(i0 + 1, length - 1)
    v = (1 - w) * frames[i0] + w * frames[i1]
    return v / np.linalg.norm(v, axis=-1, keepdims=True)


def ref_phase_curve(h, cycle, tau, big_p, fs, num_alpha):
    """Eq. 4 on the grid alpha_k = k P / num_alpha, robot time = t P / tau + alpha."""
    tlen, nlinks = h.shape[:2]
    pf = cycle.shape[0]
    out = np.zeros(num_alpha)
    for k in range(num_alpha):
        alpha = k * big_p / num_alpha
        acc = 0.0
        for t in range(tlen):
            r = ref_nlerp(cycle, (t / fs * big_p / tau + alpha) / big_p * pf, pf, wrap=True)
            for i in range(nlinks):
                acc += float(np.dot(h[t, i], r[i]))
        out[k] = acc / (nlinks * tlen)
    return out


def ref_aligned_grid(h, robot, fs, speeds, offsets):
    tlen, nlinks = h.shape[:2]
    grid = np.zeros((len(speeds), offsets.shape[1]))
    for a, speed in enumerate(speeds):
        for b in range(offsets.shape[1]):
            acc = 0.0
            for t in range(tlen):
                r = ref_nlerp(robot, (offsets[a, b] + speed * t / fs) * fs, len(robot), False)
                for i in range(nlinks):
                    acc += float(np.dot(h[t, i], r[i]))
            grid[a, b] = acc / (nlinks * tlen)
    return grid


# ----------------------------------------------------------------------------------------------
# synthetic link postures


def random_unit(rng, shape):
    v = rng.normal(size=shape + (3,))
    return v / np.linalg.norm(v, axis=-1, keepdims=True)


def swing(theta, plane):
    """Unit vectors at angle theta from straight down, in a vertical plane at azimuth ``plane``."""
    return np.stack(
        [np.sin(theta) * np.cos(plane), np.sin(theta) * np.sin(plane), -np.cos(theta)], axis=-1
    )


def walk_like(t, big_p, half_bump=0.0):
    """[len(t), 11, 3] walking-like postures of stride period big_p (s).

    Limbs swing at the stride frequency (left and right in anti-phase); with ``half_bump`` > 0
    the spine, head and knee links also move at twice the stride frequency with that amplitude,
    which puts a local maximum of the autocorrelation at big_p / 2.
    """
    w = 2 * np.pi * t / big_p
    links = []
    for i in range(N):
        if i < 3:  # spine chain: bob at 2w
            theta = 0.05 * np.sin(w) + half_bump * np.sin(2 * w + 0.3 * i)
            plane = np.pi / 2
        elif i < 7:  # arms: swing at w, opposite sides in anti-phase
            side = 0.0 if i < 5 else np.pi
            theta = 0.35 * np.sin(w + side + 0.2 * (i % 2))
            plane = np.pi / 2
        else:  # legs
            side = 0.0 if i < 9 else np.pi
            knee = i % 2 == 0
            theta = 0.4 * np.sin(w + side + 0.4 * knee)
            if knee:
                theta = theta + half_bump * np.sin(2 * w + side)
            plane = np.pi / 2
        v = swing(theta, plane)
        if i < 3:
            v = -v  # spine points up
        links.append(v)
    return np.stack(links, axis=1)


def add_noise(rng, phi, sigma):
    """Perturb every direction by about ``sigma`` rad (isotropic noise, renormalised)."""
    v = phi + rng.normal(scale=sigma, size=phi.shape)
    return v / np.linalg.norm(v, axis=-1, keepdims=True)


def rotating(t, big_p):
    """Every link rotating in the horizontal plane with period big_p (s)."""
    ang = 2 * np.pi * t / big_p
    v = np.stack([np.cos(ang), np.sin(ang), np.zeros_like(ang)], axis=-1)
    return np.repeat(v[:, None, :], N, axis=1)


def f32(x):
    return jnp.asarray(x, jnp.float32)


TIMES = np.arange(T) / FS


# ----------------------------------------------------------------------------------------------
# Eq. 2


def test_similarity_matches_reference_and_mask():
    rng = np.random.default_rng(0)
    h, r = random_unit(rng, (T, N)), random_unit(rng, (T, N))
    assert abs(float(sm.similarity(f32(h), f32(r))) - ref_similarity(h, r)) < TOL
    mask = np.arange(T) < 97
    got = float(sm.similarity(f32(h), f32(r), f32(mask)))
    assert abs(got - ref_similarity(h, r, mask)) < TOL
    assert abs(got - ref_similarity(h[:97], r[:97])) < TOL
    # bool masks work too, and no valid frame gives NaN
    assert abs(float(sm.similarity(f32(h), f32(r), jnp.asarray(mask))) - got) < TOL
    assert np.isnan(float(sm.similarity(f32(h), f32(r), jnp.zeros(T))))


def test_similarity_identical_and_opposite():
    rng = np.random.default_rng(1)
    h = f32(random_unit(rng, (T, N)))
    assert float(sm.similarity(h, h)) == pytest.approx(1.0, abs=1e-6)
    assert float(sm.similarity(h, -h)) == pytest.approx(-1.0, abs=1e-6)


# ----------------------------------------------------------------------------------------------
# Eq. 3


def test_autocorrelation_matches_reference():
    rng = np.random.default_rng(2)
    phi = random_unit(rng, (T, N))
    mask = np.ones(T)
    mask[[3, 50, 51, 120]] = 0
    mask[140:] = 0
    for m in (None, mask):
        got = sm.autocorrelation(f32(phi), 20, None if m is None else f32(m))
        np.testing.assert_allclose(np.asarray(got), ref_autocorrelation(phi, 20, m), atol=TOL)
        got = sm.centred_autocorrelation(f32(phi), 20, None if m is None else f32(m))
        np.testing.assert_allclose(
            np.asarray(got), ref_autocorrelation(phi, 20, m, centred=True), atol=TOL
        )


def test_standing_still_paper_g_is_one_and_no_period():
    rng = np.random.default_rng(3)
    pose = random_unit(rng, (N,))
    still = np.repeat(pose[None], T, axis=0)
    noisy = add_noise(rng, still, 0.05)
    g = np.asarray(sm.autocorrelation(f32(noisy), 60))
    assert np.all(g > 0.99)  # Eq. 3 as printed: ~1 at every lag
    for phi in (still, noisy):
        res = sm.period(f32(phi), **PERIOD_KW)
        assert np.isnan(float(res.period_s))
        assert float(res.strength) < 0.5
    assert float(sm.period(f32(still), **PERIOD_KW).strength) == 0.0


# ----------------------------------------------------------------------------------------------
# period


@pytest.mark.parametrize("big_p", [0.8, 1.1, 1.73])
def test_period_of_rotating_link_within_one_frame(big_p):
    res = sm.period(f32(rotating(TIMES, big_p)), **PERIOD_KW)
    assert abs(float(res.period_s) - big_p) < 1.0 / FS
    assert float(res.strength) > 0.9


def test_half_period_bump_is_skipped():
    big_p = 1.2
    phi = walk_like(TIMES, big_p, half_bump=0.6)
    # the test is meaningful: the centred autocorrelation has a real local max near P/2
    rho = ref_autocorrelation(phi, 60, centred=True)
    half = int(round(big_p / 2 * FS))
    seg = rho[half - 4 : half + 5]
    k = int(np.argmax(seg)) + half - 4
    assert 0 < k - (half - 4) < 8 and rho[k] > 0.2
    res = sm.period(f32(phi), **PERIOD_KW)
    assert abs(float(res.period_s) - big_p) < 1.0 / FS
    # the naive "first local maximum" (no half-cycle guard) would have returned P/2
    naive = sm.period(f32(phi), harmonic_ratio=0.0, min_strength=0.0, **PERIOD_KW)
    assert abs(float(naive.period_s) - big_p / 2) < 2.0 / FS


def test_pick_period_harmonic_rule_on_synthetic_rho():
    lags = np.arange(91)
    x = 2 * np.pi * lags / 36.0  # P = 36 frames = 1.2 s
    rho = (np.cos(x) + 1.5 * np.cos(2 * x)) / 2.5  # rho(P/2) = 0.2, rho(P) = 1
    res = sm.pick_period(f32(rho), **PERIOD_KW)
    assert float(res.period_s) == pytest.approx(1.2, abs=0.5 / FS)
    assert float(res.strength) == pytest.approx(1.0, abs=1e-3)
    res = sm.pick_period(f32(rho), harmonic_ratio=0.0, min_strength=0.0, **PERIOD_KW)
    assert float(res.period_s) == pytest.approx(0.6, abs=0.5 / FS)


@pytest.mark.parametrize("seed", [4, 5, 6])
def test_period_with_noise_within_5_percent(seed):
    rng = np.random.default_rng(seed)
    big_p = 1.05
    phi = add_noise(rng, walk_like(TIMES, big_p, half_bump=0.3), 0.05)
    res = sm.period(f32(phi), **PERIOD_KW)
    assert abs(float(res.period_s) - big_p) < 0.05 * big_p
    assert float(res.strength) > 0.5


def test_period_random_noise_is_not_periodic():
    rng = np.random.default_rng(7)
    res = sm.period(f32(random_unit(rng, (T, N))), **PERIOD_KW)
    assert np.isnan(float(res.period_s))


def test_period_mask_equals_unpadded_and_too_short_raises():
    big_p = 1.1
    phi = walk_like(TIMES, big_p, half_bump=0.2)
    padded = np.concatenate([phi, random_unit(np.random.default_rng(8), (50, N))])
    mask = np.arange(T + 50) < T
    a = sm.period(f32(phi), **PERIOD_KW)
    b = sm.period(f32(padded), f32(mask), **PERIOD_KW)
    assert float(b.period_s) == pytest.approx(float(a.period_s), abs=1e-4)
    assert float(b.strength) == pytest.approx(float(a.strength), abs=1e-4)
    with pytest.raises(RecordingTooShortError):
        sm.period(f32(phi[:12]), **PERIOD_KW)


# ----------------------------------------------------------------------------------------------
# Eq. 4


def robot_cycle(pf, big_p, seed=0):
    """One closed robot cycle of pf frames (frame k at time k P / pf)."""
    s = np.arange(pf) * big_p / pf
    phi = walk_like(s, big_p, half_bump=0.2)
    rng = np.random.default_rng(seed)
    return add_noise(rng, phi, 0.02)  # arbitrary but still periodic in k


def test_phase_curve_matches_reference():
    rng = np.random.default_rng(9)
    h = random_unit(rng, (40, N))
    cyc = random_unit(rng, (23, N))
    got = sm.phase(f32(h), f32(cyc), 0.9, 1.3, FS, 16)
    want = ref_phase_curve(h, cyc, 0.9, 1.3, FS, 16)
    np.testing.assert_allclose(np.asarray(got.s_alpha), want, atol=2e-5)
    np.testing.assert_allclose(np.asarray(got.alpha_grid_s), np.arange(16) * 1.3 / 16, atol=1e-6)


def test_phase_of_shifted_copy_is_exact():
    pf, big_p, shift = 40, 1.2, 7
    cyc = robot_cycle(pf, big_p)
    human = cyc[(np.arange(T) + shift) % pf]  # human = robot advanced by 7 frames
    res = sm.phase(f32(human), f32(cyc), big_p, big_p, pf / big_p, pf)
    assert float(res.alpha_frac) == pytest.approx(shift / pf, abs=1e-3)
    assert float(res.alpha_s) == pytest.approx(shift * big_p / pf, abs=1e-3)
    assert float(res.s_max) == pytest.approx(1.0, abs=1e-5)


@pytest.mark.parametrize("alpha_frac", [0.0, 0.35, 0.93])
def test_phase_time_warped(alpha_frac):
    # robot cycle P = 1.2 s, human walks faster (tau = 1.0 s): h(t) = r(t P / tau + alpha)
    big_p, tau = 1.2, 1.0
    cyc = walk_like(np.arange(40) * big_p / 40, big_p, half_bump=0.2)
    t = np.arange(90) / FS
    human = walk_like(t * big_p / tau + alpha_frac * big_p, big_p, half_bump=0.2)
    res = sm.phase(f32(human), f32(cyc), tau, big_p, FS, 32)
    err = (float(res.alpha_frac) - alpha_frac + 0.5) % 1.0 - 0.5
    assert abs(err) < 0.5 / 32
    assert 0.0 <= float(res.alpha_frac) < 1.0
    assert float(res.s_max) > 0.999
    # warp_cycle + Eq. 2 reproduce the similarity at the phase
    warped = sm.warp_cycle(f32(cyc), 90, tau, big_p, FS, alpha_frac * big_p)
    assert float(sm.similarity(f32(human), warped)) > 0.999


# ----------------------------------------------------------------------------------------------
# non-periodic motions


def bow(s):
    """Robot bow: the spine chain pitches forward by up to 1 rad over 2 s, raised-cosine."""
    amount = np.where((s > 0) & (s < 2.0), 0.5 - 0.5 * np.cos(2 * np.pi * s / 2.0), 0.0)
    phi = walk_like(np.zeros_like(s), 1.0)  # neutral pose
    for i in range(3):
        a = amount * (1 + 0.2 * i)
        phi[:, i] = np.stack([np.zeros_like(a), np.sin(a), np.cos(a)], axis=-1)  # forward pitch
    return phi


def test_aligned_similarity_matches_reference_grid():
    rng = np.random.default_rng(10)
    h = random_unit(rng, (30, N))
    robot = random_unit(rng, (25, N))
    got = sm.aligned_similarity(f32(h), f32(robot), frame_rate_hz=FS, num_speeds=3, num_offsets=5)
    want = ref_aligned_grid(h, robot, FS, np.asarray(got.speeds), np.asarray(got.offsets_s))
    np.testing.assert_allclose(np.asarray(got.s_grid), want, atol=2e-5)
    assert float(got.similarity) == pytest.approx(want.max(), abs=2e-5)


def test_aligned_similarity_finds_speed_and_offset():
    robot = bow(np.arange(60) / FS)  # 2 s bow at 30 Hz
    speed = 2.0**-0.25  # on the default 9-speed grid over [0.5, 2]
    t = np.arange(90) / FS
    start = 0.25
    human = bow(speed * (t - start))  # slower bow, starting 0.25 s into the window
    res = sm.aligned_similarity(f32(human), f32(robot), frame_rate_hz=FS)
    assert float(res.speed) == pytest.approx(speed, rel=1e-5)
    step = float(res.offsets_s[0, 1] - res.offsets_s[0, 0])
    assert abs(float(res.offset_s) - (-speed * start)) <= step
    assert float(res.similarity) > 0.995
    # it beats comparing at one fixed speed and offset (held ends)
    fixed = sm.similarity(f32(human), f32(np.concatenate([robot, np.repeat(robot[-1:], 30, 0)])))
    assert float(res.similarity) > float(fixed) + 0.01


# ----------------------------------------------------------------------------------------------
# vmap and jit


def test_vmap_windows_and_repertoire():
    rng = np.random.default_rng(11)
    periods = [0.8, 1.0, 1.25, 1.5]
    windows = np.stack([add_noise(rng, walk_like(TIMES, p, 0.2), 0.02) for p in periods])
    batch = jax.vmap(lambda w: sm.period(w, **PERIOD_KW))(f32(windows))
    for b, p in enumerate(periods):
        single = sm.period(f32(windows[b]), **PERIOD_KW)
        assert float(batch.period_s[b]) == pytest.approx(float(single.period_s), abs=1e-4)
        assert abs(float(batch.period_s[b]) - p) < 1.0 / FS
    sims = jax.vmap(sm.similarity, in_axes=(0, None))(f32(windows), f32(windows[1]))
    assert sims.shape == (4,) and float(sims[1]) == pytest.approx(1.0, abs=1e-6)

    # a repertoire of robot cycles of different lengths, padded to one array
    lengths = [40, 36, 30]
    big_ps = [1.2, 1.0, 0.9]
    cycles = np.zeros((3, 40, N, 3))
    for m, (pf, big_p) in enumerate(zip(lengths, big_ps)):
        cycles[m, :pf] = robot_cycle(pf, big_p, seed=m)
    human = f32(windows[1][:90])
    batched = jax.vmap(
        lambda c, p, n: sm.phase(human, c, 1.0, p, FS, 32, cycle_frames=n)
    )(f32(cycles), f32(big_ps), jnp.asarray(lengths))
    for m in (0, 2):  # unpadded, and the most padded (one compile per shape)
        single = sm.phase(human, f32(cycles[m, : lengths[m]]), 1.0, big_ps[m], FS, 32)
        np.testing.assert_allclose(batched.s_alpha[m], single.s_alpha, atol=1e-5)
        assert float(batched.alpha_s[m]) == pytest.approx(float(single.alpha_s), abs=1e-4)

    # non-periodic repertoire: motions of different lengths padded to one array
    motions = np.zeros((3, 60, N, 3))
    mlen = [60, 45, 50]
    for m, n in enumerate(mlen):
        motions[m, :n] = bow(np.arange(n) / FS * 60 / n)
    human = f32(bow(np.arange(90) / FS - 0.3))
    al = jax.vmap(lambda r, n: sm.aligned_similarity(human, r, frame_rate_hz=FS, robot_length=n))(
        f32(motions), jnp.asarray(mlen)
    )
    for m in (0, 1):
        single = sm.aligned_similarity(human, f32(motions[m, : mlen[m]]), frame_rate_hz=FS)
        np.testing.assert_allclose(al.s_grid[m], single.s_grid, atol=1e-5)
        assert float(al.similarity[m]) == pytest.approx(float(single.similarity), abs=1e-5)


def test_float32_under_jit():
    phi = f32(rotating(TIMES, 1.1))
    assert phi.dtype == jnp.float32

    @jax.jit
    def pipeline(x):
        per = sm.period(x, **PERIOD_KW)
        ph = sm.phase(x, x[:33], per.period_s, 1.1, FS, 33)  # traced period into Eq. 4
        return per, ph

    per, ph = pipeline(phi)
    for leaf in jax.tree_util.tree_leaves((per, ph)):
        assert leaf.dtype == jnp.float32
    assert abs(float(per.period_s) - 1.1) < 1.0 / FS
    assert float(ph.s_max) > 0.99
