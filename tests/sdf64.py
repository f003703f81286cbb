"""Float64 NumPy fields of the composition tests, written out on their own (no mitsdf code):
modifiers, the smooth minimum, the new primitives; and the comparison of mitsdf's hits with
the first roots of such a field. Points are (N, 3) arrays."""

import numpy as np

from mitsdf_studies import reference as ref
import drjit as dr

import mitsdf
from mitsdf_studies.rays import to_mi_ray


# ---- modifiers (in the order a shape applies them) -----------------------------------------

def repeat(F, q, s, n=None, reach=1):
    """min over the copies at s c, |c_i| <= n_i, of F(q - s c): brute force over the cells
    within ``reach`` of q's own on each repeated axis (exact for copies up to 1.5 cells wide:
    every copy that can hold q, or be nearest to it, is in reach)."""
    s = np.asarray(s, float)
    axes = [i for i in range(3) if s[i] > 0]
    base = np.zeros_like(q)
    for i in axes:
        base[:, i] = np.round(q[:, i] / s[i])
    out = np.full(len(q), np.inf)
    offsets = np.stack(np.meshgrid(*[np.arange(-reach, reach + 1)] * len(axes),
                                   indexing="ij"), -1).reshape(-1, len(axes))
    for off in offsets:
        c = base.copy()
        for k, i in enumerate(axes):
            c[:, i] += off[k]
            if n is not None:
                c[:, i] = np.clip(c[:, i], -n[i], n[i])
        out = np.minimum(out, F(q - c * s))
    return out


# The modifiers' maps, the smooth minimum, the folds and the local frame are the float64
# references of mitsdf_studies.reference (written from the docstrings' formulas).
elongate, twist, bend, smin, local = (ref.elongate64, ref.twist64, ref.bend64, ref.smin64,
                                      ref.local64)


def union(values, k=0.0):
    return ref.fold64("union", values, k)


def intersection(values, k=0.0):
    return ref.fold64("intersection", values, k)


def difference(values, k=0.0):
    return ref.fold64("difference", values, k)


# ---- primitives beyond mitsdf_studies.reference ------------------------------------------------

def capsule(q, a, b, r):
    a, b = np.asarray(a, float), np.asarray(b, float)
    pa, ba = q - a, b - a
    h = np.clip(pa @ ba / (ba @ ba), 0, 1)
    return np.linalg.norm(pa - h[:, None] * ba, axis=1) - r


def cylinder(q, r, h):
    d = np.stack([np.hypot(q[:, 0], q[:, 2]) - r, np.abs(q[:, 1]) - h], 1)
    return np.minimum(d.max(1), 0) + np.linalg.norm(np.maximum(d, 0), axis=1)


def octahedron(q, s):
    """Exact distance to |x| + |y| + |z| = s, by projection onto the faces, edges and vertices
    of the first octant (brute force over the candidate closest points)."""
    p = np.abs(q)
    m = p.sum(1) - s
    # Closest point on the face plane, clipped to the triangle by exhaustive candidates.
    cands = []
    face = p - (m / 3)[:, None]
    cands.append(face)
    e = np.eye(3)
    for i in range(3):
        for j in range(i + 1, 3):      # edge between vertices s e_i and s e_j
            a, b = s * e[i], s * e[j]
            t = np.clip((p - a) @ (b - a) / ((b - a) @ (b - a)), 0, 1)
            cands.append(a + t[:, None] * (b - a))
    best = np.full(len(q), np.inf)
    for c in cands:
        ok = np.all(c >= -1e-12, axis=1)
        best = np.where(ok, np.minimum(best, np.linalg.norm(p - c, axis=1)), best)
    return np.where(m < 0, -np.minimum(best, np.inf), best) * 1.0


def cone(q, h, r1, r2):
    """Capped cone along y, radius r1 at y = -h, r2 at y = +h: exact distance in the (radial,
    y) half-plane (distance to the trapezoid's boundary, signed)."""
    x, y = np.hypot(q[:, 0], q[:, 2]), q[:, 1]
    P = np.stack([x, y], 1)
    segs = [((0.0, -h), (r1, -h)), ((r1, -h), (r2, h)), ((r2, h), (0.0, h))]
    d = np.full(len(q), np.inf)
    for a, b in segs:
        a, b = np.array(a), np.array(b)
        t = np.clip((P - a) @ (b - a) / ((b - a) @ (b - a)), 0, 1)
        d = np.minimum(d, np.linalg.norm(P - (a + t[:, None] * (b - a)), axis=1))
    # Inside the trapezoid: |y| <= h and x <= the side's radius at y.
    side = r1 + (r2 - r1) * (y + h) / (2 * h)
    inside = (np.abs(y) <= h) & (x <= side)
    return np.where(inside, -d, d)


# ---- the float64 reference: first roots and robust rays, sampled once ------------------------

def first_root_and_clear(F, o, d, t0, t1, h, lipschitz=1.0, rel=1e-3, stride=16,
                         samples=4_000_000):
    """``ref.march_first_root(F, o, d, t0, t1, h)[0]`` and ``ref.clear_rays(F / lipschitz, o,
    d, t_ref, t1, h, rel, t_start=t0)``, the same values, from one sampling of F on their
    common grid t0 + h i, F evaluated only where the answer can depend on it.

    g = F / lipschitz is 1-Lipschitz (the premise of ``clear_rays``' h / 2 margin). F is first
    evaluated every ``stride`` samples; where |g| > H / 2 + M there (H = stride h the coarse
    spacing, M = rel t_max + h / 2 the largest margin either test compares with), every fine
    sample within H / 2 has |g| > M and the same sign: no sign change, no local minimum below
    a margin, a "deep" sample wherever g < 0, so any value of that sign beyond M gives both
    functions the same answers (g -+ H / 2 stands in). F is evaluated at the other samples."""
    n = len(o)
    k_march = int(np.ceil((t1 - t0) / h)) + 1
    ts = np.arange(t0, t1 + h, h)
    if len(ts) < k_march:
        ts = t0 + h * np.arange(k_march)
    k_clear = len(np.arange(t0, t1 + h, h))
    K = len(ts)
    half = stride // 2
    coarse = np.arange(0, K, stride)
    M = rel * ts[-1] + h / 2
    t_hit = np.full(n, np.inf)
    clear = np.zeros(n, bool)
    chunk = max(1, samples // K)
    for s in range(0, n, chunk):
        sl = slice(s, min(n, s + chunk))
        oo, dd = o[sl], d[sl]
        m = len(oo)
        pc = oo[:, None, :] + ts[coarse][None, :, None] * dd[:, None, :]
        gc = F(pc.reshape(-1, 3)).reshape(m, len(coarse)) / lipschitz
        # Each fine sample's coarse sample: the nearest (within H / 2).
        near = np.minimum((np.arange(K) + half) // stride, len(coarse) - 1)
        gn = gc[:, near]
        skip = (np.abs(gn) > (stride / 2) * h + M) & (np.abs(np.arange(K) - coarse[near]) <= half)
        g = np.where(gn > 0, gn - (stride / 2) * h, gn + (stride / 2) * h)
        need = ~skip
        need[:, coarse] = False
        g[:, coarse] = gc
        ri, ti = np.nonzero(need)
        if len(ri):
            g[ri, ti] = F(oo[ri] + ts[ti][:, None] * dd[ri]) / lipschitz
        # march_first_root
        f = np.where(ts[None, :k_march] <= t1, g[:, :k_march], np.inf)
        neg = (f[:, 1:] <= 0) & (f[:, :-1] > 0)
        has = neg.any(1)
        j = np.argmax(neg, 1)
        lo = ts[j]
        hi = lo + h
        for _ in range(60):
            mid = 0.5 * (lo + hi)
            pos = F(oo + mid[:, None] * dd) > 0
            lo, hi = np.where(pos, mid, lo), np.where(pos, hi, mid)
        tr = np.where(has, 0.5 * (lo + hi), np.inf)
        t_hit[sl] = tr
        # clear_rays
        fc, tc = g[:, :k_clear], ts[None, :k_clear]
        margin = rel * tc + h / 2
        miss_clear = np.all(fc > margin, axis=1)
        local_min = np.zeros_like(fc, bool)
        local_min[:, 1:-1] = (fc[:, 1:-1] <= fc[:, :-2]) & (fc[:, 1:-1] <= fc[:, 2:])
        graze = np.any(local_min & (tc < tr[:, None]) & (fc < margin), axis=1)
        deep = np.any((tc >= tr[:, None]) & (fc < -(rel * tr[:, None] + h / 2)), axis=1)
        clear[sl] = np.where(np.isfinite(tr), ~graze & deep, miss_clear)
    return t_hit, clear


# ---- the comparison -----------------------------------------------------------------------------

def compare_hits(scene, F, target, spread, distance, n=1500, seed=1, h=3e-3, lipschitz=1.0,
                 t_range=None, rays=None):
    """mitsdf's hits of ``scene`` against the first roots of the float64 field ``F`` (world),
    on rays robust to a 1e-3 t move of the surface (judged on F / ``lipschitz``, a lower bound
    of the distance). Returns a dict: p99 |dt| / t, hit/miss disagreement, rays compared, NaN
    count, hits whose normal faces along the ray. ``t_range``: the span of t both trace (default:
    the span around the target's ball), the rays' maxt its end; ``rays``: (o, d) instead of
    rays at the target."""
    rng = np.random.default_rng(seed)
    o, d = rays or ref.rays_at(rng, n, np.asarray(target, float), spread, distance)
    t0, t1 = t_range or (max(distance - spread - 0.5, 0.0), distance + spread + 0.5)
    t_ref, robust = first_root_and_clear(F, o, d, t0, t1, h, lipschitz)
    ray = to_mi_ray(o, d)
    ray.maxt = t1
    si = mitsdf.ray_intersect(scene, ray)
    t = np.array(dr.select(si.is_valid(), si.t, dr.inf), np.float64)
    nrm = np.stack([np.array(c, np.float64) for c in (si.n.x, si.n.y, si.n.z)], 1)
    both = robust & np.isfinite(t) & np.isfinite(t_ref)
    disagree = robust & (np.isfinite(t) != np.isfinite(t_ref))
    rel = np.abs(t[both] - t_ref[both]) / t_ref[both]
    hit = np.isfinite(t)
    return {"p99": float(np.percentile(rel, 99)) if both.any() else 0.0,
            "disagree": float(disagree.sum() / max(robust.sum(), 1)),
            "both": int(both.sum()), "robust": int(robust.sum()),
            "nan": int(np.isnan(t).sum() + np.isnan(nrm[hit]).sum()),
            "along": int((np.sum(nrm[hit] * d[hit], 1) >= 0).sum())}


def assert_matches(result, min_both=300):
    assert result["both"] >= min_both, result
    assert result["p99"] <= 1e-4, result
    assert result["disagree"] <= 1e-3, result
    assert result["nan"] == 0 and result["along"] == 0, result


def rays_down(n, height=2.0, half=3.0, spread=1.5, seed=2):
    """Rays from the plane y = height over [-half, half]^2, going down at random slopes: into
    an infinite field from outside it."""
    rng = np.random.default_rng(seed)
    o = np.stack([rng.uniform(-half, half, n), np.full(n, height), rng.uniform(-half, half, n)], 1)
    return o, ref.unit(np.stack([rng.uniform(-spread, spread, n), -np.ones(n),
                                 rng.uniform(-spread, spread, n)], 1))
