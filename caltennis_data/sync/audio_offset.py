"""Audio-based offsets (model independent): ball-hit transients heard by every camera.

Three steps:

1. **Coarse pair offset**: GCC-PHAT (generalized cross-correlation with phase transform,
   Knapp & Carter 1976, IEEE TASSP 24(4)) of the cameras' *onset envelopes* (1 kHz rate: energy
   rise of the high-passed signal), restricted to the search range, parabolic peak.
2. **Hit arrivals**: hits are detected as peaks of the reference camera's onset envelope; each hit's
   arrival in every other camera is refined to a fraction of a sample by normalized
   cross-correlation of the high-passed waveforms in a short window around the coarse prediction (the same impact sound reaches every
   microphone, delayed and attenuated).
3. **Travel-time correction** (:func:`solve_hits`): a hit at session time ``T_h`` and court position
   ``p_h`` reaches camera ``c`` (microphone at the calibrated camera centre ``C_c``) at PTS
   ``tau_ch`` with ``tau_ch + offset_c = T_h + |p_h - C_c| / 343``. With >= 4 calibrated cameras
   the hit positions are unknowns of a robust joint least-squares fit (TDOA multilateration);
   otherwise each hit is placed at ``APPROX_HIT_POSITION`` (court centre, 1 m up) or, if given, at
   a caller's estimate (e.g. the hitting player's position from poses).
"""

from __future__ import annotations

import hashlib
import logging
from collections import OrderedDict
from dataclasses import dataclass, field
from typing import Mapping

import numpy as np

from caltennis_data.sync.estimate import PairEstimate

__all__ = [
    "SPEED_OF_SOUND",
    "APPROX_HIT_POSITION",
    "ENVELOPE_RATE",
    "onset_envelope",
    "gcc_phat",
    "coarse_audio_offset",
    "detect_hits",
    "hit_arrivals",
    "solve_hits",
    "HitSolution",
    "audio_silence",
]

log = logging.getLogger(__name__)

SPEED_OF_SOUND = 343.0  # m/s, dry air at 20 degC
#: Where a hit is assumed to be when its position cannot be estimated (court frame, m): the centre
#: of the court at racket height. Error of a pair offset from this approximation is at most
#: ``|(|p - C_b| - |p_approx - C_b|) - (|p - C_a| - |p_approx - C_a|)| / 343`` per hit.
APPROX_HIT_POSITION = np.array([0.0, 0.0, 1.0])
ENVELOPE_RATE = 1000  # Hz: 1 ms envelope frames
_HIGHPASS_HZ = 1000.0  # ball hits are broadband clicks; this removes wind, voices and traffic rumble


def audio_silence(samples: np.ndarray) -> float:
    """RMS of the samples (0 = digital silence)."""
    x = np.asarray(samples, dtype=np.float64)
    return float(np.sqrt(np.mean(x**2))) if x.size else 0.0


_CACHE: "OrderedDict[tuple, np.ndarray]" = OrderedDict()
_CACHE_SIZE = 24


def _cached(kind: str, samples: np.ndarray, rate: int, compute):
    """Memo of per-track results (a camera's track is used by every pair it is in).

    Keyed by the array's identity, shape and a strided fingerprint of its values, so a new
    array that reuses a freed id is not mistaken for the old one.
    """
    x = np.asarray(samples)
    flat = x.reshape(-1)
    fp = hashlib.sha1(np.ascontiguousarray(flat[:: max(1, flat.size // 4096)]).tobytes()).hexdigest()
    key = (kind, id(samples), x.shape, int(rate), fp)
    if key in _CACHE:
        _CACHE.move_to_end(key)
        return _CACHE[key]
    value = compute()
    _CACHE[key] = value
    while len(_CACHE) > _CACHE_SIZE:
        _CACHE.popitem(last=False)
    return value


def _mono_highpass(samples: np.ndarray, rate: int) -> np.ndarray:
    return _cached("hp", samples, rate, lambda: _mono_highpass_uncached(samples, rate))


def _mono_highpass_uncached(samples: np.ndarray, rate: int) -> np.ndarray:
    from scipy.signal import butter, sosfilt

    x = np.asarray(samples, dtype=np.float64)
    if x.ndim == 2:
        x = x.mean(axis=1)
    if rate > 2 * _HIGHPASS_HZ * 1.2:
        sos = butter(4, _HIGHPASS_HZ, btype="highpass", fs=rate, output="sos")
        x = sosfilt(sos, x)
    return x


def onset_envelope(samples: np.ndarray, rate: int, *, env_rate: int = ENVELOPE_RATE) -> np.ndarray:
    """Onset strength at ``env_rate`` Hz: half-wave rectified rise of the log energy.

    Args:
        samples: (n,) or (n, channels) audio.
        rate: sample rate (Hz).
        env_rate: envelope rate (Hz).

    Returns:
        (m,) onset strength; frame ``i`` covers samples ``[i*rate/env_rate, (i+1)*rate/env_rate)``.
    """
    return _cached(f"env{env_rate}", samples, rate, lambda: _onset_envelope(samples, rate, env_rate))


def _onset_envelope(samples: np.ndarray, rate: int, env_rate: int) -> np.ndarray:
    x = _mono_highpass(samples, rate)
    hop = rate / env_rate
    m = int(len(x) // hop)
    if m < 2:
        return np.zeros(max(m, 0))
    edges = np.round(np.arange(m + 1) * hop).astype(int)
    c = np.concatenate([[0.0], np.cumsum(x * x)])
    energy = np.diff(c[edges]) / np.diff(edges)
    floor = np.median(energy) + 1e-12
    loge = np.log1p(energy / floor)
    rise = np.diff(loge, prepend=loge[0])
    return np.clip(rise, 0.0, None)


def gcc_phat(x: np.ndarray, y: np.ndarray, lag_range: tuple[int, int], *, eps: float = 1e-3):
    """GCC-PHAT of two signals for integer lags in ``[lo, hi]``.

    ``cc[L]`` is large when ``x[i] ~ y[i - L]`` (x lags y by L samples).

    Returns:
        lags (L,), cc (L,), both as numpy arrays.
    """
    lo, hi = int(lag_range[0]), int(lag_range[1])
    n = len(x) + len(y)
    nfft = 1 << int(np.ceil(np.log2(max(n, 2))))
    X = np.fft.rfft(x, nfft)
    Y = np.fft.rfft(y, nfft)
    R = X * np.conj(Y)
    mag = np.abs(R)
    R = R / (mag + eps * (mag.max() + 1e-30))
    cc = np.fft.irfft(R, nfft)
    lags = np.arange(lo, hi + 1)
    return lags, cc[lags % nfft]


def _disambiguate(
    broad, lags, ib, audio_a, audio_b, margin_s, er, *, max_candidates: int = 4, rel: float = 0.6, max_hits: int = 40
):
    """Among broad-score maxima within ``rel`` of the best, the lag whose hits match best.

    Regular rally rhythm makes alignments one stroke apart score almost alike on onset timing;
    the waveforms of the same hit heard by two microphones match, those of different hits do not.
    Returns (index into lags, number of candidates compared).
    """
    sep = int(2 * margin_s * er)
    order = np.argsort(-broad)
    cands: list[int] = []
    for i in order:
        if broad[i] < rel * broad[ib] or len(cands) >= max_candidates:
            break
        if 0 < i < len(broad) - 1 and not (broad[i] >= broad[i - 1] and broad[i] >= broad[i + 1]):
            continue
        if all(abs(int(i) - c) > sep for c in cands):
            cands.append(int(i))
    if len(cands) <= 1:
        return ib, len(cands)
    (xa, ra, sa), (xb, rb, sb) = audio_a, audio_b
    hits = detect_hits(xa, ra, sa)
    if hits.size == 0:
        return ib, len(cands)
    if hits.size > max_hits:
        hits = hits[np.linspace(0, hits.size - 1, max_hits).round().astype(int)]
    ya, yb = _mono_highpass(xa, ra), _mono_highpass(xb, rb)
    scores = []
    for i in cands:
        d = lags[i] / er + sa - sb
        _, peaks = _match_hits(ya, ra, sa, hits, yb, rb, sb, d, search_halfwidth_s=margin_s)
        scores.append(float(np.sum(np.where(peaks >= 0.5, peaks, 0.0))))
    return cands[int(np.argmax(scores))], len(cands)


def _broad_correlation(x: np.ndarray, y: np.ndarray, lags: np.ndarray, sigma: float) -> np.ndarray:
    """Normalized correlation of Gaussian-smoothed (``sigma`` samples) signals at integer ``lags``."""
    from scipy.ndimage import gaussian_filter1d

    xs = gaussian_filter1d(np.asarray(x, float), sigma)
    ys = gaussian_filter1d(np.asarray(y, float), sigma)
    # smoothed signals are band-limited: correlate at a step of sigma/4 samples, then interpolate
    q = max(1, int(sigma // 4))
    xs, ys = xs[::q] - xs[::q].mean(), ys[::q] - ys[::q].mean()
    nfft = 1 << int(np.ceil(np.log2(max(len(xs) + len(ys), 2))))
    cc = np.fft.irfft(np.fft.rfft(xs, nfft) * np.conj(np.fft.rfft(ys, nfft)), nfft)
    lags = np.asarray(lags)
    coarse = np.arange(int(np.floor(lags.min() / q)) - 1, int(np.ceil(lags.max() / q)) + 2)
    vals = cc[coarse % nfft] / (np.linalg.norm(xs) * np.linalg.norm(ys) + 1e-30)
    return np.interp(lags / q, coarse, vals)


def _ncc(long: np.ndarray, short: np.ndarray) -> np.ndarray:
    """Normalized cross-correlation coefficient of ``short`` at every full-overlap position of ``long``."""
    from scipy.signal import fftconvolve

    m = len(short)
    s = short - short.mean()
    num = fftconvolve(long, s[::-1], mode="valid")
    c1 = np.concatenate([[0.0], np.cumsum(long)])
    c2 = np.concatenate([[0.0], np.cumsum(long * long)])
    win_sum = c1[m:] - c1[:-m]
    win_sq = c2[m:] - c2[:-m]
    var = np.maximum(win_sq - win_sum**2 / m, 1e-30)
    return num / np.sqrt(var * np.sum(s * s) + 1e-30)


def _parabolic_peak(cc: np.ndarray, i: int) -> float:
    if 0 < i < len(cc) - 1:
        y0, y1, y2 = cc[i - 1], cc[i], cc[i + 1]
        den = y0 - 2 * y1 + y2
        if den < 0:
            return i + 0.5 * (y0 - y2) / den
    return float(i)


def coarse_audio_offset(
    audio_a: tuple[np.ndarray, int, float],
    audio_b: tuple[np.ndarray, int, float],
    *,
    a: str = "a",
    b: str = "b",
    search_s: tuple[float, float] = (-1.0, 1.0),
    margin_s: float = 0.15,
) -> PairEstimate:
    """Coarse ``offset_b - offset_a`` from onset envelopes (includes the unknown travel-time difference).

    Args:
        audio_a, audio_b: ``(samples, rate, start_s)`` as returned by ``media.read_audio``.
        search_s: range of candidate offsets (s); widened by ``margin_s`` for the sound travel.

    Returns:
        A :class:`PairEstimate` (method ``"audio-coarse"``); its curve is ``1 - cc / max(cc)``
        (lower = better). Confidence from the peak-to-noise ratio of the broad score; 0 with a
        warning for silence or no clear peak.
    """
    (xa, ra, sa), (xb, rb, sb) = audio_a, audio_b
    for cam, x in ((a, xa), (b, xb)):
        if audio_silence(x) < 1e-6:
            return PairEstimate(
                a, b, float("nan"), 0.0, "audio-coarse", warnings=(f"camera {cam}: the audio track is silent",)
            )
    ea, eb = onset_envelope(xa, ra), onset_envelope(xb, rb)
    er = ENVELOPE_RATE
    # d = L / er + start_a - start_b  (see module docstring of estimate.py for the sign)
    lo = int(np.floor((search_s[0] - margin_s - sa + sb) * er))
    hi = int(np.ceil((search_s[1] + margin_s - sa + sb) * er))
    lags, cc = gcc_phat(ea, eb, (lo, hi))
    # Two scales. Rallies are nearly periodic and sound travel splits the true peak into one
    # sub-peak per hit position (tens of ms apart), so the sharp GCC-PHAT peak alone can pick a
    # lag one stroke off. The broad score (plain correlation of envelopes smoothed over the
    # travel-time spread) pools every hit of the true alignment; GCC-PHAT then picks the sharp
    # peak within +-margin of it.
    broad = _broad_correlation(ea, eb, lags, sigma=max(1.0, margin_s * er / 3.0))
    ib = int(np.argmax(broad))
    ib, n_cand = _disambiguate(broad, lags, ib, (xa, ra, sa), (xb, rb, sb), margin_s, er)
    near = np.abs(lags - lags[ib]) <= margin_s * er
    i = int(np.flatnonzero(near)[np.argmax(cc[near])])
    peak = float(cc[i])
    Lf = lags[0] + _parabolic_peak(cc, i)
    d = Lf / er + sa - sb
    d_lags = lags / er + sa - sb
    side = np.abs(lags - lags[ib]) > 2 * margin_s * er
    bpeak = float(broad[ib])
    sidelobe = float(np.max(broad[side])) if side.any() else 0.0
    noise = float(np.std(broad[side])) if side.sum() > 2 else 1.0
    psr = (bpeak - float(np.mean(broad[side]))) / (noise + 1e-12) if side.any() else 0.0
    warnings: list[str] = []
    # Lenient on purpose: the per-hit matching (hit_arrivals) is the real check of an alignment.
    conf = float(np.clip((psr - 2.0) / 6.0, 0.05, 1.0))
    if bpeak <= 0 or psr < 2.5:
        warnings.append(
            f"audio {a}-{b}: no clear correlation peak (peak-to-noise {psr:.1f} < 2.5): "
            "too few ball hits in common, or the cameras share no time window"
        )
        conf = 0.0
    elif sidelobe > 0.7 * bpeak:
        warnings.append(
            f"audio {a}-{b}: a second alignment {1000 * (d_lags[side][np.argmax(broad[side])] - d):+.0f} ms "
            f"away scores {100 * sidelobe / bpeak:.0f}% of the chosen one (regular rally rhythm?)"
            + ("; chosen by matching the hits' waveforms" if n_cand > 1 else "")
        )
        conf *= 0.5
    if ib in (0, len(lags) - 1):
        warnings.append(
            f"audio {a}-{b}: the best alignment is at the edge of the search range "
            f"[{1000 * search_s[0]:+.0f}, {1000 * search_s[1]:+.0f}] ms (+-{1000 * margin_s:.0f} ms "
            "for sound travel): the true offset is probably outside it"
        )
        conf = 0.0
    for w in warnings:
        log.warning(w)
    curve = 1.0 - cc / peak if peak > 0 else np.ones_like(cc)
    return PairEstimate(
        a,
        b,
        float(d) if conf > 0 else float("nan"),
        conf,
        "audio-coarse",
        n_samples=int(min(len(ea), len(eb))),
        lags_s=d_lags,
        curve=curve,
        warnings=tuple(warnings),
    )


def detect_hits(
    samples: np.ndarray, rate: int, start_s: float, *, min_separation_s: float = 0.25, k_mad: float = 12.0
) -> np.ndarray:
    """Onset times (camera PTS, s) of impulsive sounds (ball hits) in one camera's audio.

    A hit is a peak of :func:`onset_envelope` above ``median + k_mad * MAD`` (and at least 2, a 7x
    energy jump within 1 ms), at least ``min_separation_s`` from a stronger one.
    """
    env = onset_envelope(samples, rate)
    key = f"hits{min_separation_s}/{k_mad}/{start_s}"
    return _cached(key, samples, rate, lambda: _detect_hits(env, start_s, min_separation_s, k_mad)).copy()


def _detect_hits(env: np.ndarray, start_s: float, min_separation_s: float, k_mad: float) -> np.ndarray:
    if env.size == 0:
        return np.zeros(0)
    med = float(np.median(env))
    mad = float(np.median(np.abs(env - med))) + 1e-9
    thr = max(med + k_mad * mad, 2.0)  # log-energy rise of 2 = 7x energy jump within 1 ms
    cand = np.flatnonzero((env[1:-1] >= env[:-2]) & (env[1:-1] > env[2:]) & (env[1:-1] > thr)) + 1
    order = cand[np.argsort(-env[cand])]
    sep = int(min_separation_s * ENVELOPE_RATE)
    taken: list[int] = []
    blocked = np.zeros(env.size, bool)
    for i in order:
        if not blocked[i]:
            taken.append(int(i))
            blocked[max(0, i - sep) : i + sep + 1] = True
    idx = np.sort(np.asarray(taken, dtype=int))
    return start_s + idx / ENVELOPE_RATE


def hit_arrivals(
    audios: Mapping[str, tuple[np.ndarray, int, float]],
    coarse: Mapping[str, float],
    ref: str,
    *,
    window_s: tuple[float, float] = (-0.01, 0.05),
    search_halfwidth_s: float = 0.12,
    min_corr: float = 0.5,
) -> tuple[np.ndarray, dict[str, np.ndarray]]:
    """Arrival PTS of each hit detected by ``ref`` in every camera.

    Args:
        audios: camera -> ``(samples, rate, start_s)``.
        coarse: camera -> coarse offset relative to ``ref`` (``offset_c - offset_ref``), s.
        ref: the camera whose hits are used.
        window_s: waveform window around the hit onset in ``ref`` (s).
        search_halfwidth_s: how far from the coarse prediction a hit may arrive in another camera
            (covers travel-time differences: 40 m of path difference = 117 ms).
        min_corr: normalized cross-correlation peak below this = the hit is not heard there (NaN).

    Returns:
        ``(hit_times_ref (H,), {camera: (H,) arrival PTS, NaN where not found})``.
    """
    xr, rr, sr = audios[ref]
    hits = detect_hits(xr, rr, sr)
    mono = {c: (_mono_highpass(x, r), r, s) for c, (x, r, s) in audios.items() if c in coarse or c == ref}
    out: dict[str, np.ndarray] = {ref: hits.copy()}
    yr, _, _ = mono[ref]
    for cam, (y, rate, start) in mono.items():
        if cam == ref:
            continue
        d = coarse[cam]
        arr = np.full(hits.size, np.nan)
        if not np.isfinite(d):
            out[cam] = arr
            continue
        arr, _ = _match_hits(yr, rr, sr, hits, y, rate, start, d, window_s, search_halfwidth_s, min_corr)
        out[cam] = arr
    return hits, out


def _match_hits(yr, rr, sr, hits, y, rate, start, d, window_s=(-0.01, 0.05), search_halfwidth_s=0.12, min_corr=0.5):
    """Arrival PTS in camera y of each ref hit (NaN if not matched) and the NCC peak of each."""
    arr = np.full(hits.size, np.nan)
    peaks = np.zeros(hits.size)
    for h, t in enumerate(hits):
        i0 = int(round((t + window_s[0] - sr) * rr))
        i1 = int(round((t + window_s[1] - sr) * rr))
        if i0 < 0 or i1 > len(yr):
            continue
        seg_r = yr[i0:i1]
        # predicted start of the same window in this camera's clock: t_cam = t_ref - d
        c0 = t + window_s[0] - d - search_halfwidth_s
        j0 = int(round((c0 - start) * rate))
        j1 = j0 + int(round((window_s[1] - window_s[0] + 2 * search_halfwidth_s) * rate))
        if rate != rr:  # resample the reference window to this camera's rate
            from scipy.signal import resample

            seg_r = resample(seg_r, int(round(len(seg_r) * rate / rr)))
        # A search window that runs past either end of this camera's audio is cut to what exists
        # (a hit just after one camera started is still heard); too short a rest = not heard.
        j0, j1 = max(j0, 0), min(j1, len(y))
        if j1 - j0 < len(seg_r) + 2:
            continue
        seg_c = y[j0:j1]
        # seg_c[k] ~ seg_r[k - L]: the hit window starts L samples into seg_c
        cc = _ncc(seg_c, seg_r)
        k = int(np.argmax(cc))
        peaks[h] = cc[k]
        if cc[k] < min_corr:
            continue
        L = _parabolic_peak(cc, k)
        arr[h] = start + (j0 + L) / rate - window_s[0]
    return arr, peaks


@dataclass(frozen=True)
class HitSolution:
    """Result of :func:`solve_hits`.

    Attributes:
        offsets_s: camera -> ``offset_c - offset_ref`` (s).
        drift_ppm: camera -> clock drift relative to ref (ppm), 0 when not fitted.
        positions: (H, 3) hit positions used (estimated or assumed), court frame.
        hit_times_s: (H,) hit session times.
        residuals_s: camera -> (H,) arrival residuals (s), NaN where the hit was not heard.
        method: ``"audio-tdoa"`` (positions estimated), ``"audio-approx"`` (assumed positions),
            ``"audio-uncorrected"`` (no camera positions: no travel-time correction).
        n_hits: camera -> number of hits used.
    """

    offsets_s: dict[str, float]
    drift_ppm: dict[str, float]
    positions: np.ndarray
    hit_times_s: np.ndarray
    residuals_s: dict[str, np.ndarray]
    method: str
    n_hits: dict[str, int] = field(default_factory=dict)


def _huber_fit(X: np.ndarray, y: np.ndarray, scale: float, iters: int = 20) -> tuple[np.ndarray, np.ndarray]:
    """IRLS Huber regression; returns (coefficients, weights)."""
    w = np.ones(len(y))
    beta = np.linalg.lstsq(X, y, rcond=None)[0]
    for _ in range(iters):
        r = y - X @ beta
        w = np.where(np.abs(r) <= scale, 1.0, scale / np.maximum(np.abs(r), 1e-15))
        sw = np.sqrt(w)
        beta = np.linalg.lstsq(X * sw[:, None], y * sw, rcond=None)[0]
    return beta, w


def solve_hits(
    arrivals: Mapping[str, np.ndarray],
    ref: str,
    *,
    mic_positions: Mapping[str, np.ndarray] | None = None,
    hit_positions: np.ndarray | None = None,
    fit_drift: bool = False,
    hit_height_m: float = 1.0,
    min_hits: int = 3,
) -> HitSolution:
    """Per-camera offsets (relative to ``ref``) from hit arrival times, travel-time corrected.

    Args:
        arrivals: camera -> (H,) arrival PTS of each hit (NaN = not heard), as from :func:`hit_arrivals`.
        ref: reference camera (offset 0).
        mic_positions: camera -> (3,) microphone position in the court frame (camera centre);
            None = no correction.
        hit_positions: (H, 3) known/estimated hit positions; None = estimate them (>= 4 cameras
            with positions) or assume :data:`APPROX_HIT_POSITION`.
        fit_drift: also fit a linear clock drift per camera (long recordings).
        hit_height_m: hit height used when positions are estimated from TDOA (x, y free).
        min_hits: fewest hits a camera needs to get an offset.
    """
    cams = [c for c in arrivals if c != ref]
    tau = {c: np.asarray(v, float) for c, v in arrivals.items()}
    H = tau[ref].size
    n_hits = {c: int(np.isfinite(tau[c]).sum()) for c in arrivals}
    usable = [c for c in cams if n_hits[c] >= min_hits]
    all_cams = [ref] + usable
    if mic_positions is not None and all(c in mic_positions for c in all_cams):
        C = {c: np.asarray(mic_positions[c], float) for c in all_cams}
    else:
        C = None
    if C is None:
        method, pos = "audio-uncorrected", None
    elif hit_positions is not None:
        method, pos = "audio-approx", np.asarray(hit_positions, float)
    elif len(all_cams) >= 4:
        method, pos = "audio-tdoa", None
    else:
        method, pos = "audio-approx", np.tile(APPROX_HIT_POSITION, (H, 1))

    # With true/estimated positions the per-hit offsets agree to a fraction of a ms: a tight Huber
    # threshold rejects bad hits. Without them each hit carries its own unknown travel-time
    # difference, bimodal between the two ends of the court; rallies alternate ends, so the
    # (outlier-trimmed) mean cancels most of it where the median would follow one end.
    robust_scale = 0.002 if method == "audio-tdoa" or hit_positions is not None else 0.1
    if method != "audio-tdoa":
        offs, drifts = _per_camera_offsets(tau, ref, usable, C, pos, fit_drift, robust_scale)
    else:
        offs, drifts, pos = _tdoa_offsets(tau, ref, usable, C, fit_drift, hit_height_m, robust_scale)
    T, residuals = _hit_times_and_residuals(tau, all_cams, offs, drifts, C, pos)
    for c in cams:
        if c not in usable:
            offs[c] = float("nan")
            drifts[c] = 0.0
            residuals[c] = np.full(H, np.nan)
    offs[ref], drifts[ref] = 0.0, 0.0
    return HitSolution(offs, drifts, np.zeros((H, 3)) if pos is None else pos, T, residuals, method, n_hits)


def _travel_s(C: dict[str, np.ndarray] | None, c: str, p: np.ndarray | None, H: int) -> np.ndarray:
    """(H,) sound travel times (s) from hit positions ``p`` to camera ``c``; 0 without positions."""
    return np.zeros(H) if C is None or p is None else np.linalg.norm(p - C[c], axis=1) / SPEED_OF_SOUND


def _per_camera_offsets(tau, ref, usable, C, p, fit_drift, robust_scale) -> tuple[dict, dict]:
    """Closed-form robust fit per camera with fixed hit positions ``p``.

    ``off_c = T_h + travel_ch - tau_ch`` with ``T_h = tau_ref,h + travel_ref,h`` (ref offset 0);
    with drift ``off_c + k_c * tau_ch``. Returns (offsets, drifts) of ``usable``."""
    H = tau[ref].size
    offs, drifts = {}, {}
    for c in usable:
        # per-hit pair offset: (tau_ref - tau_c) + (travel_c - travel_ref) = off_c + k_c * tau_c
        y = (tau[ref] - tau[c]) + (_travel_s(C, c, p, H) - _travel_s(C, ref, p, H))
        ok = np.isfinite(y)
        X = np.ones((ok.sum(), 1)) if not fit_drift else np.stack([np.ones(ok.sum()), tau[c][ok] * 1e-6], 1)
        beta, _ = _huber_fit(X, y[ok], robust_scale)
        offs[c] = float(beta[0])
        drifts[c] = float(beta[1]) if fit_drift else 0.0
    return offs, drifts


def _tdoa_offsets(tau, ref, usable, C, fit_drift, hit_height_m, robust_scale) -> tuple[dict, dict, np.ndarray]:
    """Joint robust least squares (TDOA multilateration): unknowns are the offsets (+ drifts) and
    each hit's (x, y, T) at ``hit_height_m``. Returns (offsets, drifts, (H, 3) hit positions)."""
    from scipy.optimize import least_squares

    H = tau[ref].size
    all_cams = [ref] + usable
    offs0, drifts0 = _per_camera_offsets(
        tau, ref, usable, C, np.tile(APPROX_HIT_POSITION, (H, 1)), fit_drift, robust_scale
    )
    nc = len(usable)
    nd = nc if fit_drift else 0

    def model(params):
        o = params[:nc]
        k = params[nc : nc + nd] if fit_drift else np.zeros(nc)
        hx = params[nc + nd :].reshape(H, 3)
        p = np.column_stack([hx[:, 0], hx[:, 1], np.full(H, hit_height_m)])
        res = []
        for ci, c in enumerate(all_cams):
            oc = 0.0 if ci == 0 else o[ci - 1]
            kc = 0.0 if ci == 0 else k[ci - 1] * 1e-6
            pred = hx[:, 2] + np.linalg.norm(p - C[c], axis=1) / SPEED_OF_SOUND
            r = tau[c] + oc + kc * tau[c] - pred
            res.append(np.where(np.isfinite(r), r, 0.0))
        return np.concatenate(res)

    init = _initial_hits(tau, ref, all_cams, C, offs0, hit_height_m)
    x0 = np.concatenate([[offs0[c] for c in usable], [drifts0[c] for c in usable] if fit_drift else [], init.ravel()])
    sparsity = _tdoa_sparsity(len(all_cams), H, nc, fit_drift, x0.size)
    sol = least_squares(model, x0, loss="soft_l1", f_scale=0.001, x_scale="jac", jac_sparsity=sparsity, method="trf")
    o = sol.x[:nc]
    offs = {c: float(o[i]) for i, c in enumerate(usable)}
    drifts = {c: float(sol.x[nc + i]) if fit_drift else 0.0 for i, c in enumerate(usable)}
    hx = sol.x[nc + nd :].reshape(H, 3)
    return offs, drifts, np.column_stack([hx[:, 0], hx[:, 1], np.full(H, hit_height_m)])


def _initial_hits(tau, ref, all_cams, C, offs0, hit_height_m) -> np.ndarray:
    """(H, 3) initial (x, y, T) of each hit: a coarse grid search per hit, given approximate offsets."""
    H = tau[ref].size
    gx, gy = np.meshgrid(np.arange(-8, 8.1, 1.0), np.arange(-16, 16.1, 1.0))
    grid = np.column_stack([gx.ravel(), gy.ravel(), np.full(gx.size, hit_height_m)])
    init = np.zeros((H, 3))
    for h in range(H):
        s = np.array([tau[c][h] + (0.0 if c == ref else offs0[c]) for c in all_cams])
        ok = np.isfinite(s)
        if ok.sum() < 3:
            init[h] = [0.0, 0.0, tau[ref][h]]
            continue
        pred = np.stack([np.linalg.norm(grid - C[c], axis=1) / SPEED_OF_SOUND for c in all_cams], 1)
        T = np.median(s[None, ok] - pred[:, ok], axis=1)
        cost = np.abs(s[None, ok] - pred[:, ok] - T[:, None]).sum(1)
        g = int(np.argmin(cost))
        init[h] = [grid[g, 0], grid[g, 1], T[g]]
    return init


def _tdoa_sparsity(n_cams: int, H: int, nc: int, fit_drift: bool, n_params: int):
    """Jacobian sparsity of the joint solve: residual (camera c, hit h) depends on c's offset (and
    drift) and h's (x, y, T) only, which keeps hundreds of hits cheap."""
    from scipy.sparse import lil_matrix

    nd = nc if fit_drift else 0
    sparsity = lil_matrix((n_cams * H, n_params), dtype=np.int8)
    for ci in range(n_cams):
        rows = ci * H + np.arange(H)
        if ci > 0:
            sparsity[rows, ci - 1] = 1
            if fit_drift:
                sparsity[rows, nc + ci - 1] = 1
        for q in range(3):
            sparsity[rows, nc + nd + 3 * np.arange(H) + q] = 1
    return sparsity


def _hit_times_and_residuals(tau, all_cams, offs, drifts, C, pos) -> tuple[np.ndarray, dict[str, np.ndarray]]:
    """(H,) hit session times (median over cameras) and camera -> (H,) residuals, with the final offsets."""
    ref = all_cams[0]
    H = tau[ref].size
    ses = []
    for c in all_cams:
        oc = 0.0 if c == ref else offs[c]
        kc = 0.0 if c == ref else drifts[c] * 1e-6
        ses.append(tau[c] + oc + kc * tau[c] - _travel_s(C, c, pos, H))
    ses = np.stack(ses)
    with np.errstate(all="ignore"):
        T = np.nanmedian(ses, axis=0) if np.isfinite(ses).any() else np.full(H, np.nan)
    return T, {c: ses[i] - T for i, c in enumerate(all_cams)}
