"""Composites (sdf_union, sdf_intersection, sdf_difference; mitsdf.shapes.composite): hits against
float64 fields of the same trees (tests/sdf64.py: children converted to the parent's units by
their Lipschitz factor and smallest scale, Quilez's quadratic smooth minimum), nested and
smooth composites, register_sdf children, a repeated composite wider than its cell; the
nearest child's BSDF under both integrators; derivatives in the smoothness and a child's
parameter; traversal keys; one shape per composite; families and the broad phase."""

import drjit as dr
import mitsuba as mi
import numpy as np
import pytest

import mitsdf
from hit_derivatives import dt_ad_and_fd
from mitsdf.platform import kernel_data
from mitsdf.shapes.shape_table import ShapeTable
from mitsdf.trace import query
from mitsdf.trace.dispatch import SceneCalls
from mitsdf_studies import reference as ref
from mitsdf_studies.rays import to_mi_ray
import sdf64

T = mi.ScalarTransform4f
ALPHA, BETA = 4.0, 0.06
L_DISTORTED = 1 + np.sqrt(3) * ALPHA * BETA


def sphere(r, **kw):
    return {"type": "sdf_sphere", "radius": r, **kw}


def box(h, **kw):
    return {"type": "sdf_box", "half_extents": list(h), **kw}


def rgb(c):
    return {"type": "diffuse", "reflectance": {"type": "rgb", "value": c}}


def scene_of(shape, **extra):
    return mi.load_dict({"type": "scene", "s": shape, **extra})


def comp(kind, *children, **kw):
    d = {"type": f"sdf_{kind}", **kw}
    for i, c in enumerate(children):
        d[f"c{i}"] = c
    return d


# float64 fields of the children, in the parent's units
def s64(p, r, center=(0, 0, 0)):
    return ref.sdf_sphere64(p - np.asarray(center), r)


def b64(p, h, center=(0, 0, 0)):
    return ref.sdf_box64(p - np.asarray(center), np.asarray(h, float))


M_NESTED = np.array(T().translate([0.2, 0.1, 0]).rotate([0, 0, 1], 25).scale(1.5).matrix, float)
M_OUTER = np.array(T().translate([0.1, -0.1, 0.2]).scale(1.2).matrix, float)


def distorted_sphere64(p):
    return ref.sdf_sphere64(ref.distort(p, ALPHA, BETA), 0.55) / L_DISTORTED


CASES = {
    "smooth_union_distorted": (
        comp("union", sphere(0.55, distort_alpha=ALPHA, distort_beta=BETA),
             box([0.35, 0.35, 0.35], center=[0.6, 0.1, 0]), smoothness=0.3),
        lambda p: sdf64.union([distorted_sphere64(p), b64(p, [0.35] * 3, [0.6, 0.1, 0])], 0.3)),
    "intersection": (
        comp("intersection", sphere(0.6), box([0.45, 0.45, 0.45])),
        lambda p: sdf64.intersection([s64(p, 0.6), b64(p, [0.45] * 3)])),
    "difference_smooth": (
        comp("difference", box([0.5, 0.5, 0.5], round=0.05), sphere(0.2, center=[0.5, 0, 0]),
             sphere(0.2, center=[0, 0.5, 0.1]), sphere(0.25, center=[-0.3, -0.3, -0.5]),
             smoothness=0.05),
        lambda p: sdf64.difference([b64(p, [0.5] * 3) - 0.05, s64(p, 0.2, [0.5, 0, 0]),
                                    s64(p, 0.2, [0, 0.5, 0.1]), s64(p, 0.25, [-0.3, -0.3, -0.5])],
                                   0.05)),
    "nested_transformed": (
        comp("union",
             comp("difference", box([0.4, 0.3, 0.3]), sphere(0.25, center=[0.4, 0, 0])),
             sphere(0.25, to_world=T(M_NESTED.tolist())),
             smoothness=0.2, to_world=T(M_OUTER.tolist())),
        None),
    "repeated_wider_than_cell": (
        comp("union", sphere(0.3, center=[-0.2, 0, 0]), sphere(0.3, center=[0.2, 0, 0]),
             smoothness=0.1, repeat=[0.7, 0, 0], repeat_count=[1, 0, 0]),
        lambda p: sdf64.repeat(lambda x: sdf64.union([s64(x, 0.3, [-0.2, 0, 0]),
                                                      s64(x, 0.3, [0.2, 0, 0])], 0.1),
                               p, [0.7, 0, 0], [1, 0, 0])),
}


def nested64(p):
    q = sdf64.local(p, M_OUTER)
    inner = sdf64.difference([b64(q, [0.4, 0.3, 0.3]), s64(q, 0.25, [0.4, 0, 0])])
    child = 1.5 * ref.sdf_sphere64(sdf64.local(q, M_NESTED), 0.25)
    return 1.2 * sdf64.union([inner, child], 0.2)


@pytest.mark.parametrize("name", list(CASES))
def test01_hits_where_the_float64_field_is_crossed(name):
    shape, F = CASES[name]
    F = F or nested64
    result = sdf64.compare_hits(scene_of(shape), F, [0.1, 0, 0], 1.2, 4.0)
    sdf64.assert_matches(result)


def test02_a_register_sdf_child():
    from mitsdf.shapes.primitives import safe_norm

    def rod(q, half, radius):
        x = dr.clip(q.y, -half, half)
        return safe_norm(mi.Vector3f(q.x, q.y - x, q.z)) - radius
    name = "test_composite_rod"
    if name not in mitsdf.shapes.user_sdf.registered():
        mitsdf.register_sdf(name, rod, params={"half": 0.5, "radius": 0.15},
                            bounds=lambda v: ([-v["radius"], -v["half"] - v["radius"],
                                               -v["radius"]], [v["radius"], v["half"] + v["radius"],
                                                               v["radius"]]))

    def rod64(p):
        y = np.clip(p[:, 1], -0.5, 0.5)
        return np.linalg.norm(np.stack([p[:, 0], p[:, 1] - y, p[:, 2]], 1), axis=1) - 0.15
    shape = comp("union", {"type": name}, sphere(0.35, center=[0, 0.5, 0]), smoothness=0.15)
    result = sdf64.compare_hits(scene_of(shape), lambda p: sdf64.union(
        [rod64(p), s64(p, 0.35, [0, 0.5, 0])], 0.15), [0, 0.2, 0], 1.0, 4.0)
    sdf64.assert_matches(result)


RED, BLUE = [0.9, 0.1, 0.1], [0.1, 0.1, 0.9]


def two_colour_union(**kw):
    return comp("union", sphere(0.5, bsdf=rgb(RED)),
                box([0.35, 0.35, 0.35], center=[0.55, 0, 0], bsdf=rgb(BLUE)), **kw)


@pytest.mark.parametrize("smoothness", [0.0, 0.2])
def test03_a_union_takes_the_nearest_childs_bsdf(smoothness):
    scene = scene_of(two_colour_union(smoothness=smoothness))
    rng = np.random.default_rng(4)
    o, d = ref.rays_at(rng, 4000, np.array([0.25, 0, 0]), 0.7, 4.0)
    si = mitsdf.ray_intersect(scene, to_mi_ray(o, d))
    albedo = SceneCalls(scene).bsdf(si).eval_diffuse_reflectance(si, si.is_valid())
    red = np.array(albedo.x) > np.array(albedo.z)
    hit = np.array(si.is_valid())
    p = o + np.where(hit, np.array(si.t), 0)[:, None] * d
    a, b = np.abs(s64(p, 0.5)), np.abs(b64(p, [0.35] * 3, [0.55, 0, 0]))
    clear = hit & (np.abs(a - b) > 1e-3)
    assert clear.sum() > 1500 and (hit & ~red).sum() > 200 and (hit & red).sum() > 200
    assert np.mean(red[clear] == (a < b)[clear]) >= 0.999


@pytest.mark.parametrize("integrator", ["sdf_phong", "sdf_path"])
def test04_nearest_child_materials_render_under_both_integrators(integrator):
    scene = mi.load_dict({
        "type": "scene", "integrator": {"type": integrator},
        "sensor": {"type": "perspective", "fov": 30,
                   "to_world": T().look_at([0.25, 0, 4], [0.25, 0, 0], [0, 1, 0]),
                   "film": {"type": "hdrfilm", "width": 24, "height": 24}},
        "light": {"type": "directional", "direction": [0.2, -0.3, -1], "irradiance": 3.0},
        "s": two_colour_union(smoothness=0.1)})
    img = np.array(mi.render(scene, spp=4))
    assert np.all(np.isfinite(img))
    reddish = (img[..., 0] > 2 * img[..., 2]) & (img[..., 0] > 0.05)
    bluish = (img[..., 2] > 2 * img[..., 0]) & (img[..., 2] > 0.05)
    assert reddish.sum() > 20 and bluish.sum() > 20
    # The sphere is on the left (-x in the image's x as seen from +z) of the box.
    cols = np.arange(img.shape[1])[None, :].repeat(img.shape[0], 0)
    assert cols[reddish].mean() < cols[bluish].mean()


@pytest.mark.parametrize("key", ["s.smoothness", "s.child0.radius", "s.child1.center"])
def test05_derivatives_in_the_smoothness_and_a_childs_parameter(key):
    scene = scene_of(two_colour_union(smoothness=0.25))
    u, v = np.meshgrid(np.linspace(-0.4, 0.9, 28), np.linspace(-0.5, 0.5, 18))
    ray = mi.Ray3f(kernel_data.from_numpy(mi.Point3f, u.ravel(), v.ravel(), np.full(u.size, -4.0)),
                   dr.normalize(mi.Vector3f(0.05, -0.03, 1.0)))
    ad, fd, ok = dt_ad_and_fd(scene, key, ray, vector_axis=0 if key.endswith("center") else None)
    sig = ok & (np.abs(fd) > 1e-2)
    assert sig.sum() > 60, sig.sum()
    rel = np.abs(ad[sig] - fd[sig]) / np.abs(fd[sig])
    assert np.median(rel) <= 1e-2, np.median(rel)


def test06_traversal_keys_and_one_shape_per_composite():
    scene = mi.load_string("""<scene version="3.0.0">
        <shape type="sdf_union" id="blob">
            <float name="smoothness" value="0.2"/>
            <shape type="sdf_sphere"><float name="radius" value="0.5"/></shape>
            <shape type="sdf_difference">
                <shape type="sdf_box"/>
                <shape type="sdf_sphere"><float name="radius" value="1.2"/></shape>
            </shape>
        </shape></scene>""")
    params = mi.traverse(scene)
    for key in ("blob.smoothness", "blob.child0.radius", "blob.child1.child0.half_extents",
                "blob.child1.child1.radius", "blob.child0.bsdf.reflectance.value",
                "blob.child1.smoothness"):
        assert key in params, key
        if not key.endswith("value"):
            assert not params.flags(key) & mi.ParamFlags.NonDifferentiable
    assert len(scene.shapes()) == 1 and len(mitsdf.sdf_shapes(scene)) == 1
    ray = mi.Ray3f(mi.Point3f(0, 0, -4), mi.Vector3f(0, 0, 1))
    t0 = mitsdf.ray_intersect(scene, ray).t[0]
    assert abs(t0 - 3.5) < 1e-4     # the sphere: the box minus a bigger sphere keeps its corners only
    params["blob.child0.radius"] = 0.7
    params.update()
    assert abs(mitsdf.ray_intersect(scene, ray).t[0] - 3.3) < 1e-4


def test07_families_stack_composites_and_the_broad_phase_finds_what_each_shape_finds():
    shapes = {}
    for i in range(10):
        shapes[f"u{i}"] = comp("union", sphere(0.2 + 0.01 * i), box([0.15, 0.15, 0.15],
                               center=[0.2, 0, 0]), smoothness=0.05 * (i % 3 + 1),
                               center=[(i % 5) * 0.8 - 1.6, (i // 5) * 0.8 - 0.4, 0])
    shapes["other"] = comp("intersection", sphere(0.3), box([0.2, 0.2, 0.2]), center=[0, 1.2, 0])
    scene = mi.load_dict({"type": "scene", **shapes})
    sdf = mitsdf.sdf_shapes(scene)
    table = ShapeTable(sdf)
    assert len(table.families) == 2
    assert query.broad_phase(sdf) is not None
    rng = np.random.default_rng(5)
    o, d = ref.rays_at(rng, 3000, np.array([0, 0.3, 0]), 2.0, 6.0)
    ray = to_mi_ray(o, d)
    si_bp = mitsdf.ray_intersect(scene, ray)
    pi, t, winner, *_ = query._nearest(scene, ray, mi.Bool(True), mitsdf.TracerSettings(),
                                       per_shape=True)
    t_bp = np.array(dr.select(si_bp.is_valid(), si_bp.t, dr.inf))
    t_each = np.where(np.array(winner) < len(sdf), np.array(t), np.inf)
    assert np.isfinite(t_bp).sum() > 500
    assert np.array_equal(np.isfinite(t_bp), np.isfinite(t_each))
    both = np.isfinite(t_bp)
    assert np.max(np.abs(t_bp[both] - t_each[both])) <= 1e-5 * np.max(t_each[both])
