"""Every hit is a crossing (issue 26, item 4): no reported hit lies where the float64 field is
farther from 0 than the tracer's hit tolerance, epsilon t (``mitsdf.trace.tracer``: a hit is an
evaluated iterate inside a bracket r(a) >= 0 > r(b) no longer than a few tolerances, polished
by Newton steps). Checked on the seed's rippled floor (sdf_plane, alpha 6, beta 0.25, all
axes) seen 0.5 to 10 degrees below the horizon from heights 0.5 to 2, and on an infinite
repetition of spheres seen at grazing angles, 20,000 rays each.

The issue reported one ray in 20,000 at 0.5 degrees hit at t = 204 where the float64 field
was 0.059 (three tolerances). On today's tracer the largest |F| / (epsilon t) measured here
is 0.09 at 0.5 degrees on these rays (0.65 over 200,000 rays): that ray was not found again,
and this test is the guard.
"""

import numpy as np
import pytest

import mitsuba as mi

from mitsdf import TracerSettings
from mitsdf_studies import reference as ref
from mitsdf_studies.rays import hits_and_steps

EPS = TracerSettings().epsilon
N = 20000


def _grazing(rng, deg, n, h_lo, h_hi):
    az = rng.uniform(0, 2 * np.pi, n)
    el = np.radians(deg)
    d = np.stack([np.cos(el) * np.cos(az), -np.full(n, np.sin(el)), np.cos(el) * np.sin(az)], 1)
    o = np.stack([rng.uniform(-3, 3, n), rng.uniform(h_lo, h_hi, n), rng.uniform(-3, 3, n)], 1)
    return o, d


def _worst(shape, F, o, d):
    scene = mi.load_dict({"type": "scene", "s": shape})
    t, _, _ = hits_and_steps(scene, o, d)
    hit = np.isfinite(t)
    f = np.abs(F(o[hit] + t[hit, None] * d[hit]))
    return hit, f / (EPS * t[hit])


@pytest.mark.parametrize("deg", [0.5, 1, 2, 5, 10])
def test01_rippled_floor_hits_lie_on_the_surface(deg):
    alpha, beta = 6.0, 0.25
    o, d = _grazing(np.random.default_rng(int(10 * deg)), deg, N, 0.5, 2.0)
    hit, r = _worst({"type": "sdf_plane", "distort_alpha": alpha, "distort_beta": beta},
                    lambda p: ref.distort(p, alpha, beta)[:, 1], o, d)
    assert hit.all()                      # the floor is below every ray
    print("worst |F| / (eps t):", r.max(), "of", hit.sum())
    assert r.max() <= 1.0, (r.max(), (r > 1.0).sum())


@pytest.mark.parametrize("deg", [1, 3, 10])
def test02_infinite_repetition_hits_lie_on_the_surface(deg):
    """Spheres of radius 0.3 repeated every 1 along x and z without end, rays from above
    them at grazing angles: many skim sphere after sphere before they hit."""
    s = np.array([1.0, 0.0, 1.0])

    def F(p):
        q = p.copy()
        q[:, [0, 2]] -= s[[0, 2]] * np.round(q[:, [0, 2]] / s[[0, 2]])
        return ref.sdf_sphere64(q, 0.3)

    o, d = _grazing(np.random.default_rng(deg), deg, N, 0.32, 0.6)
    hit, r = _worst({"type": "sdf_sphere", "radius": 0.3, "repeat": [1.0, 0.0, 1.0]}, F, o, d)
    assert hit.mean() > 0.5
    print("worst |F| / (eps t):", r.max(), "of", hit.sum())
    assert r.max() <= 1.0, (r.max(), (r > 1.0).sum())
