"""sdf_capsule, sdf_cylinder, sdf_cone, sdf_octahedron: hits against float64 fields written out
in tests/sdf64.py (the capsule and the cylinder in closed form and sphere-traced), the closed
forms against their own march, uv and the exactness of the distances (|grad| = 1)."""

import drjit as dr
import mitsuba as mi
import numpy as np
import pytest

import mitsdf
from mitsdf.platform import kernel_data
from mitsdf_studies import reference as ref
from mitsdf_studies.rays import mitsdf_hits
import sdf64

T = mi.ScalarTransform4f
M = np.array(T().translate([0.1, -0.2, 0.3]).rotate([1, 0.5, 0], 40).scale(1.3).matrix, float)

CASES = {
    "capsule": ({"type": "sdf_capsule", "a": [-0.5, -0.2, 0.1], "b": [0.4, 0.3, -0.1],
                 "radius": 0.3},
                lambda q: sdf64.capsule(q, [-0.5, -0.2, 0.1], [0.4, 0.3, -0.1], 0.3)),
    "cylinder": ({"type": "sdf_cylinder", "radius": 0.4, "half_height": 0.6},
                 lambda q: sdf64.cylinder(q, 0.4, 0.6)),
    "cone": ({"type": "sdf_cone", "half_height": 0.6, "radius_bottom": 0.6, "radius_top": 0.15},
             lambda q: sdf64.cone(q, 0.6, 0.6, 0.15)),
    "octahedron": ({"type": "sdf_octahedron", "size": 0.8}, lambda q: sdf64.octahedron(q, 0.8)),
}


@pytest.mark.parametrize("closed_form", [True, False])
@pytest.mark.parametrize("name", list(CASES))
def test01_hits_where_the_float64_field_is_crossed(name, closed_form):
    if not closed_form and name in ("cone", "octahedron"):
        pytest.skip("always sphere-traced")
    shape, F = CASES[name]
    scene = mi.load_dict({"type": "scene", "s": {**shape, "to_world": T(M.tolist())}})
    assert (mitsdf.sdf_shapes(scene)[0].record.exact is not None) == (name in ("capsule", "cylinder"))

    def Fw(p):
        return 1.3 * F(sdf64.local(p, M))
    rng = np.random.default_rng(7)
    o, d = ref.rays_at(rng, 1500, M[:3, 3], 1.1, 4.0)
    t_ref, robust = sdf64.first_root_and_clear(Fw, o, d, 2.0, 6.5, 3e-3)
    t, n = mitsdf_hits(scene, o, d, closed_form=closed_form)
    both = robust & np.isfinite(t) & np.isfinite(t_ref)
    rel = np.abs(t[both] - t_ref[both]) / t_ref[both]
    assert both.sum() > 300
    assert np.percentile(rel, 99) <= 1e-4, np.percentile(rel, 99)
    assert np.mean(robust & (np.isfinite(t) != np.isfinite(t_ref))) <= 1e-3
    hit = np.isfinite(t)
    assert not np.isnan(n[hit]).any() and np.all(np.sum(n[hit] * d[hit], 1) < 0)


@pytest.mark.parametrize("name", list(CASES))
def test02_distances_are_exact(name):
    """|grad f| = 1 away from the medial axis and the values agree with the float64 field."""
    shape, F = CASES[name]
    rec = mitsdf.sdf_shapes(mi.load_dict({"type": "scene", "s": shape}))[0].record
    rng = np.random.default_rng(8)
    q = rng.uniform(-1.2, 1.2, (4000, 3))
    x = kernel_data.from_numpy(mi.Vector3f, *q.T)
    dr.enable_grad(x)
    f = rec.local_distance(x)
    dr.backward_from(f)
    g = np.linalg.norm(np.stack([np.array(c) for c in dr.grad(x)], 1), axis=1)
    assert np.all(np.abs(np.array(f) - F(q)) <= 2e-6 * (1 + np.abs(F(q)))), name
    assert np.all(g <= 1 + 1e-4) and np.median(g) > 1 - 1e-4


def test03_uv_is_finite_and_in_the_unit_square():
    for name, (shape, _) in CASES.items():
        scene = mi.load_dict({"type": "scene", "s": shape})
        rng = np.random.default_rng(9)
        o, d = ref.rays_at(rng, 500, np.zeros(3), 0.6, 4.0)
        from mitsdf_studies.rays import to_mi_ray
        si = mitsdf.ray_intersect(scene, to_mi_ray(o, d))
        hit = np.array(si.is_valid())
        uv = np.stack([np.array(si.uv.x), np.array(si.uv.y)], 1)[hit]
        assert hit.sum() > 100 and np.all(np.isfinite(uv)), name
        assert uv.min() >= 0 and uv.max() <= 1, name


@pytest.mark.parametrize("name", ["cone", "cylinder"])
def test04_the_gradient_on_a_flat_cap_is_its_normal(name):
    """On a cap itself (y = +-half_height, where regula falsi often lands on a flat face) the
    gradient is the cap's normal: a distance written as |y - h| has a zero derivative there,
    the polish then finds no entering iterate and the hit lands a tolerance late (the cone's
    caps did, p99 1.0001e-4)."""
    shape, _ = CASES[name]
    rec = mitsdf.sdf_shapes(mi.load_dict({"type": "scene", "s": shape}))[0].record
    rng = np.random.default_rng(10)
    n = 200
    rho, phi = rng.uniform(0.0, 0.14, n), rng.uniform(0, 2 * np.pi, n)
    side = np.where(np.arange(n) % 2 == 0, 1.0, -1.0)
    q = np.stack([rho * np.cos(phi), side * 0.6, rho * np.sin(phi)], 1).astype(np.float32)
    x = kernel_data.from_numpy(mi.Vector3f, *q.T)
    dr.enable_grad(x)
    f = rec.local_distance(x)
    dr.backward_from(f)
    g = np.stack([np.array(c) for c in dr.grad(x)], 1)
    assert np.all(np.abs(np.array(f)) <= 1e-7)
    assert np.allclose(g, np.stack([np.zeros(n), side, np.zeros(n)], 1), atol=1e-6)
