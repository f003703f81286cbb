"""The float64 references of the tests and the studies: closed-form ray intersections, a
dense root-finding marcher, the distortion, the composites' smooth minimum and fold and the
modifiers written out on their own (from the formulas in mitsdf's docstrings), and ray sets.
NumPy only: nothing here imports mitsdf, Mitsuba or Dr.Jit (running mitsdf on these rays is
``mitsdf_studies.rays``).

Every ray here is o + t d with |d| = 1; arrays are (N, 3). A miss is t = inf.
"""

import numpy as np


# ---- ray sets -----------------------------------------------------------------------------

def unit(v):
    return v / np.linalg.norm(v, axis=-1, keepdims=True)


def rays_at(rng, n, target, spread, distance):
    """Rays from random points at ``distance`` from ``target``, aimed at random points of a
    ball of radius ``spread`` around it: a mix of hits, misses and grazing rays."""
    o = target + unit(rng.normal(size=(n, 3))) * distance
    aim = target + unit(rng.normal(size=(n, 3))) * spread * rng.uniform(0, 1, (n, 1)) ** (1 / 3)
    return o, unit(aim - o)


def perpendiculars(d):
    a = np.where(np.abs(d[:, :1]) < 0.9, np.array([[1.0, 0, 0]]), np.array([[0, 1.0, 0]]))
    u = unit(np.cross(d, a))
    return u, np.cross(d, u)


def clear_rays(sdf, o, d, t_ref, t_end, h, rel=1e-3, chunk=2000, t_start=0.0):
    """Rays that clearly hit or clearly miss, judged on ``sdf`` (float64, exact or a lower
    bound of |distance|) sampled every h on [t_start, t_end] (the span that holds the surface):
    - a miss is clear if sdf > rel * t everywhere;
    - a hit is clear if no local minimum of sdf before t_ref comes within rel * t of the
      surface (no near-graze in front of the hit) and the ray then goes deeper than
      rel * t_ref inside.
    Sampling can hide up to h / 2 of a minimum (1-Lipschitz), so that much margin is added."""
    clear = np.zeros(len(o), bool)
    for s in range(0, len(o), chunk):
        sl = slice(s, min(len(o), s + chunk))
        ts = np.arange(t_start, t_end + h, h)[None, :]
        p = o[sl, None, :] + ts[..., None] * d[sl, None, :]
        f = sdf(p.reshape(-1, 3)).reshape(-1, ts.shape[1])
        margin = rel * ts + h / 2
        tr = t_ref[sl, None]
        hit = np.isfinite(t_ref[sl])
        miss_clear = np.all(f > margin, axis=1)
        local_min = np.zeros_like(f, bool)
        local_min[:, 1:-1] = (f[:, 1:-1] <= f[:, :-2]) & (f[:, 1:-1] <= f[:, 2:])
        graze = np.any(local_min & (ts < tr) & (f < margin), axis=1)
        deep = np.any((ts >= tr) & (f < -(rel * tr + h / 2)), axis=1)
        clear[sl] = np.where(hit, ~graze & deep, miss_clear)
    return clear


def sphere_clear(o, d, c, r, rel=1e-3):
    """Rays whose closest approach to the sphere's centre is farther than rel * t from its
    surface: clear hits or clear misses, judged in closed form."""
    oc = c - o
    tc = np.maximum(np.sum(oc * d, 1), 1e-12)
    gap = np.abs(np.linalg.norm(oc - tc[:, None] * d, axis=1) - r)
    return gap > rel * tc


def angle(a, b):
    c = np.clip(np.sum(unit(a) * unit(b), axis=1), -1, 1)
    return np.arccos(c)


# ---- closed forms ----------------------------------------------------------------------------

def _smallest_positive(roots, tmin=1e-9):
    roots = np.where(roots > tmin, roots, np.inf)
    return roots.min(axis=1)


def sphere_t(o, d, c, r):
    oc = o - c
    b = np.sum(oc * d, 1)
    disc = b * b - (np.sum(oc * oc, 1) - r * r)
    s = np.sqrt(np.where(disc >= 0, disc, np.nan))
    t = _smallest_positive(np.stack([-b - s, -b + s], 1))
    return np.where(disc >= 0, t, np.inf)


def box_t(o, d, c, half):
    with np.errstate(divide="ignore", invalid="ignore"):
        inv = 1.0 / d
        ta, tb = (c - half - o) * inv, (c + half - o) * inv
    t0 = np.minimum(ta, tb).max(1)
    t1 = np.maximum(ta, tb).min(1)
    t = np.where(t0 > 0, t0, t1)
    return np.where((t0 <= t1) & (t1 > 0), t, np.inf)


def ellipsoid_t(o, d, c, radii):
    # Unit sphere in scaled space; t is unchanged by the scaling.
    return _quadric_unit_sphere((o - c) / radii, d / radii)


def _quadric_unit_sphere(o, d):
    a = np.sum(d * d, 1)
    b = np.sum(o * d, 1)
    disc = b * b - a * (np.sum(o * o, 1) - 1)
    s = np.sqrt(np.where(disc >= 0, disc, np.nan))
    t = _smallest_positive(np.stack([(-b - s) / a, (-b + s) / a], 1))
    return np.where(disc >= 0, t, np.inf)


def torus_t(o, d, c, R, r):
    """Ring in the xz-plane around y: (|q|^2 + R^2 - r^2)^2 = 4 R^2 (qx^2 + qz^2)."""
    q = o - c
    b = 2 * np.sum(q * d, 1)
    cc = np.sum(q * q, 1) + R * R - r * r
    dxz = d[:, 0] ** 2 + d[:, 2] ** 2
    oxz = q[:, 0] * d[:, 0] + q[:, 2] * d[:, 2]
    qxz = q[:, 0] ** 2 + q[:, 2] ** 2
    coef = np.stack([np.ones_like(b), 2 * b, b * b + 2 * cc - 4 * R * R * dxz,
                     2 * b * cc - 8 * R * R * oxz, cc * cc - 4 * R * R * qxz], 1)
    comp = np.zeros((len(b), 4, 4))
    comp[:, 0, :] = -coef[:, 1:]
    comp[:, 1, 0] = comp[:, 2, 1] = comp[:, 3, 2] = 1
    roots = np.linalg.eigvals(comp)
    real = np.where(np.abs(roots.imag) < 1e-6 * (1 + np.abs(roots.real)), roots.real, np.nan)
    for _ in range(3):  # Newton polish of the real roots on the quartic itself
        f = (((coef[:, :1] * real + coef[:, 1:2]) * real + coef[:, 2:3]) * real + coef[:, 3:4]) * real + coef[:, 4:5]
        df = ((4 * coef[:, :1] * real + 3 * coef[:, 1:2]) * real + 2 * coef[:, 2:3]) * real + coef[:, 3:4]
        real = real - np.where(np.abs(df) > 0, f / np.where(df == 0, 1, df), 0)
    return _smallest_positive(np.nan_to_num(real, nan=-1.0))


def plane_t(o, d, n, offset):
    n = np.asarray(n, float)
    with np.errstate(divide="ignore", invalid="ignore"):
        t = (offset - o @ n) / (d @ n)
    return np.where(t > 0, t, np.inf)


# ---- dense float64 marching of a distorted primitive --------------------------------------

def march_first_root(F, o, d, tmin, tmax, h, samples=8_000_000):
    """First sign change of F(o + t d) from + to - on [tmin, tmax], sampled every h, then
    bisected to float64 precision. Returns t (inf: none) and the minimum sampled F / t.
    Rays go in chunks of about ``samples`` samples (memory only: results do not depend on it)."""
    n = len(o)
    tmin, tmax = np.broadcast_to(tmin, n), np.broadcast_to(tmax, n)
    chunk = max(1, int(samples // (np.ceil((tmax - tmin).max() / h) + 1))) if n else 1
    t_hit = np.full(n, np.inf)
    min_rel = np.full(n, np.inf)
    for s in range(0, n, chunk):
        sl = slice(s, min(n, s + chunk))
        oo, dd, a, b = o[sl], d[sl], tmin[sl], tmax[sl]
        k = int(np.ceil((b - a).max() / h)) + 1
        ts = a[:, None] + h * np.arange(k)[None, :]
        inside_range = ts <= b[:, None]
        p = oo[:, None, :] + ts[..., None] * dd[:, None, :]
        f = F(p.reshape(-1, 3)).reshape(ts.shape)
        f = np.where(inside_range, f, np.inf)
        min_rel[sl] = np.min(f / np.maximum(ts, 1e-12), axis=1)
        neg = (f[:, 1:] <= 0) & (f[:, :-1] > 0)
        has = neg.any(1)
        j = np.argmax(neg, 1)
        lo = ts[np.arange(len(j)), j]
        hi = lo + h
        for _ in range(60):
            mid = 0.5 * (lo + hi)
            fm = F(oo + mid[:, None] * dd)
            pos = fm > 0
            lo, hi = np.where(pos, mid, lo), np.where(pos, hi, mid)
        t_hit[sl] = np.where(has, 0.5 * (lo + hi), np.inf)
    return t_hit, min_rel


def distort(q, alpha, beta, axes="xyz", remap=None):
    """The seed's distortion and remap, written out on its own (float64)."""
    q = q.copy()
    s = beta * np.sin(alpha * q[:, 0]) * np.cos(alpha * q[:, 1]) * np.sin(alpha * q[:, 2])
    idx = ["xyz".index(a) for a in axes]
    for i in idx:
        q[:, i] += s
    if remap is not None:
        g, dl, e = remap
        for i in idx:
            q[:, i] = (q[:, i] + g) / (2 * g) * (e - dl) + dl
    return q


def sdf_sphere64(q, r):
    return np.linalg.norm(q, axis=1) - r


def sdf_box64(q, b):
    d = np.abs(q) - b
    return np.linalg.norm(np.maximum(d, 0), axis=1) + np.minimum(d.max(1), 0)


def sdf_torus64(q, R, r):
    ring = np.hypot(q[:, 0], q[:, 2]) - R
    return np.hypot(ring, q[:, 1]) - r


def gradient64(F, p, h=1e-6):
    e = np.eye(3)
    return np.stack([(F(p + h * e[i]) - F(p - h * e[i])) / (2 * h) for i in range(3)], 1)


# ---- composition and modifiers, written out from their documented formulas -----------------
# (composite.py and modifiers.py's docstrings; none of mitsdf's code.) Fields are functions
# of (n, 3) float64 points; values are float64 (n,) arrays.

def local64(p, matrix=None, center=(0.0, 0.0, 0.0)):
    """A shape's centred local point q = A^-1 (p - t) - c of world (or parent) points p,
    ``matrix`` its 4x4 to_world (None: identity), ``center`` its c."""
    if matrix is not None:
        inv = np.linalg.inv(np.asarray(matrix, np.float64))
        p = p @ inv[:3, :3].T + inv[:3, 3]
    return p - np.asarray(center, np.float64)


def smallest_scale64(matrix):
    """The smallest singular value of a to_world's linear part (None: 1)."""
    if matrix is None:
        return 1.0
    return float(np.linalg.svd(np.asarray(matrix, np.float64)[:3, :3], compute_uv=False).min())


def smin64(a, b, k):
    """Quilez's quadratic smooth minimum: min(a, b) - h^2 / (4 k), h = max(k - |a - b|, 0);
    k = 0: min(a, b)."""
    if k == 0.0:
        return np.minimum(a, b)
    h = np.maximum(k - np.abs(a - b), 0.0)
    return np.minimum(a, b) - h * h / (4.0 * k)


def fold64(op, values, k=0.0):
    """The children's values folded left to right: union smin(a, b), intersection
    -smin(-a, -b), difference -smin(-a, b)."""
    acc = values[0]
    for v in values[1:]:
        if op == "union":
            acc = smin64(acc, v, k)
        elif op == "intersection":
            acc = -smin64(-acc, -v, k)
        elif op == "difference":
            acc = -smin64(-acc, v, k)
        else:
            raise ValueError(op)
    return acc


def elongate64(q, h):
    """q - clamp(q, -h, h)."""
    h = np.asarray(h, np.float64)
    return q - np.clip(q, -h, h)


def twist64(q, k):
    """(x, z) rotated by a = k y."""
    a = k * q[:, 1]
    c, s = np.cos(a), np.sin(a)
    return np.stack([c * q[:, 0] - s * q[:, 2], q[:, 1], s * q[:, 0] + c * q[:, 2]], 1)


def bend64(q, k):
    """(x, y) rotated by a = k x."""
    a = k * q[:, 0]
    c, s = np.cos(a), np.sin(a)
    return np.stack([c * q[:, 0] - s * q[:, 1], s * q[:, 0] + c * q[:, 1], q[:, 2]], 1)


def repeat64(F, q, s, count=None, reach=None, above=0.0):
    """The union (min) of the copies F(q - s c) at the lattice points s c (axes with s_i = 0
    not repeated), |c_i| <= n_i for ``count`` n, else infinite.

    Without ``reach``: every copy (``count`` needed), by brute force: exact. With ``reach``,
    given that F > ``above`` wherever |x| > reach: each copy only where q is within reach of
    it, and the result is min(above, the union): exact wherever the union is at most
    ``above`` (the cost: the copies that can matter there)."""
    s = np.asarray(s, np.float64)
    axes = [i for i in range(3) if s[i] > 0.0]
    if count is not None:
        ranges = [np.arange(-int(count[i]), int(count[i]) + 1) for i in axes]
        base = np.zeros((len(q), len(axes)))
    else:
        ranges = [np.arange(-j, j + 1) for j in
                  (int(np.ceil(reach / s[i] + 0.5)) for i in axes)]
        base = np.stack([np.round(q[:, i] / s[i]) for i in axes], 1)
    out = np.full(len(q), np.inf if reach is None else above, np.float64)
    for offsets in np.stack(np.meshgrid(*ranges, indexing="ij"), -1).reshape(-1, len(axes)):
        x = q.copy()
        for j, i in enumerate(axes):
            x[:, i] -= s[i] * (base[:, j] + offsets[j])
        if reach is None:
            out = np.minimum(out, F(x))
            continue
        near = np.linalg.norm(x, axis=1) <= reach
        if near.any():
            out[near] = np.minimum(out[near], F(x[near]))
    return out
