"""sdf_sphere against Mitsuba's analytic sphere, over radii from 0.05 to 20: sphere-traced
(``closed_form`` off) and in closed form (the default for an undistorted sphere)."""

import numpy as np
import pytest

import mitsuba as mi

from mitsdf_studies.rays import mitsdf_hits, mitsuba_hits
from mitsdf_studies.reference import angle, rays_at

N_RAYS = 20000


def scene_with(shape_type, center, radius):
    return mi.load_dict({"type": "scene", "s": {"type": shape_type, "center": center,
                                                "radius": radius}})


def closest_approach(o, d, c, r):
    """|distance of the ray to the sphere surface| at its closest point, and that t."""
    oc = c - o
    t = np.maximum(np.sum(oc * d, 1), 0)
    perp = np.linalg.norm(oc - t[:, None] * d, axis=1)
    return np.abs(perp - r), np.maximum(t, 1e-12)


@pytest.mark.parametrize("closed_form", [False, True], ids=["traced", "closed_form"])
@pytest.mark.parametrize("radius", [0.05, 0.3, 1.0, 4.0, 20.0])
@pytest.mark.parametrize("center", [(0, 0, 0), (2.5, -1, 7), (-30, 12, 5)])
def test01_sphere_matches_analytic(rng, radius, center, closed_form):
    c = np.array(center, float)
    o, d = rays_at(rng, N_RAYS, c, 1.4 * radius, rng.uniform(1.5, 10) * radius)
    t_ref, n_ref = mitsuba_hits(scene_with("sphere", list(center), radius), o, d)
    t, n = mitsdf_hits(scene_with("sdf_sphere", list(center), radius), o, d,
                       closed_form=closed_form)

    gap, t_close = closest_approach(o, d, c, radius)
    clear = gap > 1e-3 * t_close
    hit_ref = np.isfinite(t_ref)
    assert 0.2 < hit_ref[clear].mean() < 0.9           # the ray set exercises both outcomes
    disagree = (np.isfinite(t) != hit_ref) & clear
    assert disagree.sum() == 0, f"{disagree.sum()} clear rays disagree"

    both = hit_ref & np.isfinite(t)
    steep = both & (np.abs(np.sum(n_ref * d, 1)) > 0.2)
    rel = np.abs(t[steep] - t_ref[steep]) / t_ref[steep]
    assert rel.max() <= 5e-4, rel.max()
    assert angle(n[steep], n_ref[steep]).max() <= 1e-3
