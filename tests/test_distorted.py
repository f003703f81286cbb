"""Distorted shapes with the seed's parameter sets against a float64 dense-marching reference.

The reference samples the distorted distance F = primitive(distort(q)) along each ray every
h and bisects the first sign change: it needs no Lipschitz bound and shares no code with
mitsdf. Rays are judged on F / L (a 1-Lipschitz lower bound of the distance).
"""

import math

import numpy as np
import pytest

import mitsuba as mi

from mitsdf_studies import reference as ref
from mitsdf_studies.rays import mitsdf_hits

N_RAYS = 4000
SEED_SETS = {  # the seed's gallery: (alpha, beta, remap)
    "a6_b0.25": (6.0, 0.25, None),
    "a17_b0.05": (17.0, 0.05, None),
    "remap": (6.0, 0.25, (0.09, 0.05, 0.15)),
}
PRIMS = {
    "sphere": ({"type": "sdf_sphere", "radius": 1.0}, lambda q: ref.sdf_sphere64(q, 1.0), 1.0),
    "torus": ({"type": "sdf_torus", "major_radius": 1.0, "minor_radius": 0.35},
              lambda q: ref.sdf_torus64(q, 1.0, 0.35), 1.35),
    "box": ({"type": "sdf_box", "half_extents": [0.8, 0.6, 0.7]},
            lambda q: ref.sdf_box64(q, np.array([0.8, 0.6, 0.7])), 1.2),
}


def lipschitz(alpha, beta, axes, remap):
    L = 1 + math.sqrt(len(axes)) * abs(alpha * beta)
    if remap is not None:
        k = abs((remap[2] - remap[1]) / (2 * remap[0]))
        L *= k if len(axes) == 3 else max(1.0, k)
    return L


def reach(size, beta, remap):
    """Radius around the centre that holds the distorted surface (generous on purpose)."""
    if remap is not None:
        k = abs((remap[2] - remap[1]) / (2 * remap[0]))
        size = (size + abs(remap[1]) + abs(remap[2])) / k + remap[0]
    return size + 2 * abs(beta)


CASES = [(p, s, "xyz") for p in PRIMS for s in SEED_SETS] + [
    ("sphere", "a6_b0.25", "y"), ("sphere", "a17_b0.05", "xz"), ("torus", "remap", "xy")]


@pytest.mark.parametrize("prim,params,axes", CASES)
def test01_distorted_matches_dense_reference(rng, prim, params, axes):
    alpha, beta, remap = SEED_SETS[params]
    shape, sdf64, size = PRIMS[prim]
    c = np.array([0.2, -0.3, 0.5])
    shape = dict(shape, center=c.tolist(), distort_alpha=alpha, distort_beta=beta,
                 distort_axes=axes)
    if remap is not None:
        shape.update(remap_gamma=remap[0], remap_delta=remap[1], remap_epsilon=remap[2])
    scene = mi.load_dict({"type": "scene", "s": shape})

    R = reach(size, beta, remap)
    o, d = ref.rays_at(rng, N_RAYS, c, 1.1 * R, 3 * R)
    F = lambda p: sdf64(ref.distort(p - c, alpha, beta, axes, remap))  # noqa: E731
    L = lipschitz(alpha, beta, axes, remap)
    h = 2e-3 * size / L
    dist_c = np.linalg.norm(o - c, axis=1)
    t_lo, t_hi = np.maximum(dist_c - R, 0), dist_c + R
    t_ref, _ = ref.march_first_root(F, o, d, t_lo, t_hi, h)
    # F / L is 1-Lipschitz; rays are judged on the span around the shape.
    clear = ref.clear_rays(lambda p: F(p) / L, o, d, t_ref, t_end=t_hi.max(), h=2 * h,
                           t_start=t_lo.min())

    t, n = mitsdf_hits(scene, o, d)
    hit_ref, hit = np.isfinite(t_ref), np.isfinite(t)
    assert clear.mean() > 0.5 and 0.05 < hit_ref[clear].mean() < 0.95
    disagree = (hit != hit_ref) & clear
    assert disagree.mean() <= 0.005, f"{disagree.sum()} of {clear.sum()} clear rays disagree"
    both = hit & hit_ref & clear
    rel = np.abs(t[both] - t_ref[both]) / t_ref[both]
    assert np.percentile(rel, 99) <= 1e-3, np.percentile(rel, 99)
    # The seed's black spots: normals facing away from the viewer, or NaN.
    assert np.isfinite(n[hit]).all()
    facing = np.sum(n[hit] * d[hit], axis=1)
    assert (facing < 0).all(), f"{(facing >= 0).sum()} hits with a normal facing the ray"
