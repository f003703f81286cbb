"""The extremes study: scenes pushed to scale, grazing, inside starts, tolerances, folds and
degenerate shapes.

``CASES`` is the table: each ``Case`` names what it measures (a function and its arguments)
and its stated bound (a list of ``Bound``). ``python -m mitsdf_studies.extremes --out FILE``
writes the table with the bound as text and whether it held; tests/test_extremes.py
parametrises over the same ``CASES`` and asserts the same bounds.

References (mitsdf_studies.reference) are float64 closed forms (sphere, box, ellipsoid,
plane) or a dense float64 root search along the ray (distorted shapes, the torus); none uses
the tracer.
"""

import argparse
import operator
import os
import time
from dataclasses import dataclass

import mitsuba as mi
import numpy as np

from mitsdf_studies.reference import (box_t, distort, ellipsoid_t, march_first_root, plane_t,
                                      rays_at, sdf_sphere64, sdf_torus64, sphere_clear,
                                      sphere_t, unit)
from mitsdf.trace.tracer import TracerSettings
from mitsdf_studies.rays import hits_and_steps

STEP_CAP = TracerSettings().max_steps   # one march, grazes included, per ray and shape


# ---- bounds and cases ------------------------------------------------------------------------

# What each figure of ``compare`` is called in the table and in a bound's text.
FIGURES = {
    "nan": "NaN", "hits": "hits", "disagree": "disagree", "dt_p99": "p99 dt/t",
    "dt_max": "max dt/t", "dt_abs_max": "max |dt|", "steps_max": "max steps",
    "normal_p99": "p99 normal error (rad)", "normal_along_ray": "share of normals along the ray",
    "facing": "normals facing the ray", "tube_hits": "reference hits",
}
OPS = {"==": operator.eq, "<=": operator.le, ">=": operator.ge, ">": operator.gt}


@dataclass(frozen=True)
class Bound:
    """``figure op limit`` on one case's figures, e.g. Bound("dt_p99", "<=", 1e-4)."""
    figure: str
    op: str
    limit: float
    limit_text: str = ""   # how the limit is written, where its derivation matters

    def holds(self, figures):
        return bool(OPS[self.op](figures[self.figure], self.limit))

    def __str__(self):
        if self.limit_text:
            limit = self.limit_text
        elif self.figure == "disagree" and self.limit:
            limit = f"{100 * self.limit:g}%"
        elif 0 < abs(self.limit) < 1e-2:
            limit = f"{self.limit:.0e}".replace("e-0", "e-")
        else:
            limit = f"{self.limit:g}"
        return f"{FIGURES[self.figure]} {self.op} {limit}"


# Every case, on top of its own bounds: no NaN, and no ray spends more than two marches.
ALWAYS = (Bound("nan", "==", 0), Bound("steps_max", "<=", STEP_CAP))


@dataclass(frozen=True)
class Case:
    name: str
    measure: callable          # measure(**kwargs) -> the figures of ``compare``
    kwargs: dict
    bounds: tuple              # the stated bound; ALWAYS holds too
    behaviour: str
    note: str = ""             # a caveat on the bound, printed with it

    def run(self):
        return self.measure(**self.kwargs)

    def failures(self, figures):
        """The bounds (ALWAYS included) that ``figures`` break, as text."""
        return [f"{b}: {figures[b.figure]!r}" for b in ALWAYS + self.bounds if not b.holds(figures)]

    def bound_text(self):
        text = ", ".join(str(b) for b in self.bounds)
        return f"{text} ({self.note})" if self.note else text


# ---- running mitsdf ---------------------------------------------------------------------------

def trace(shape, o, d, **settings):
    """Hits, normals and steps of one shape, and the wall time of the query. Sphere-traced
    (``closed_form`` off) unless the case says otherwise: the study is of the march, which
    an undistorted sphere, box or ellipsoid would skip by default."""
    settings.setdefault("closed_form", False)
    scene = mi.load_dict({"type": "scene", "s": shape})
    t0 = time.perf_counter()
    t, n, steps = hits_and_steps(scene, o, d, **settings)
    return t, n, steps, time.perf_counter() - t0


def compare(t, n, steps, seconds, t_ref, clear, n_ref=None):
    """Figures of one case: NaNs, hit/miss disagreement on clear rays, dt/t and |dt| on rays
    both hit, steps, time, and the normal error against ``n_ref``."""
    hit, hit_ref = np.isfinite(t), np.isfinite(t_ref)
    both = hit & hit_ref & clear
    dt = np.abs(t[both] - t_ref[both]) if both.any() else np.zeros(1)
    rel = dt / t_ref[both] if both.any() else np.zeros(1)
    out = {
        "rays": int(len(t)), "clear": int(clear.sum()),
        "nan": int((~np.isfinite(n[hit])).any(1).sum() + np.isnan(t).sum()),
        "disagree": float(np.mean((hit != hit_ref) & clear)),
        "dt_p99": float(np.percentile(rel, 99)), "dt_max": float(rel.max()),
        "dt_abs_max": float(dt.max()),
        "steps_max": int(steps.max()), "steps_mean": float(steps.mean()),
        "seconds": seconds,
        "hits": int(hit.sum()),
    }
    if n_ref is not None and both.any():
        c = np.clip(np.sum(unit(n[both]) * unit(n_ref[both]), 1), -1, 1)
        out["normal_p99"] = float(np.percentile(np.arccos(c), 99))
    return out


def along_ray(n, d, t):
    """The share of hits whose normal points along the ray (out of the solid at an exit)."""
    hit = np.isfinite(t)
    return float(np.mean(np.sum(n[hit] * d[hit], 1) > 0)) if hit.any() else 0.0


# ---- what the cases measure ------------------------------------------------------------------

def case_scale(radius, distance_in_radii, center=(0.0, 0.0, 0.0), n=4000, seed=1):
    rng = np.random.default_rng(seed)
    c = np.array(center, float)
    o, d = rays_at(rng, n, c, 1.3 * radius, distance_in_radii * radius)
    t, nn, steps, sec = trace({"type": "sdf_sphere", "center": c.tolist(), "radius": radius}, o, d)
    t_ref = sphere_t(o, d, c, radius)
    n_ref = o + np.nan_to_num(t_ref, posinf=0)[:, None] * d - c
    return compare(t, nn, steps, sec, t_ref, sphere_clear(o, d, c, radius), n_ref)


def grazing_rays(degrees, n, seed):
    """From height 1 above the plane y = 0, ``degrees`` below the horizon, in all azimuths."""
    rng = np.random.default_rng(seed)
    az = rng.uniform(0, 2 * np.pi, n)
    el = np.radians(degrees)
    d = np.stack([np.cos(el) * np.cos(az), -np.sin(el) * np.ones(n), np.cos(el) * np.sin(az)], 1)
    return np.tile([0.0, 1.0, 0.0], (n, 1)), d


def case_plane_grazing(degrees, n=1000, seed=2):
    o, d = grazing_rays(degrees, n, seed)
    t, nn, steps, sec = trace({"type": "sdf_plane"}, o, d, closed_form=True)
    t_ref = plane_t(o, d, [0.0, 1.0, 0.0], 0.0)
    return compare(t, nn, steps, sec, t_ref, np.ones(n, bool), np.tile([0, 1.0, 0], (n, 1)))


RIPPLES = dict(alpha=6.0, beta=0.05, axes="y")


def case_rippled_plane_grazing(degrees, n=1000, seed=2):
    """The plane y = 0 distorted along y (the seed's ripples), against a dense root search
    over the band |y| <= beta the ripples can reach."""
    alpha, beta, axes = RIPPLES["alpha"], RIPPLES["beta"], RIPPLES["axes"]
    o, d = grazing_rays(degrees, n, seed)
    shape = {"type": "sdf_plane", "distort_alpha": alpha, "distort_beta": beta, "distort_axes": axes}
    t, nn, steps, sec = trace(shape, o, d)
    F = lambda p: distort(p, alpha, beta, axes)[:, 1]  # noqa: E731
    s = np.sin(np.radians(degrees))
    t_ref, _ = march_first_root(F, o, d, np.full(n, (1 - beta - 1e-3) / s),
                                np.full(n, (1 + beta + 1e-3) / s), 2e-4 / s)
    return compare(t, nn, steps, sec, t_ref, np.ones(n, bool))


ORIGIN = np.zeros(3)
HALF = np.array([1.0, 0.5, 0.8])
INSIDE = {
    "sphere": ({"type": "sdf_sphere", "radius": 1.0}, lambda o, d: sphere_t(o, d, ORIGIN, 1.0)),
    "box": ({"type": "sdf_box", "half_extents": HALF.tolist()}, lambda o, d: box_t(o, d, ORIGIN, HALF)),
    "ellipsoid": ({"type": "sdf_ellipsoid", "radii": HALF.tolist()},
                  lambda o, d: ellipsoid_t(o, d, ORIGIN, HALF)),
    "plane": ({"type": "sdf_plane"}, lambda o, d: plane_t(o, d, [0.0, 1.0, 0.0], 0.0)),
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
    # The plane keeps its default closed form: marched from inside, the 0.1% of rays within
    # ~0.4 degrees of it exhaust max_steps before they reach it (grazing, as from outside).
    t, nn, steps, sec = trace(shape, o, d, closed_form=kind == "plane")
    out = compare(t, nn, steps, sec, ref(o, d), np.ones(n, bool))
    out["normal_along_ray"] = along_ray(nn, d, t)
    return out


def case_torus_inside(n=2000, seed=4):
    rng = np.random.default_rng(seed)
    R, r = 1.0, 0.3
    ang = rng.uniform(0, 2 * np.pi, n)
    o = np.stack([R * np.cos(ang), np.zeros(n), R * np.sin(ang)], 1) + rng.uniform(-0.1, 0.1, (n, 3))
    d = unit(rng.normal(size=(n, 3)))
    t, nn, steps, sec = trace({"type": "sdf_torus", "major_radius": R, "minor_radius": r}, o, d)
    F = lambda p: -sdf_torus64(p, R, r)  # noqa: E731  (inside: the exit is where -sdf turns <= 0)
    # A chord along the ring can stay inside the tube for up to 2 (R + r).
    t_ref, _ = march_first_root(F, o, d, np.zeros(n), np.full(n, 2 * (R + r)), 1e-4)
    out = compare(t, nn, steps, sec, t_ref, np.ones(n, bool))
    out["normal_along_ray"] = along_ray(nn, d, t)
    return out


def case_settings(**settings):
    """The unit sphere from 4 radii under extreme tracer settings."""
    rng = np.random.default_rng(5)
    o, d = rays_at(rng, 4000, np.zeros(3), 1.3, 4.0)
    t, nn, steps, sec = trace({"type": "sdf_sphere"}, o, d, **settings)
    t_ref = sphere_t(o, d, np.zeros(3), 1.0)
    return compare(t, nn, steps, sec, t_ref, sphere_clear(o, d, np.zeros(3), 1.0))


def case_fold(alpha, beta, n=3000, seed=6):
    """The unit sphere under a distortion up to and past the fold (alpha beta >= 1)."""
    rng = np.random.default_rng(seed)
    o, d = rays_at(rng, n, np.zeros(3), 1.5, 3.5)
    shape = {"type": "sdf_sphere", "distort_alpha": alpha, "distort_beta": beta}
    t, nn, steps, sec = trace(shape, o, d)
    F = lambda p: sdf_sphere64(distort(p, alpha, beta), 1.0)  # noqa: E731
    reach = 1.0 + 2 * abs(beta)
    dist = np.linalg.norm(o, axis=1)
    L = 1 + np.sqrt(3) * abs(alpha * beta)
    t_ref, _ = march_first_root(F, o, d, np.maximum(dist - reach, 0), dist + reach,
                                min(2e-3, 0.05 / alpha) / L)
    out = compare(t, nn, steps, sec, t_ref, np.ones(n, bool))
    hit = np.isfinite(t)
    out["facing"] = int((np.sum(nn[hit] * d[hit], 1) >= 0).sum())
    return out


DEGENERATE = {
    "flat box 1:1e-3": ({"type": "sdf_box", "half_extents": [1.0, 1e-3, 1.0]},
                        lambda o, d: box_t(o, d, ORIGIN, np.array([1.0, 1e-3, 1.0]))),
    "ellipsoid 1:100": ({"type": "sdf_ellipsoid", "radii": [1.0, 0.01, 1.0]},
                        lambda o, d: ellipsoid_t(o, d, ORIGIN, np.array([1.0, 0.01, 1.0]))),
    "ellipsoid 100:1": ({"type": "sdf_ellipsoid", "radii": [1.0, 0.01, 0.01]},
                        lambda o, d: ellipsoid_t(o, d, ORIGIN, np.array([1.0, 0.01, 0.01]))),
}


def case_degenerate(kind, n=4000, seed=7):
    rng = np.random.default_rng(seed)
    shape, ref = DEGENERATE[kind]
    o, d = rays_at(rng, n, np.zeros(3), 1.1, 3.0)
    t, nn, steps, sec = trace(shape, o, d)
    # Every ray counts, grazing ones included: the bound has room for them.
    return compare(t, nn, steps, sec, ref(o, d), np.ones(n, bool))


def case_thin_torus(n=4000, seed=8):
    rng = np.random.default_rng(seed)
    R, r = 1.0, 1e-3
    o, d = rays_at(rng, n, np.zeros(3), 1.2, 3.0)
    # Aim half of the rays at the ring itself so that some hit the 1e-3 tube.
    ang = rng.uniform(0, 2 * np.pi, n // 2)
    ring = np.stack([R * np.cos(ang), np.zeros(n // 2), R * np.sin(ang)], 1)
    d[: n // 2] = unit(ring + rng.normal(size=(n // 2, 3)) * 5e-4 - o[: n // 2])
    t, nn, steps, sec = trace({"type": "sdf_torus", "major_radius": R, "minor_radius": r}, o, d)
    dist = np.linalg.norm(o, axis=1)
    t_ref, _ = march_first_root(lambda p: sdf_torus64(p, R, r), o, d,
                                np.maximum(dist - 1.1, 0), dist + 1.1, 2e-4)
    out = compare(t, nn, steps, sec, t_ref, np.ones(n, bool))
    out["tube_hits"] = int(np.isfinite(t_ref).sum())
    return out


# ---- the table ---------------------------------------------------------------------------------

B = Bound
SCALE_FREE = (B("disagree", "==", 0), B("dt_p99", "<=", 1e-4), B("normal_p99", "<=", 1e-3))
ULP_1E4 = float(np.spacing(np.float32(1e4)))
EXACT_EXIT = (B("disagree", "==", 0), B("dt_max", "<=", 1e-5), B("normal_along_ray", "==", 1.0))

CASES = [
    Case("sphere r=1e-4 from 3 r", case_scale, dict(radius=1e-4, distance_in_radii=3),
         SCALE_FREE, "scale-free: tolerances are relative to t"),
    Case("sphere r=1e4 from 3 r", case_scale, dict(radius=1e4, distance_in_radii=3),
         SCALE_FREE, "scale-free"),
] + [
    Case(f"constant size at distance {dist:g}", case_scale,
         dict(radius=0.1 * dist, distance_in_radii=10), SCALE_FREE,
         "identical step counts at every distance")
    for dist in (1e2, 1e3, 1e4, 1e5)
] + [
    Case("sphere r=1 translated to 1e4, seen from 5", case_scale,
         dict(radius=1.0, distance_in_radii=5, center=(1e4, 0.0, 0.0)),
         (B("disagree", "==", 0), B("dt_abs_max", "<=", 8 * ULP_1E4, "8 ulp(1e4)"),
          B("normal_p99", "<=", 5e-3)),
         "rays are traced relative to the shape's centre, so only the ray origin's own float32 "
         "rounding (ulp(1e4) = 1e-3) remains"),
] + [
    Case(f"plane, {deg:g} deg grazing", case_plane_grazing, dict(degrees=deg),
         (B("disagree", "==", 0), B("dt_max", "<=", 1e-5), B("steps_max", "==", 0)),
         "an undistorted plane is intersected in closed form (the default, kept here)")
    for deg in (0.5, 1, 2, 5, 10)
] + [
    Case(f"rippled plane (alpha 6, beta 0.05, y), {deg:g} deg", case_rippled_plane_grazing,
         dict(degrees=deg),
         (B("disagree", "<=", 0.005), B("dt_p99", "<=", 1e-3)),
         "every crossing is found: near the surface the march probes ahead and passes any "
         "number of grazes, within the default step cap (tests/test_grazes.py also checks "
         "the seed's beta 0.25)")
    for deg in (0.5, 1, 2, 5, 10)
] + [
    Case(f"ray from inside the {k}", case_inside, dict(kind=k), EXACT_EXIT,
         "reports the exit intersection, as Mitsuba's analytic sphere does") for k in INSIDE
] + [
    Case("ray from inside the torus tube", case_torus_inside, {},
         (B("disagree", "==", 0), B("dt_p99", "<=", 1e-5), B("normal_along_ray", "==", 1.0)),
         "the exit of the tube, also along long chords of the ring"),
    Case("epsilon 1e-9 (below float resolution)", case_settings, dict(epsilon=1e-9),
         (B("disagree", "==", 0), B("dt_p99", "<=", 1e-5)),
         "the tolerance is floored at the float resolution of the point: no stall"),
    Case("max_steps = 1", case_settings, dict(max_steps=1),
         (B("hits", "==", 0), B("steps_max", "<=", 2)),
         "every ray is exhausted and reported as a miss"),
    Case("max_steps = 100000", case_settings, dict(max_steps=100000),
         (B("disagree", "==", 0),),
         "rays stop by convergence or bounds long before the cap"),
] + [
    Case(f"distortion alpha={a:g} beta={b:g} (alpha beta = {a * b:g})", case_fold,
         dict(alpha=a, beta=b), (B("disagree", "<=", 0.005), B("facing", "==", 0)),
         "steps divided by the Lipschitz bound 1 + sqrt(3) alpha beta; folds (alpha beta > "
         "0.87) change nothing")
    for a, b in ((4.0, 0.25), (6.0, 0.25), (50.0, 0.02), (50.0, 0.005))
] + [
    Case(k, case_degenerate, dict(kind=k), (B("disagree", "<=", 0.005), B("dt_p99", "<=", 1e-4)),
         "thin shapes are hit; the 1:100 ellipsoid converges slowly (its bound is 100x below "
         "the distance on the flat side)") for k in DEGENERATE
] + [
    Case("torus minor radius 1e-3", case_thin_torus, {},
         (B("tube_hits", ">", 1000), B("disagree", "<=", 0.005), B("dt_p99", "<=", 1e-4)),
         "the tube is found from 3 units away"),
]


def run_all():
    mi.set_variant("llvm_ad_rgb")
    import mitsdf
    mitsdf.register()
    return [(case, case.run()) for case in CASES]


# ---- the report --------------------------------------------------------------------------------

def machine():
    mem = os.sysconf("SC_PAGE_SIZE") * os.sysconf("SC_PHYS_PAGES") / 2 ** 30
    return f"{os.cpu_count()} cores, {mem:.0f} GiB"


def memory_4k(spp=16):
    """Render the showcase (shipped with this package) at 3840x2160 with ``mitsdf render`` in
    a child process; its peak memory and time."""
    import resource
    import subprocess
    import sys
    import tempfile
    from importlib.resources import as_file, files
    with as_file(files("mitsdf_studies") / "scenes") as scenes, \
            tempfile.TemporaryDirectory() as tmp:
        t0 = time.perf_counter()
        subprocess.run([sys.executable, "-m", "mitsdf.app.cli", "render",
                        os.path.join(scenes, "showcase.xml"), "-o", os.path.join(tmp, "4k.exr"),
                        "-D", "width=3840", "-D", "height=2160", "--spp", str(spp), "--quiet"],
                       check=True, cwd=tmp, stdout=subprocess.DEVNULL)
        seconds = time.perf_counter() - t0
    peak_gib = resource.getrusage(resource.RUSAGE_CHILDREN).ru_maxrss / 2 ** 20
    return peak_gib, seconds


def write(path, memory=True):
    rows = run_all()
    always = ", ".join(str(b) for b in ALWAYS)
    lines = ["# mitsdf at the extremes", "",
             "Written by `python -m mitsdf_studies.extremes --out FILE`; `tests/test_extremes.py` "
             "asserts every stated bound, taken from the same case list "
             "(`mitsdf_studies.extremes.CASES`). Default tracer settings except `closed_form` off "
             "(the march is studied; the undistorted plane keeps its closed form), llvm_ad_rgb. "
             "References: float64 closed forms (sphere, box, ellipsoid, plane) or a dense float64 root search "
             "along each ray (distorted shapes, the torus). Disagreement counts hit/miss "
             "differences (for the spheres only on rays whose closest approach is farther than "
             "1e-3 t from the surface); time is the wall time of the query, compile included. "
             f"Every case is also bound to {always}.",
             "", "| case | rays | hits | NaN | disagree | p99 dt/t | max dt/t | steps mean / max | "
             "s | stated bound | held | behaviour |", "|" + "---|" * 12]
    for case, r in rows:
        held = "yes" if not case.failures(r) else "**no**: " + "; ".join(case.failures(r))
        lines.append(f"| {case.name} | {r['rays']} | {r['hits']} | {r['nan']} | "
                     f"{r['disagree']:.2%} | {r['dt_p99']:.1e} | {r['dt_max']:.1e} | "
                     f"{r['steps_mean']:.1f} / {r['steps_max']} | {r['seconds']:.2f} | "
                     f"{case.bound_text()} | {held} | {case.behaviour} |")
    lines.append("")
    if memory:
        peak, seconds = memory_4k()
        lines += ["## Memory", "",
                  "`mitsdf render showcase.xml -D width=3840 -D height=2160 --spp 16` (the "
                  "showcase shipped in `mitsdf_studies/scenes`; passes of at most 2^23 samples): "
                  f"peak resident memory {peak:.2f} GiB, {seconds:.0f} s on this machine "
                  f"({machine()}).", ""]
    lines += ["## Determinism", "",
              "The same scene renders bit-identically twice with the same seed "
              "(`tests/test_scenes.py::test03_renders_are_bit_identical`).", ""]
    os.makedirs(os.path.dirname(os.path.abspath(path)), exist_ok=True)
    with open(path, "w") as f:
        f.write("\n".join(lines))
    return rows


def main(argv=None):
    p = argparse.ArgumentParser(prog="python -m mitsdf_studies.extremes",
                                description="the extremes study: writes its markdown table")
    p.add_argument("--out", required=True, help="the markdown file to write")
    p.add_argument("--no-memory", action="store_true", help="skip the 4K render's memory")
    args = p.parse_args(argv)
    write(args.out, memory=not args.no_memory)
    print(args.out)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
