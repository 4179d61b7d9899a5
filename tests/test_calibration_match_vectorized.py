"""The vectorized hypothesis search against straightforward second implementations.

``line_families`` and ``score_cameras`` in :mod:`caltennis_data.calibration.match` are written
for speed (distinct member sets by ``np.unique``, the upright test only where the cheaper tests
passed, projections per coordinate in chunks). The references here are the plain versions: a
dictionary of member sets filled pair by pair, every pair of proposals tested, one ``einsum``
projection. They must agree exactly on random views of the court with clutter lines.
"""

from itertools import combinations

import numpy as np
import pytest

from caltennis_data.calibration.lines import ImageLine
from caltennis_data.calibration.match import (  # the unchanged building blocks
    _cross,
    _vp_misfit_arrays,
    line_families,
    model_line_samples,
    score_cameras,
)
from caltennis_data.geometry.camera import Camera
from caltennis_data.geometry.court import COURT
from caltennis_data.geometry.intrinsics import intrinsics_prior

W, H = 1920, 1080


def reference_line_families(lines, K0, tol_px=None, max_size=6, max_cos=0.35, up_cos=0.75):
    """The plain version: proposals pair by pair, every pair of proposals scored (K x K)."""
    if tol_px is None:
        tol_px = max(1.5, 2.0 * K0[0, 2] / 640)
    sup = np.array([ln.support for ln in lines], float)
    K0inv = np.linalg.inv(K0)
    props = {}
    p0 = np.array([[ln.p0[0], ln.p0[1], 1.0] for ln in lines])
    p1 = np.array([[ln.p1[0], ln.p1[1], 1.0] for ln in lines])
    coeffs = np.stack([ln.coeffs for ln in lines])
    for i, j in combinations(range(len(lines)), 2):
        v = _cross(coeffs[i], coeffs[j])
        same = abs(lines[i].direction @ coeffs[j, :2]) < 1e-4 and abs(coeffs[i, :2] @ p0[j, :2] + coeffs[i, 2]) < 2
        if same or not np.all(np.isfinite(v)) or np.linalg.norm(v) < 1e-15:
            continue
        members = tuple(int(m) for m in np.flatnonzero(_vp_misfit_arrays(p0, p1, v) < tol_px))
        if len(members) >= 2 and members not in props:
            d = K0inv @ v
            props[members] = d / np.linalg.norm(d)
    keys = list(props)
    if not keys:
        return [], []
    vs = np.stack([props[k] for k in keys])
    cosm = np.abs(vs @ vs.T)
    normals = _cross(vs[:, None, :], vs[None, :, :])
    nn = np.linalg.norm(normals, axis=2)
    upright = np.abs(normals[..., 1]) > up_cos * np.maximum(nn, 1e-12)
    msup = np.array([sup[list(k)].sum() for k in keys])
    order = np.argsort(-msup)
    best, best_ab = (list(keys[0]), []), (int(order[0]), -1)
    best_total = -np.inf
    for a in order:  # the first maximum, a then b in the order of decreasing support
        for b in order:
            if a == b or cosm[a, b] > max_cos or not upright[a, b]:
                continue
            only_b = [k for k in keys[b] if k not in keys[a]]
            if len(only_b) < 2:
                continue
            total = msup[a] + sup[only_b].sum()
            if total > best_total:
                best_total, best, best_ab = total, (list(keys[a]), only_b), (int(a), int(b))
    fa, fb = best
    if best_ab[1] >= 0:
        ai = best_ab[0]
        extra_b = [
            bi
            for bi in order
            if bi != ai and cosm[ai, bi] <= max_cos and upright[ai, bi] and len(set(keys[bi]) - set(keys[ai])) >= 2
        ][:3]
        fb = sorted({k for bi in extra_b for k in keys[bi] if k not in keys[ai]} | set(fb), key=lambda k: -sup[k])
    if sup[fb].sum() > sup[fa].sum():
        fa, fb = fb, fa
    return fa[:max_size], fb[: max_size + 1]


def reference_score_cameras(Hs, support, samples):
    """The plain version: one einsum projection of every sample by every homography."""
    h, w_ = support.shape
    P = np.concatenate([samples[:, :2], np.ones((len(samples), 1))], axis=1)
    proj = np.einsum("nij,mj->nmi", Hs, P)
    w = proj[..., 2]
    with np.errstate(divide="ignore", invalid="ignore"):
        u = np.round(proj[..., 0] / w)
        v = np.round(proj[..., 1] / w)
    ok = (w > 1e-9) & (u >= 0) & (u < w_) & (v >= 0) & (v < h)
    ui = np.where(ok, u, 0).astype(np.intp)
    vi = np.where(ok, v, 0).astype(np.intp)
    return np.where(ok, support[vi, ui], 0.0).sum(axis=1)


def _image_line(a: np.ndarray, b: np.ndarray, support: int) -> ImageLine:
    c = np.cross([a[0], a[1], 1.0], [b[0], b[1], 1.0])
    return ImageLine(coeffs=c / np.hypot(c[0], c[1]), p0=np.asarray(a, float), p1=np.asarray(b, float), support=support)


def _random_camera(rng) -> Camera:
    side = rng.choice([-1.0, 1.0])
    pos = [rng.uniform(-12, 12), side * rng.uniform(13, 30), rng.uniform(1.2, 8.0)]
    target = [rng.uniform(-3, 3), rng.uniform(-6, 6), 0.0]
    return Camera.from_look_at(pos, target, rng.uniform(900, 2600), W, H, roll=rng.uniform(-0.05, 0.05))


def _random_lines(rng, cam: Camera) -> list[ImageLine]:
    """The court lines the camera sees (ends jittered by up to a pixel) and random clutter, strongest first."""
    out = []
    for ln in COURT.lines:
        uv, z = cam.project(np.array([ln.start, ln.end], float), return_depth=True)
        if np.all(z > 0) and np.all(np.abs(uv - [W / 2, H / 2]) < [W, H]):
            uv = uv + rng.uniform(-1, 1, uv.shape)
            if np.linalg.norm(uv[1] - uv[0]) > 20:
                out.append(_image_line(uv[0], uv[1], int(rng.integers(100, 3000))))
    for _ in range(int(rng.integers(5, 40))):
        a = rng.uniform([0, 0], [W, H])
        out.append(_image_line(a, a + rng.uniform(-600, 600, 2), int(rng.integers(50, 2000))))
    out.sort(key=lambda ln: -ln.support)
    return out[:36]


@pytest.mark.parametrize("seed", range(8))
def test_line_families_equals_the_plain_version(seed):
    rng = np.random.default_rng(seed)
    cam = _random_camera(rng)
    lines = _random_lines(rng, cam)
    for scale in (0.5, 1.0, 2.0):  # focal windows
        K0 = intrinsics_prior(W, H, 24.0 * scale).K
        assert line_families(lines, K0) == reference_line_families(lines, K0)
        sub = lines[::2]  # a subset, as after the horizon cut
        assert line_families(sub, K0) == reference_line_families(sub, K0)


def test_line_families_finds_families_on_the_random_views():
    """The comparison above is not vacuous: the random views do split into two families."""
    found = 0
    for seed in range(12):
        rng = np.random.default_rng(seed)
        lines = _random_lines(rng, _random_camera(rng))
        fa, fb = line_families(lines, intrinsics_prior(W, H, 24.0).K)
        found += len(fa) >= 2 and len(fb) >= 2
    assert found >= 9


def test_score_cameras_equals_the_plain_version():
    rng = np.random.default_rng(5)
    samples = model_line_samples(COURT)
    Hs = []
    for _ in range(300):
        cam = _random_camera(rng)
        G = cam.K @ np.column_stack([cam.R_w2c[:, 0], cam.R_w2c[:, 1], cam.t_w2c])
        Hs.append(G * (1 + rng.normal(0, 0.02, (3, 3))))  # wrong cameras too, some seeing points behind
    Hs = np.array(Hs)
    support = np.where(rng.random((H, W)) < 0.1, 1.0, -0.5).astype(np.float32)
    ref = reference_score_cameras(Hs, support, samples)
    assert np.array_equal(score_cameras(Hs, support, samples), ref)
    assert np.array_equal(score_cameras(Hs, support, samples, chunk=7), ref)
    assert np.ptp(ref) > 10  # the scores differ between the cameras
