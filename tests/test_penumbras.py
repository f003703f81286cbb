"""The undistorted sphere's closed-form soft shadow (``mitsdf.trace.penumbras``) against the minimum
of the penumbra term k h(t) / t found by NumPy in float64 along each ray (a dense grid, then a
golden-section search around its best point), h the float64 distance to the sphere.

The reference minimises over the whole ray (0, maxt]; mitsdf over the part inside the shape's
soft-shadow box, padded by m, its half-diagonal (>= sqrt(3) r). The two agree on these rays:
outside the box k h / t >= k m / t >= 1 for t <= k m; the origins are within D = k m / 2 of
the centre, so past k m a point is at least t - D - r from the surface and
k h / t >= k (1 - 1/2 - r / (k m)) > 3.
"""

import mitsuba as mi
import numpy as np
import pytest

import mitsdf
from mitsdf_studies.reference import rays_at
from mitsdf_studies.rays import to_mi_ray

K = 8.0
N = 4000
CENTER = np.array([0.2, 0.1, -0.3])


def reference_factor(o, d, maxt, c, r, k=K, grid=4000, iters=80):
    """Penumbra factor smoothstep(clip(min k h / t)) in float64 (o, d world rays, d unit)."""
    tmax = np.minimum(maxt, 60.0)                  # past 60, k h / t > 3 for these rays
    u = np.linspace(0.0, 1.0, grid + 1)[1:]
    ts = u[None, :] * tmax[:, None]

    def g(t):
        q = o[:, None, :] + t[..., None] * d[:, None, :] - c
        return k * (np.linalg.norm(q, axis=-1) - r) / t

    vals = g(ts)
    best = np.argmin(vals, axis=1)
    step = tmax / grid
    lo = np.maximum(ts[np.arange(len(o)), best] - step, 1e-9)
    hi = np.minimum(ts[np.arange(len(o)), best] + step, tmax)
    phi = (np.sqrt(5.0) - 1.0) / 2.0
    for _ in range(iters):
        a, b = hi - phi * (hi - lo), lo + phi * (hi - lo)
        ga, gb = g(a[:, None])[:, 0], g(b[:, None])[:, 0]
        lo, hi = np.where(ga < gb, lo, a), np.where(ga < gb, b, hi)
    m = np.minimum(vals.min(axis=1), g((0.5 * (lo + hi))[:, None])[:, 0])
    m = np.clip(m, 0.0, 1.0)
    return m * m * (3.0 - 2.0 * m)


def shadow_rays(rng, r, k=K):
    o, d = rays_at(rng, N, CENTER, 1.6 * r, min(20.0, 0.5 * k * np.sqrt(3.0) * r))
    o = o.astype(np.float32).astype(np.float64)   # what the float32 ray holds
    d = (d / np.linalg.norm(d, axis=1)[:, None]).astype(np.float32).astype(np.float64)
    # Half of them end on the way (a light in front of or just behind the sphere).
    maxt = np.where(rng.random(N) < 0.5, np.inf, rng.uniform(0.1, 2.0, N) * np.linalg.norm(o - CENTER, axis=1)).astype(np.float32)
    return o, d, maxt


def mitsdf_factor(scene, o, d, maxt, k=K, **settings):
    ray = to_mi_ray(o, d)
    ray.maxt = mi.Float(maxt)
    return np.array(mitsdf.soft_shadow(scene, ray, k, 4096, **settings))


@pytest.mark.parametrize("r, k", [(0.7, K), (0.05, K), (0.05, 400.0)],
                         ids=["r0.7", "r0.05", "r0.05-from-afar"])
def test01_closed_form_penumbra_is_the_exact_minimum(rng, r, k):
    """The last case: origins 17 from a sphere of radius 0.05 (the float32 terms of the
    closed form cancel there unless written as ``mitsdf.trace.penumbras`` writes them)."""
    scene = mi.load_dict({"type": "scene", "s": {"type": "sdf_sphere", "radius": r,
                                                 "center": CENTER.tolist()}})
    assert scene.shapes()[0].record.penumbra is not None
    o, d, maxt = shadow_rays(rng, r, k)
    f = mitsdf_factor(scene, o, d, maxt, k)
    f_ref = reference_factor(o, d, maxt.astype(np.float64), CENTER, r, k)
    # Not vacuous: penumbrae and blocked rays both.
    assert np.mean((f_ref > 0) & (f_ref < 1)) > 0.15 and np.mean(f_ref == 0) > 0.1
    # The factor smoothstep(k m) moves by at most 1.5 k dm: a bound on the minimum m of
    # 1e-6 (measured: factors within 9e-7 at k 8, 1.6e-5 at k 400, i.e. dm <= 1.2e-7).
    assert np.abs(f - f_ref).max() <= 1.5 * k * 1e-6, np.abs(f - f_ref).max()


def test02_the_march_converges_to_the_closed_form_where_it_samples_the_minimum(rng):
    """The march (``closed_form`` false) estimates the same minimum from its steps: on rays to
    infinity its largest error here is about 0.1 (the improved estimator between steps)."""
    scene = mi.load_dict({"type": "scene", "s": {"type": "sdf_sphere", "radius": 0.7,
                                                 "center": CENTER.tolist()}})
    o, d, _ = shadow_rays(rng, 0.7)
    maxt = np.full(N, np.inf, np.float32)
    closed = mitsdf_factor(scene, o, d, maxt)
    marched = mitsdf_factor(scene, o, d, maxt, closed_form=False)
    assert np.abs(closed - marched).mean() <= 0.02
    assert np.abs(closed - marched).max() <= 0.15


@pytest.mark.parametrize("extra", [{"distort_alpha": 4.0, "distort_beta": 0.1}, {"round": 0.1},
                                   {"twist": 0.5}])
def test03_distorted_or_modified_spheres_march_their_penumbra(extra):
    scene = mi.load_dict({"type": "scene", "s": {"type": "sdf_sphere", **extra}})
    assert scene.shapes()[0].record.penumbra is None
