"""Grazes: rays that come within the hit tolerance of a surface without entering it, and then
cross a surface of the same shape farther on, against float64 references.

A graze must neither be a hit (its normal would face along the ray) nor end the march: the
crossing behind it is the hit. Each ray here is built to skim the surface first: its closest
approach before any crossing is set to 0.3 epsilon t (well inside the tolerance epsilon t, so
the march does reach tolerance there), found and adjusted in float64 by ``skim``. The
rippled floor seen at grazing angles (the seed's sdf_plane with alpha 6) skims ripple crests
by itself, many times per ray.

References: closed forms for the sphere, box and ellipsoid (two instances of each: a convex
shape cannot be crossed behind its own graze), the quartic for the torus, dense root search
for the distorted shapes.
"""

import numpy as np
import pytest

import mitsuba as mi

from mitsdf import TracerSettings
from mitsdf_studies import reference as ref
from mitsdf_studies.rays import hits_and_steps

EPS = TracerSettings().epsilon
SKIM = 0.3          # closest approach of a skimming ray, in hit tolerances (epsilon t)


# ---- float64 helpers ----------------------------------------------------------------------

def samples(F, o, d, t_lo, t_hi, h):
    ts = np.arange(t_lo, t_hi + h, h)
    p = o[:, None, :] + ts[None, :, None] * d[:, None, :]
    return ts, F(p.reshape(-1, 3)).reshape(len(o), len(ts))


def first_minimum(F, o, d, t_lo, t_hi, h):
    """(t, F) of the first local minimum of F along each ray, refined by ternary search, and
    whether it lies before any crossing and has F > 0."""
    ts, f = samples(F, o, d, t_lo, t_hi, h)
    local = np.zeros_like(f, bool)
    local[:, 1:-1] = (f[:, 1:-1] < f[:, :-2]) & (f[:, 1:-1] <= f[:, 2:])
    cross = (f[:, 1:] <= 0) & (f[:, :-1] > 0)
    j = np.argmax(local, 1)
    first_cross = np.where(cross.any(1), np.argmax(cross, 1), len(ts))
    ok = local.any(1) & (j < first_cross) & (f[np.arange(len(o)), j] > 0)
    lo, hi = ts[np.maximum(j - 1, 0)], ts[np.minimum(j + 1, len(ts) - 1)]
    for _ in range(60):
        m1, m2 = lo + (hi - lo) / 3, hi - (hi - lo) / 3
        f1, f2 = F(o + m1[:, None] * d), F(o + m2[:, None] * d)
        lo, hi = np.where(f1 < f2, lo, m1), np.where(f1 < f2, m2, hi)
    tm = 0.5 * (lo + hi)
    return tm, F(o + tm[:, None] * d), ok


def skim(F, o, d, t_lo, t_hi, h, iterations=4):
    """Moves each ray sideways so that its first local minimum of F sits at 0.3 epsilon t in
    distance (F = that times |grad F|). Returns the new origins, the minimum's t and whether
    the ray qualifies (a positive minimum within 10% of its target, before any crossing)."""
    o = o.copy()
    for _ in range(iterations + 1):
        tm, fm, ok = first_minimum(F, o, d, t_lo, t_hi, h)
        p = o + tm[:, None] * d
        g = ref.gradient64(F, p)
        g -= np.sum(g * d, 1, keepdims=True) * d         # across the ray
        gg = np.maximum(np.sum(g * g, 1), 1e-30)
        target = SKIM * EPS * tm * np.sqrt(gg)
        done = ok & (np.abs(fm - target) <= 0.1 * target)
        o += ((target - fm) / gg)[:, None] * g * ~done[:, None]
    return o, tm, done


def robust_first_root(F, o, d, t_lo, t_hi, h, m_rel=1e-5):
    """First sign change of F (bisected), and whether the ray is unambiguous: every positive
    local minimum of F before it stays above m_rel t, and the ray then goes deeper than
    m_rel t inside; for a miss, every local minimum stays above m_rel t. Sampling every h can
    hide about F'' h^2 / 8 of an extremum, far below m_rel t here."""
    t_hit, robust = np.full(len(o), np.inf), np.zeros(len(o), bool)
    chunk = max(1, int(4e6 // (np.ceil((t_hi - t_lo) / h) + 1)))
    for s in range(0, len(o), chunk):
        sl = slice(s, s + chunk)
        ts, f = samples(F, o[sl], d[sl], t_lo, t_hi, h)
        k, idx, m = len(ts), np.arange(len(ts))[None, :], m_rel * ts[None, :]
        cross = (f[:, 1:] <= 0) & (f[:, :-1] > 0)
        has = cross.any(1)
        j = np.where(has, np.argmax(cross, 1), k)
        local = np.zeros_like(f, bool)
        local[:, 1:-1] = (f[:, 1:-1] <= f[:, :-2]) & (f[:, 1:-1] <= f[:, 2:])
        graze = np.any(local & (idx <= j[:, None]) & (np.abs(f) < m), 1) | (f[:, 0] < m[:, 0])
        back = (idx > j[:, None]) & (f > 0)
        end = np.where(back.any(1), np.argmax(back, 1), k)
        deep = np.any((idx > j[:, None]) & (idx < end[:, None]) & (f < -m), 1)
        robust[sl] = ~graze & np.where(has, deep, True)
        lo = ts[np.minimum(j, k - 1)]
        hi = lo + h
        for _ in range(60):
            mid = 0.5 * (lo + hi)
            out = F(o[sl] + mid[:, None] * d[sl]) > 0
            lo, hi = np.where(out, mid, lo), np.where(out, hi, mid)
        t_hit[sl] = np.where(has, 0.5 * (lo + hi), np.inf)
    return t_hit, robust


def trace(shapes, o, d, **settings):
    scene = mi.load_dict({"type": "scene", **{f"s{i}": s for i, s in enumerate(shapes)}})
    return hits_and_steps(scene, o, d, **settings)


def check_hits(o, d, t, n, t_ref, which, rel=1e-4):
    """Every ray in ``which`` hits where the reference crosses, its normal facing the ray."""
    assert which.sum() >= 50, "too few rays qualify"
    hit = np.isfinite(t)
    lost = which & ~hit
    assert lost.sum() == 0, f"{lost.sum()} of {which.sum()} crossings behind a graze lost"
    err = np.abs(t[which] - t_ref[which]) / t_ref[which]
    assert err.max() <= rel, f"|dt|/t up to {err.max():.2e}"
    facing = np.sum(n[hit] * d[hit], 1)
    assert (facing < 0).all(), f"{(facing >= 0).sum()} hits with a normal facing along the ray"


# ---- convex primitives: skim one instance, cross a second one behind it -------------------

CONVEX = {
    "sphere": (lambda c: {"type": "sdf_sphere", "center": c, "radius": 1.0},
               lambda c: {"type": "sdf_sphere", "center": c, "radius": 2.5},
               lambda p, c: ref.sdf_sphere64(p - c, 1.0), lambda p, c: ref.sdf_sphere64(p - c, 2.5),
               lambda o, d, c: ref.sphere_t(o, d, c, 1.0), lambda o, d, c: ref.sphere_t(o, d, c, 2.5)),
    "box": (lambda c: {"type": "sdf_box", "center": c, "half_extents": [1.0, 0.6, 0.8]},
            lambda c: {"type": "sdf_box", "center": c, "half_extents": [2.5, 2.5, 1.0]},
            lambda p, c: ref.sdf_box64(p - c, np.array([1.0, 0.6, 0.8])),
            lambda p, c: ref.sdf_box64(p - c, np.array([2.5, 2.5, 1.0])),
            lambda o, d, c: ref.box_t(o, d, c, np.array([1.0, 0.6, 0.8])),
            lambda o, d, c: ref.box_t(o, d, c, np.array([2.5, 2.5, 1.0]))),
    "ellipsoid": (lambda c: {"type": "sdf_ellipsoid", "center": c, "radii": [1.2, 0.5, 0.8]},
                  lambda c: {"type": "sdf_ellipsoid", "center": c, "radii": [2.5, 2.5, 1.0]},
                  # the implicit (|q / r| - 1) min(r): its zero set is the ellipsoid
                  lambda p, c: (np.linalg.norm((p - c) / [1.2, 0.5, 0.8], axis=1) - 1) * 0.5,
                  lambda p, c: (np.linalg.norm((p - c) / [2.5, 2.5, 1.0], axis=1) - 1) * 1.0,
                  lambda o, d, c: ref.ellipsoid_t(o, d, c, np.array([1.2, 0.5, 0.8])),
                  lambda o, d, c: ref.ellipsoid_t(o, d, c, np.array([2.5, 2.5, 1.0]))),
}


@pytest.mark.parametrize("kind", list(CONVEX))
def test01_convex_skim_then_cross(rng, kind):
    front, back, F_front, F_back, t_front, t_back = CONVEX[kind]
    cf, cb = np.array([0.1, -0.2, 0.0]), np.array([0.0, 0.0, -4.0])
    n = 400
    # Rays from about z = 6 aimed at points just outside the front shape's silhouette.
    o = np.array([0.0, 0.0, 6.0]) + rng.normal(size=(n, 3)) * 0.3
    phi = rng.uniform(0, 2 * np.pi, n)
    probe = cf + np.stack([np.cos(phi), np.sin(phi), np.zeros(n)], 1) * 3.0
    # the silhouette point in that direction: bisect along the ray from the centre outwards
    lo, hi = np.zeros(n), np.ones(n)
    for _ in range(50):
        mid = 0.5 * (lo + hi)
        inside = F_front(cf + mid[:, None] * (probe - cf), cf) < 0
        lo, hi = np.where(inside, mid, lo), np.where(inside, hi, mid)
    d = ref.unit(cf + hi[:, None] * (probe - cf) * 1.02 - o)
    F = lambda p: np.minimum(F_front(p, cf), F_back(p, cb))  # noqa: E731
    o, tm, ok = skim(lambda p: F_front(p, cf), o, d, 2.0, 10.0, 2e-3)
    t_ref = np.minimum(t_front(o, d, cf), t_back(o, d, cb))
    which = ok & np.isfinite(t_back(o, d, cb)) & ~np.isfinite(t_front(o, d, cf)) & (t_ref > tm)
    # Sphere-traced (closed_form off): the march is what skims; the closed forms are
    # checked against the same references in test_closed_forms and test_sphere_vs_analytic.
    t, nn, _ = trace([front(cf.tolist()), back(cb.tolist())], o, d, closed_form=False)
    assert np.all(F(o + tm[:, None] * d)[which] > 0)
    check_hits(o, d, t, nn, t_ref, which)


# ---- the torus: skim the near tube, cross the far one -------------------------------------

def test02_torus_skim_then_cross(rng):
    R, r = 1.0, 0.3
    n = 600
    o = np.stack([rng.uniform(-0.6, 0.6, n), rng.uniform(0.6, 1.0, n), np.full(n, 3.0)], 1)
    # aim over the near tube top (z = +1, y = r) towards the far tube
    phi = rng.uniform(-0.5, 0.5, n)
    over = np.stack([R * np.sin(phi), np.full(n, r + 0.01), R * np.cos(phi)], 1)
    d = ref.unit(over - o)
    F = lambda p: ref.sdf_torus64(p, R, r)  # noqa: E731
    o, tm, ok = skim(F, o, d, 1.0, 3.0, 2e-3)
    t_ref = ref.torus_t(o, d, np.zeros(3), R, r)
    which = ok & np.isfinite(t_ref) & (t_ref > tm + 0.1)
    t, nn, _ = trace([{"type": "sdf_torus", "major_radius": R, "minor_radius": r}], o, d)
    check_hits(o, d, t, nn, t_ref, which)


# ---- distorted shapes: skim a bump, cross farther on --------------------------------------

def test03_distorted_sphere_skim_then_cross(rng):
    alpha, beta = 6.0, 0.25
    F = lambda p: ref.sdf_sphere64(ref.distort(p, alpha, beta), 1.0)  # noqa: E731
    # rays from 4 away aimed across the bumpy silhouette (1.0 +- 0.3 from the centre)
    n = 3000
    o = ref.unit(rng.normal(size=(n, 3))) * 4.0
    u, _ = ref.perpendiculars(ref.unit(-o))
    d = ref.unit(u * rng.uniform(0.8, 1.3, (n, 1)) - o)
    # keep rays that pass near a bump first and cross behind it, then skim the bump
    tm, fm, ok = first_minimum(F, o, d, 2.0, 6.0, 2e-3)
    t0, _ = ref.march_first_root(F, o, d, 2.0, 6.0, 2e-3)
    keep = ok & (fm < 0.05) & np.isfinite(t0) & (t0 > tm + 0.05)
    o, d = o[keep], d[keep]
    o, tm, ok = skim(F, o, d, 2.0, 6.0, 1e-3)
    t_ref, robust = robust_first_root(F, o, d, 2.0, 6.0, 1e-3)
    which = ok & robust & np.isfinite(t_ref) & (t_ref > tm)
    shape = {"type": "sdf_sphere", "radius": 1.0, "distort_alpha": alpha, "distort_beta": beta}
    t, nn, _ = trace([shape], o, d)
    check_hits(o, d, t, nn, t_ref, which, rel=1e-3)


def test04_distorted_plane_skim_then_cross(rng):
    alpha, beta, deg = 6.0, 0.25, 5.0
    F = lambda p: ref.distort(p, alpha, beta)[:, 1]  # noqa: E731
    n = 1500
    az = rng.uniform(0, 2 * np.pi, n)
    el = np.radians(deg)
    d = np.stack([np.cos(el) * np.cos(az), -np.full(n, np.sin(el)), np.cos(el) * np.sin(az)], 1)
    o = np.stack([rng.uniform(-3, 3, n), np.full(n, 1.0), rng.uniform(-3, 3, n)], 1)
    o, tm, ok = skim(F, o, d, (1 - beta - 0.05) / np.sin(el), (1 + beta) / np.sin(el), 2e-3)
    o, d, tm = o[ok], d[ok], tm[ok]
    # the skim moved the origins up or down a little: the span that holds the surface
    t_lo = (o[:, 1].min() - beta - 1e-3) / np.sin(el)
    t_hi = (o[:, 1].max() + beta + 1e-3) / np.sin(el)
    assert t_hi - t_lo < 10
    t_ref, robust = robust_first_root(F, o, d, t_lo, t_hi, 2e-3)
    which = robust & np.isfinite(t_ref) & (t_ref > tm)
    shape = {"type": "sdf_plane", "distort_alpha": alpha, "distort_beta": beta}
    t, nn, _ = trace([shape], o, d)
    check_hits(o, d, t, nn, t_ref, which, rel=1e-3)


# ---- the seed's rippled floor at grazing angles -------------------------------------------

@pytest.mark.parametrize("beta", [0.25, 0.05])
@pytest.mark.parametrize("deg", [0.5, 1, 2, 5, 10])
def test05_rippled_floor_at_grazing_angles(deg, beta):
    """A camera at height 1 over sdf_plane(alpha 6, beta) looking ``deg`` below the horizon,
    in all azimuths, default settings: every ray hits the floor. On the unambiguous rays
    (``robust_first_root``): at most 0.5% hit/miss disagreement, p99 |dt|/t <= 1e-3, and no
    hit with a normal facing along the ray."""
    alpha, n = 6.0, 2000
    rng = np.random.default_rng(7)
    az = rng.uniform(0, 2 * np.pi, n)
    el = np.radians(deg)
    d = np.stack([np.cos(el) * np.cos(az), -np.full(n, np.sin(el)), np.cos(el) * np.sin(az)], 1)
    o = np.stack([rng.uniform(-3, 3, n), np.full(n, 1.0), rng.uniform(-3, 3, n)], 1)
    F = lambda p: ref.distort(p, alpha, beta)[:, 1]  # noqa: E731
    t_lo, t_hi = (1 - beta - 1e-3) / np.sin(el), (1 + beta + 1e-3) / np.sin(el)
    t_ref, robust = robust_first_root(F, o, d, t_lo, t_hi, 2e-3)
    t, nn, steps = trace([{"type": "sdf_plane", "distort_alpha": alpha, "distort_beta": beta}],
                         o, d)
    hit, hit_ref = np.isfinite(t), np.isfinite(t_ref)
    assert robust.mean() > 0.8 and hit_ref[robust].all()
    disagree = (hit != hit_ref) & robust
    assert disagree.mean() <= 0.005, \
        f"{disagree.sum()} of {robust.sum()} rays lost (steps {np.sort(steps[disagree])[-5:]})"
    both = hit & hit_ref & robust
    dt = np.abs(t[both] - t_ref[both]) / t_ref[both]
    assert np.percentile(dt, 99) <= 1e-3, np.percentile(dt, 99)
    facing = np.sum(nn[hit] * d[hit], 1)
    assert (facing < 0).all(), f"{(facing >= 0).sum()} hits with a normal facing along the ray"
    assert steps.max() <= TracerSettings().max_steps


def same_crossing(F, o, d, t_lo, t_hi, h, delta):
    """The first crossing t of F (bisected) and whether it stays *the same crossing* when the
    surface moves by ``delta`` (per ray) either way: the first crossings t- of F - delta and
    t+ of F + delta exist, t- <= t <= t+, and F changes sign exactly once on [t-, t+] (a
    sliver that a move of delta removes, or a move that jumps to another ripple, does not)."""
    n = len(o)
    t_hit, keeps = np.full(n, np.inf), np.zeros(n, bool)
    k = int(np.ceil((t_hi - t_lo).max() / h)) + 2
    chunk = max(1, int(4e6 // k))
    for s in range(0, n, chunk):
        sl = slice(s, min(n, s + chunk))
        ts = t_lo[sl, None] + h * np.arange(k)[None, :]
        p = o[sl, None, :] + ts[..., None] * d[sl, None, :]
        f = F(p.reshape(-1, 3)).reshape(ts.shape)
        rows = np.arange(ts.shape[0])

        def first(shift):
            g = f + shift[:, None]
            cross = (g[:, 1:] <= 0) & (g[:, :-1] > 0)
            return np.where(cross.any(1), np.argmax(cross, 1), k)

        j0, j_out, j_in = first(np.zeros(len(rows))), first(-delta[sl]), first(delta[sl])
        flips = np.cumsum(np.concatenate([np.zeros((len(rows), 1), int),
                                          (np.sign(f[:, 1:]) != np.sign(f[:, :-1]))], 1), 1)
        found = (j0 < k) & (j_out < k) & (j_in < k)
        a, b = np.minimum(j_out, k - 1), np.minimum(j_in + 1, k - 1)
        keeps[sl] = found & (j_out <= j0) & (j0 <= j_in) & (flips[rows, b] - flips[rows, a] == 1)
        lo = ts[rows, np.minimum(j0, k - 1)]
        hi = lo + h
        for _ in range(60):
            mid = 0.5 * (lo + hi)
            out = F(o[sl] + mid[:, None] * d[sl]) > 0
            lo, hi = np.where(out, mid, lo), np.where(out, hi, mid)
        t_hit[sl] = np.where(j0 < k, 0.5 * (lo + hi), np.inf)
    return t_hit, keeps


@pytest.mark.parametrize("deg", [0.5, 1, 2, 5, 10])
def test06_seed_floor_from_heights_half_to_two(deg):
    """Issue 19's setting: the seed's floor (sdf_plane, alpha 6, beta 0.25, all axes) under
    rays ``deg`` below the horizontal from heights 0.5 to 2, default settings. On the rays
    whose crossing stays the same when the floor moves by 1e-3 t, and separately by 1e-4 t
    (the tracer's own tolerance; many more rays qualify at the lowest angles): p99 |dt|/t <=
    1e-3; on every ray: hit/miss as the float64 field, and no normal facing along the ray."""
    alpha, beta, n = 6.0, 0.25, 1000
    rng = np.random.default_rng(19)
    az = rng.uniform(0, 2 * np.pi, n)
    el = np.radians(deg)
    d = np.stack([np.cos(el) * np.cos(az), -np.full(n, np.sin(el)), np.cos(el) * np.sin(az)], 1)
    height = rng.uniform(0.5, 2.0, n)
    o = np.stack([rng.uniform(-3, 3, n), height, rng.uniform(-3, 3, n)], 1)
    F = lambda p: ref.distort(p, alpha, beta)[:, 1]  # noqa: E731
    t_lo, t_hi = (height - beta - 1e-3) / np.sin(el), (height + beta + 1e-3) / np.sin(el)
    t, nn, steps = trace([{"type": "sdf_plane", "distort_alpha": alpha, "distort_beta": beta}],
                         o, d)
    hit = np.isfinite(t)
    facing = np.sum(nn[hit] * d[hit], 1)
    assert (facing < 0).all(), f"{(facing >= 0).sum()} hits with a normal facing along the ray"
    # At 0.5 degrees a move of 1e-3 t (0.06 to 0.23 here) reshapes the ripples a ray meets:
    # almost no crossing survives it (none of these 1000), so the 1e-4 t rule is checked too.
    for rel, least in ((1e-3, 0 if deg < 1 else 100), (1e-4, 500)):
        t_ref, keeps = same_crossing(F, o, d, t_lo, t_hi, 2e-3, rel * height / np.sin(el))
        assert np.isfinite(t_ref).all() and hit.all()   # the floor is below every ray
        assert keeps.sum() >= least
        if keeps.any():
            dt = np.abs(t[keeps] - t_ref[keeps]) / t_ref[keeps]
            assert np.percentile(dt, 99) <= 1e-3, (rel, np.percentile(dt, 99), keeps.sum())
