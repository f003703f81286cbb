"""The extremes study: scenes pushed to scale, grazing, inside starts, tolerances, folds and
degenerate shapes. ``python -m mitsdf.extremes`` writes docs/extremes.md; tests/test_extremes.py
asserts the stated bound of every case from the same measurements.

References are float64 closed forms written here (sphere, box, ellipsoid, plane) or a dense
float64 root search along the ray (distorted shapes, the torus); none uses the tracer.
"""

import os
import time

import mitsuba as mi
import numpy as np

import mitsdf
from mitsdf.numpy_rays import hits


# ---- rays and references ---------------------------------------------------------------------

def unit(v):
    return v / np.linalg.norm(v, axis=-1, keepdims=True)


def aimed_rays(rng, n, target, spread, distance):
    o = target + unit(rng.normal(size=(n, 3))) * distance
    aim = target + unit(rng.normal(size=(n, 3))) * spread * rng.uniform(0, 1, (n, 1)) ** (1 / 3)
    return o, unit(aim - o)


def sphere_t(o, d, c, r, inside_exit=False):
    oc = o - c
    b = np.sum(oc * d, 1)
    disc = b * b - (np.sum(oc * oc, 1) - r * r)
    s = np.sqrt(np.maximum(disc, 0))
    t0, t1 = -b - s, -b + s
    t = np.where(t0 > 0, t0, np.where(t1 > 0, t1, np.inf))
    return np.where(disc >= 0, t, np.inf)


def sphere_clear(o, d, c, r, rel=1e-3):
    oc = c - o
    tc = np.maximum(np.sum(oc * d, 1), 1e-12)
    gap = np.abs(np.linalg.norm(oc - tc[:, None] * d, axis=1) - r)
    return gap > rel * tc


def box_t(o, d, c, half):
    with np.errstate(divide="ignore", invalid="ignore"):
        ta, tb = (c - half - o) / d, (c + half - o) / d
    t0, t1 = np.minimum(ta, tb).max(1), np.maximum(ta, tb).min(1)
    return np.where((t0 <= t1) & (t1 > 0), np.where(t0 > 0, t0, t1), np.inf)


def ellipsoid_t(o, d, c, radii):
    """Quadric in the space scaled to the unit sphere (t is unchanged by the scaling)."""
    o, d = (o - c) / radii, d / radii
    a, b = np.sum(d * d, 1), np.sum(o * d, 1)
    disc = b * b - a * (np.sum(o * o, 1) - 1)
    s = np.sqrt(np.maximum(disc, 0))
    t0, t1 = (-b - s) / a, (-b + s) / a
    t = np.where(t0 > 0, t0, np.where(t1 > 0, t1, np.inf))
    return np.where(disc >= 0, t, np.inf)


def dense_first_root(F, o, d, t_lo, t_hi, h, chunk=2000):
    """First sign change of F along each ray, sampled every h, bisected in float64."""
    out = np.full(len(o), np.inf)
    for s in range(0, len(o), chunk):
        sl = slice(s, min(len(o), s + chunk))
        ts = t_lo[sl, None] + h * np.arange(int(np.ceil((t_hi[sl] - t_lo[sl]).max() / h)) + 1)
        p = o[sl, None, :] + ts[..., None] * d[sl, None, :]
        f = F(p.reshape(-1, 3)).reshape(ts.shape)
        f = np.where(ts <= t_hi[sl, None], f, np.inf)
        cross = (f[:, 1:] <= 0) & (f[:, :-1] > 0)
        j = np.argmax(cross, 1)
        lo = ts[np.arange(len(j)), j]
        hi = lo + h
        for _ in range(60):
            mid = 0.5 * (lo + hi)
            pos = F(o[sl] + mid[:, None] * d[sl]) > 0
            lo, hi = np.where(pos, mid, lo), np.where(pos, hi, mid)
        out[sl] = np.where(cross.any(1), 0.5 * (lo + hi), np.inf)
    return out


def distort64(q, alpha, beta, axes="xyz"):
    q = q.copy()
    s = beta * np.sin(alpha * q[:, 0]) * np.cos(alpha * q[:, 1]) * np.sin(alpha * q[:, 2])
    for a in axes:
        q[:, "xyz".index(a)] += s
    return q


# ---- running mitsdf ---------------------------------------------------------------------------

def trace(shape, o, d, **settings):
    """Hits, normals and steps of one shape, and the wall time of the query."""
    scene = mi.load_dict({"type": "scene", "s": shape})
    t0 = time.perf_counter()
    t, n, steps = hits(scene, o, d, **settings)
    return t, n, steps, time.perf_counter() - t0


def compare(d, t, n, steps, seconds, t_ref, clear, n_ref=None):
    """Figures of one case: NaNs, hit/miss disagreement on clear rays, |dt|/t, steps, time,
    normals facing along the ray (the seed's black spots) and the normal error."""
    hit, hit_ref = np.isfinite(t), np.isfinite(t_ref)
    both = hit & hit_ref & clear
    rel = np.abs(t[both] - t_ref[both]) / t_ref[both] if both.any() else np.zeros(1)
    out = {
        "rays": int(len(t)), "clear": int(clear.sum()),
        "nan": int((~np.isfinite(n[hit])).any(1).sum() + np.isnan(t).sum()),
        "disagree": float(np.mean((hit != hit_ref) & clear)),
        "dt_p99": float(np.percentile(rel, 99)), "dt_max": float(rel.max()),
        "steps_max": int(steps.max()), "steps_mean": float(steps.mean()),
        "seconds": seconds,
        "hits": int(hit.sum()),
    }
    if n_ref is not None and both.any():
        c = np.clip(np.sum(unit(n[both]) * unit(n_ref[both]), 1), -1, 1)
        out["normal_p99"] = float(np.percentile(np.arccos(c), 99))
    return out


# ---- the cases -------------------------------------------------------------------------------

def case_scale(radius, distance_in_radii, center=(0.0, 0.0, 0.0), n=4000, seed=1):
    rng = np.random.default_rng(seed)
    c = np.array(center, float)
    o, d = aimed_rays(rng, n, c, 1.3 * radius, distance_in_radii * radius)
    t, nn, steps, sec = trace({"type": "sdf_sphere", "center": c.tolist(), "radius": radius}, o, d)
    t_ref = sphere_t(o, d, c, radius)
    n_ref = o + np.nan_to_num(t_ref, posinf=0)[:, None] * d - c
    return compare(d, t, nn, steps, sec, t_ref, sphere_clear(o, d, c, radius), n_ref)


def case_plane_grazing(degrees, distorted, n=1000, seed=2):
    """A camera at height 1 looking at rays ``degrees`` below the horizon, in all azimuths."""
    rng = np.random.default_rng(seed)
    az = rng.uniform(0, 2 * np.pi, n)
    el = np.radians(degrees)
    d = np.stack([np.cos(el) * np.cos(az), -np.sin(el) * np.ones(n), np.cos(el) * np.sin(az)], 1)
    o = np.tile([0.0, 1.0, 0.0], (n, 1))
    shape = {"type": "sdf_plane"}
    if not distorted:
        t, nn, steps, sec = trace(shape, o, d)
        t_ref = 1.0 / np.sin(el) * np.ones(n)
        return compare(d, t, nn, steps, sec, t_ref, np.ones(n, bool), np.tile([0, 1.0, 0], (n, 1)))
    alpha, beta = 6.0, 0.05
    shape.update(distort_alpha=alpha, distort_beta=beta, distort_axes="y")
    t, nn, steps, sec = trace(shape, o, d)
    F = lambda p: distort64(p, alpha, beta, "y")[:, 1]  # noqa: E731
    t_lo = (1 - beta - 1e-3) / np.sin(el) * np.ones(n)
    t_hi = (1 + beta + 1e-3) / np.sin(el) * np.ones(n)
    h = 2e-4 / np.sin(el)
    t_ref = dense_first_root(F, o, d, t_lo, t_hi, h)
    return compare(d, t, nn, steps, sec, t_ref, np.ones(n, bool))


INSIDE = {
    "sphere": ({"type": "sdf_sphere", "radius": 1.0}, lambda o, d: sphere_t(o, d, np.zeros(3), 1.0)),
    "box": ({"type": "sdf_box", "half_extents": [1.0, 0.5, 0.8]},
            lambda o, d: box_t(o, d, np.zeros(3), np.array([1.0, 0.5, 0.8]))),
    "ellipsoid": ({"type": "sdf_ellipsoid", "radii": [1.0, 0.5, 0.8]},
                  lambda o, d: ellipsoid_t(o, d, np.zeros(3), np.array([1.0, 0.5, 0.8]))),
    "plane": ({"type": "sdf_plane"}, lambda o, d: np.where(d[:, 1] > 0, -o[:, 1] / d[:, 1], np.inf)),
}


def case_inside(kind, n=2000, seed=3):
    """Rays starting inside the solid report the exit point, the normal facing out (along
    the ray), as Mitsuba's analytic sphere does."""
    rng = np.random.default_rng(seed)
    shape, ref = INSIDE[kind]
    o = rng.uniform(-0.3, 0.3, (n, 3)) * (np.array([1, 0, 1]) if kind == "plane" else 1)
    if kind == "plane":
        o[:, 1] = -rng.uniform(0.05, 0.5, n)
    d = unit(rng.normal(size=(n, 3)))
    t, nn, steps, sec = trace(shape, o, d)
    t_ref = ref(o, d)
    out = compare(d, t, nn, steps, sec, t_ref, np.ones(n, bool))
    hit = np.isfinite(t)
    out["normal_along_ray"] = float(np.mean(np.sum(nn[hit] * d[hit], 1) > 0))
    return out


def case_torus_inside(n=2000, seed=4):
    rng = np.random.default_rng(seed)
    R, r = 1.0, 0.3
    ang = rng.uniform(0, 2 * np.pi, n)
    o = np.stack([R * np.cos(ang), np.zeros(n), R * np.sin(ang)], 1) + rng.uniform(-0.1, 0.1, (n, 3))
    d = unit(rng.normal(size=(n, 3)))
    t, nn, steps, sec = trace({"type": "sdf_torus", "major_radius": R, "minor_radius": r}, o, d)
    F = lambda p: -(np.hypot(np.hypot(p[:, 0], p[:, 2]) - R, p[:, 1]) - r)  # noqa: E731
    # A chord along the ring can stay inside the tube for up to 2 (R + r).
    t_ref = dense_first_root(F, o, d, np.zeros(n), np.full(n, 2 * (R + r)), 1e-4)
    out = compare(d, t, nn, steps, sec, t_ref, np.ones(n, bool))
    out["normal_along_ray"] = float(np.mean(np.sum(nn[np.isfinite(t)] * d[np.isfinite(t)], 1) > 0))
    return out


def case_settings(**settings):
    """The unit sphere from 4 radii under extreme tracer settings."""
    rng = np.random.default_rng(5)
    o, d = aimed_rays(rng, 4000, np.zeros(3), 1.3, 4.0)
    t, nn, steps, sec = trace({"type": "sdf_sphere"}, o, d, **settings)
    t_ref = sphere_t(o, d, np.zeros(3), 1.0)
    return compare(d, t, nn, steps, sec, t_ref, sphere_clear(o, d, np.zeros(3), 1.0))


def case_fold(alpha, beta, n=3000, seed=6):
    """The unit sphere under a distortion up to and past the fold (alpha beta >= 1)."""
    rng = np.random.default_rng(seed)
    o, d = aimed_rays(rng, n, np.zeros(3), 1.5, 3.5)
    shape = {"type": "sdf_sphere", "distort_alpha": alpha, "distort_beta": beta}
    t, nn, steps, sec = trace(shape, o, d)
    F = lambda p: np.linalg.norm(distort64(p, alpha, beta), axis=1) - 1.0  # noqa: E731
    reach = 1.0 + 2 * abs(beta)
    dist = np.linalg.norm(o, axis=1)
    L = 1 + np.sqrt(3) * abs(alpha * beta)
    t_ref = dense_first_root(F, o, d, np.maximum(dist - reach, 0), dist + reach,
                             min(2e-3, 0.05 / alpha) / L)
    out = compare(d, t, nn, steps, sec, t_ref, np.ones(n, bool))
    hit = np.isfinite(t)
    out["facing"] = int((np.sum(nn[hit] * d[hit], 1) >= 0).sum())
    return out


DEGENERATE = {
    "flat box 1:1e-3": ({"type": "sdf_box", "half_extents": [1.0, 1e-3, 1.0]},
                        lambda o, d: box_t(o, d, np.zeros(3), np.array([1.0, 1e-3, 1.0]))),
    "ellipsoid 1:100": ({"type": "sdf_ellipsoid", "radii": [1.0, 0.01, 1.0]},
                        lambda o, d: ellipsoid_t(o, d, np.zeros(3), np.array([1.0, 0.01, 1.0]))),
    "ellipsoid 100:1": ({"type": "sdf_ellipsoid", "radii": [1.0, 0.01, 0.01]},
                        lambda o, d: ellipsoid_t(o, d, np.zeros(3), np.array([1.0, 0.01, 0.01]))),
}


def case_degenerate(kind, n=4000, seed=7):
    rng = np.random.default_rng(seed)
    shape, ref = DEGENERATE[kind]
    o, d = aimed_rays(rng, n, np.zeros(3), 1.1, 3.0)
    t, nn, steps, sec = trace(shape, o, d)
    t_ref = ref(o, d)
    # Every ray counts, grazing ones included: the bound has room for them.
    return compare(d, t, nn, steps, sec, t_ref, np.ones(n, bool))


def case_thin_torus(n=4000, seed=8):
    rng = np.random.default_rng(seed)
    R, r = 1.0, 1e-3
    o, d = aimed_rays(rng, n, np.zeros(3), 1.2, 3.0)
    # Aim half of the rays at the ring itself so that some hit the 1e-3 tube.
    ang = rng.uniform(0, 2 * np.pi, n // 2)
    ring = np.stack([R * np.cos(ang), np.zeros(n // 2), R * np.sin(ang)], 1)
    d[: n // 2] = unit(ring + rng.normal(size=(n // 2, 3)) * 5e-4 - o[: n // 2])
    t, nn, steps, sec = trace({"type": "sdf_torus", "major_radius": R, "minor_radius": r}, o, d)
    F = lambda p: np.hypot(np.hypot(p[:, 0], p[:, 2]) - R, p[:, 1]) - r  # noqa: E731
    dist = np.linalg.norm(o, axis=1)
    t_ref = dense_first_root(F, o, d, np.maximum(dist - 1.1, 0), dist + 1.1, 2e-4)
    return compare(d, t, nn, steps, sec, t_ref, np.ones(n, bool)) | {"tube_hits": int(np.isfinite(t_ref).sum())}


# ---- the table ---------------------------------------------------------------------------------

CASES = [
    # (name, function, kwargs, stated bound, behaviour)
    ("sphere r=1e-4 from 3 r", case_scale, dict(radius=1e-4, distance_in_radii=3),
     "disagree 0, p99 dt/t <= 1e-4", "scale-free: tolerances are relative to t"),
    ("sphere r=1e4 from 3 r", case_scale, dict(radius=1e4, distance_in_radii=3),
     "disagree 0, p99 dt/t <= 1e-4", "scale-free"),
] + [
    (f"constant size at distance {dist:g}", case_scale, dict(radius=0.1 * dist, distance_in_radii=10),
     "disagree 0, p99 dt/t <= 1e-4", "identical step counts at every distance")
    for dist in (1e2, 1e3, 1e4, 1e5)
] + [
    ("sphere r=1 translated to 1e4, seen from 5", case_scale,
     dict(radius=1.0, distance_in_radii=5, center=(1e4, 0.0, 0.0)),
     "disagree 0, |dt| <= 8 ulp(1e4) (p99 dt/t <= 1e-3)",
     "rays are traced relative to the shape's centre, so only the ray origin's own float32 "
     "rounding (ulp(1e4) = 1e-3) remains"),
] + [
    (f"plane, {deg:g} deg grazing", case_plane_grazing, dict(degrees=deg, distorted=False),
     "exact (closed form), 0 steps", "an undistorted plane is never marched")
    for deg in (0.5, 1, 2, 5, 10)
] + [
    (f"rippled plane (alpha 6, beta 0.05, y), {deg:g} deg", case_plane_grazing,
     dict(degrees=deg, distorted=True),
     "disagree <= 2%" if deg >= 5 else "no NaN, p99 dt/t <= 5e-4 on hits; misses reported",
     "bounded by the step cap; below ~5 deg shallow crossings are taken for near misses "
     "(Newton does not converge on the ripples) and reported as misses")
    for deg in (0.5, 1, 2, 5, 10)
] + [
    (f"ray from inside the {k}", case_inside, dict(kind=k),
     "exit point exact, normal along the ray", "reports the exit intersection, as Mitsuba's "
     "analytic sphere does") for k in INSIDE
] + [
    ("ray from inside the torus tube", case_torus_inside, {},
     "disagree 0, exits exact", "the exit of the tube, also along long chords of the ring"),
    ("epsilon 1e-9 (below float resolution)", case_settings, dict(epsilon=1e-9),
     "disagree 0, no stall", "the tolerance is floored at the float resolution of the point"),
    ("max_steps = 1", case_settings, dict(max_steps=1),
     "no hit, no NaN", "every ray is exhausted and reported as a miss"),
    ("max_steps = 100000", case_settings, dict(max_steps=100000),
     "same as the default, bounded time", "rays stop by convergence or bounds long before"),
] + [
    (f"distortion alpha={a:g} beta={b:g} (alpha beta = {a * b:g})", case_fold, dict(alpha=a, beta=b),
     "disagree <= 0.5%, no normal facing the ray", "steps divided by the Lipschitz bound "
     "1 + sqrt(3) alpha beta; folds (alpha beta > 0.87) change nothing")
    for a, b in ((4.0, 0.25), (6.0, 0.25), (50.0, 0.02), (50.0, 0.005))
] + [
    (k, case_degenerate, dict(kind=k), "disagree <= 0.5%, p99 dt/t <= 1e-4",
     "thin shapes are hit; the 1:100 ellipsoid converges slowly (its bound is 100x below "
     "the distance on the flat side)") for k in DEGENERATE
] + [
    ("torus minor radius 1e-3", case_thin_torus, {}, "disagree <= 0.5%, p99 dt/t <= 1e-4",
     "the tube is found from 3 units away"),
]


def run_all():
    mi.set_variant("llvm_ad_rgb")
    mitsdf.register()
    rows = []
    for name, fn, kw, bound, behaviour in CASES:
        rows.append((name, fn(**kw), bound, behaviour))
    return rows


def memory_4k(spp=16):
    """Render the showcase at 3840x2160 in a child process; its peak memory and time."""
    import resource
    import subprocess
    import sys
    import tempfile
    root = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))
    with tempfile.TemporaryDirectory() as tmp:
        t0 = time.perf_counter()
        subprocess.run([sys.executable, "-m", "mitsdf.cli", "render",
                        os.path.join(root, "scenes", "showcase.xml"), "-o",
                        os.path.join(tmp, "4k.exr"), "-D", "width=3840", "-D", "height=2160",
                        "--spp", str(spp), "--quiet"], check=True, cwd=root)
        seconds = time.perf_counter() - t0
    peak_gib = resource.getrusage(resource.RUSAGE_CHILDREN).ru_maxrss / 2 ** 20
    return peak_gib, seconds


def write(path="docs/extremes.md", memory=True):
    rows = run_all()
    lines = ["# mitsdf at the extremes", "",
             "Written by `python -m mitsdf.extremes`; `tests/test_extremes.py` asserts every "
             "stated bound from the same measurements. Default tracer settings, llvm_ad_rgb. "
             "References: float64 closed forms (sphere, box, ellipsoid, plane) or a dense float64 "
             "root search along each ray (distorted shapes, the torus). Disagreement counts "
             "hit/miss differences (for the spheres only on rays whose closest approach is farther "
             "than 1e-3 t from the surface); time is the wall time of the query, compile included.",
             "", "| case | rays | hits | NaN | disagree | p99 dt/t | max dt/t | steps mean / max | "
             "s | stated bound | behaviour |", "|" + "---|" * 11]
    for name, r, bound, behaviour in rows:
        lines.append(f"| {name} | {r['rays']} | {r['hits']} | {r['nan']} | {r['disagree']:.2%} | "
                     f"{r['dt_p99']:.1e} | {r['dt_max']:.1e} | {r['steps_mean']:.1f} / "
                     f"{r['steps_max']} | {r['seconds']:.2f} | {bound} | {behaviour} |")
    lines.append("")
    if memory:
        peak, seconds = memory_4k()
        lines += ["## Memory", "",
                  f"`mitsdf render scenes/showcase.xml -D width=3840 -D height=2160 --spp 16` "
                  f"(passes of at most 2^23 samples): peak resident memory {peak:.2f} GiB, "
                  f"{seconds:.0f} s on this 2-core machine (24 GiB).", ""]
    lines += ["## Determinism", "",
              "The same scene renders bit-identically twice with the same seed "
              "(`tests/test_scenes.py::test03_renders_are_bit_identical`).", ""]
    os.makedirs(os.path.dirname(path), exist_ok=True)
    with open(path, "w") as f:
        f.write("\n".join(lines))
    return rows


if __name__ == "__main__":
    write()
