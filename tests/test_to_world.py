"""to_world (rotation, translation, scale) gives the hits of rays transformed the other way."""

import numpy as np
import pytest

import mitsuba as mi

from mitsdf_studies import reference as ref
from mitsdf_studies.rays import mitsdf_hits

T = mi.ScalarTransform4f
SHAPES = {
    "sdf_sphere": {"radius": 0.8},
    "sdf_box": {"half_extents": [0.9, 0.4, 0.6]},
    "sdf_torus": {"major_radius": 0.9, "minor_radius": 0.3},
    "sdf_ellipsoid": {"radii": [1.0, 0.5, 0.7]},
    "sdf_plane": {"normal": [0.2, 1.0, 0.1], "offset": -0.3},
    "sdf_sphere+distortion": {"radius": 0.8, "distort_alpha": 6.0, "distort_beta": 0.1},
}
TRANSFORMS = {
    "rotate": T().rotate([1, 2, 3], 40),
    "translate": T().translate([3, -2, 5]),
    "scale": T().scale(2.5),
    "all": T().translate([-1, 4, 2]).rotate([0, 1, 1], 75).scale(0.4),
}


def matrix(t):
    return np.array(t.matrix, dtype=np.float64).reshape(4, 4)


@pytest.mark.parametrize("name", SHAPES)
@pytest.mark.parametrize("xf", TRANSFORMS)
def test01_to_world_equals_inverse_transformed_rays(rng, name, xf):
    kind = name.split("+")[0]
    shape = dict(SHAPES[name], type=kind, center=[0.1, -0.2, 0.3])
    M = matrix(TRANSFORMS[xf])
    world = mi.load_dict({"type": "scene", "s": dict(shape, to_world=TRANSFORMS[xf])})
    local = mi.load_dict({"type": "scene", "s": shape})

    o_l, d_l = ref.rays_at(rng, 5000, np.zeros(3), 1.5, 4.0)
    o_w = o_l @ M[:3, :3].T + M[:3, 3]
    d_w = d_l @ M[:3, :3].T
    scale = np.linalg.norm(d_w, axis=1)
    t_w, n_w = mitsdf_hits(world, o_w, d_w / scale[:, None])
    t_l, n_l = mitsdf_hits(local, o_l, d_l)

    hit_w, hit_l = np.isfinite(t_w), np.isfinite(t_l)
    assert hit_l.mean() > 0.2
    assert (hit_w != hit_l).mean() < 2e-3                       # grazing rays may differ
    both = hit_w & hit_l
    assert np.percentile(np.abs(t_w[both] / scale[both] - t_l[both]) / t_l[both], 99) < 1e-4
    # Normals transform with the inverse transpose.
    n_expected = ref.unit(n_l[both] @ np.linalg.inv(M[:3, :3]))
    assert np.percentile(ref.angle(n_w[both], n_expected), 99) < 1e-3


@pytest.mark.parametrize("xf", list(TRANSFORMS), ids=list(TRANSFORMS))
def test02_records_inverse_is_the_float64_inverse(xf):
    """The record's to_local comes from ``kernel_data.inverse`` (Dr.Jit's scalar rcp, not
    LAPACK: its threads stall beside Dr.Jit's): the float64 inverse, also for a non-uniform
    scale and a shear, to rounding."""
    from mitsdf.platform.kernel_data import inverse
    m = matrix(TRANSFORMS[xf])
    shear = m @ np.array([[1, 0.3, 0, 0], [0, 1, 0, 0], [0.2, 0, 0.5, 0], [0, 0, 0, 1.0]])
    for a in (m, shear):
        assert np.allclose(inverse(a) @ a, np.eye(4), rtol=0, atol=1e-12)
        assert np.allclose(inverse(a), np.linalg.inv(a), rtol=1e-12, atol=1e-12)
