"""Many shapes (issue 10): from ``query.BROAD_PHASE_MIN`` box-bounded shapes on, a scene is
traced through the broad phase (families gathered by index, a BVH over their boxes). Its
exactness for overlapping arrangements is tested in test_broad_phase_exact.py.
It must find exactly what tracing every shape finds, match float64 closed forms, compile a
kernel whose size does not depend on the number of shapes, and follow edits."""

import drjit as dr
import mitsuba as mi
import numpy as np
import pytest

import mitsdf
from mitsdf.trace import dispatch, query
from mitsdf_studies.reference import box_t, rays_at, sphere_clear, sphere_t
from mitsdf_studies.rays import to_mi_ray

T = mi.ScalarTransform4f


def mixed_scene(rng, n):
    """Spheres, boxes, tori, ellipsoids (some distorted, some rotated and scaled, some
    overlapping) and a distorted floor."""
    d = {"type": "scene"}
    for i in range(n):
        kind = ("sdf_sphere", "sdf_box", "sdf_torus", "sdf_ellipsoid")[i % 4]
        e = {"type": kind, "center": rng.uniform(-3, 3, 3).tolist()}
        if kind == "sdf_sphere":
            e["radius"] = float(rng.uniform(0.2, 0.6))
        elif kind == "sdf_box":
            e["half_extents"] = rng.uniform(0.15, 0.5, 3).tolist()
        elif kind == "sdf_torus":
            e.update(major_radius=0.35, minor_radius=0.12)
        else:
            e["radii"] = rng.uniform(0.2, 0.5, 3).tolist()
        if i % 3 == 0:
            e.update(distort_alpha=6.0, distort_beta=0.04)
        if i % 5 == 0:
            e["to_world"] = T().rotate(rng.normal(size=3).tolist(), float(rng.uniform(0, 90))) \
                .scale(float(rng.uniform(0.7, 1.4)))
        d[f"s{i:03d}"] = e
    d["floor"] = {"type": "sdf_plane", "offset": -3.5, "distort_alpha": 3.0, "distort_beta": 0.1}
    return mi.load_dict(d)


def to_ray(o, d, maxt=None):
    ray = to_mi_ray(o, d)
    if maxt is not None:
        ray.maxt = maxt
    return ray


def everything(scene, ray):
    si = mitsdf.ray_intersect(scene, ray)
    short = mi.Ray3f(ray)
    short.maxt = 4.0
    out = dict(t=np.array(dr.select(si.is_valid(), si.t, dr.inf)), n=np.array(si.n),
               uv=np.array(si.uv), blocked=np.array(mitsdf.ray_test(scene, short)),
               shadow=np.array(mitsdf.soft_shadow(scene, short, 8.0, 96)))
    return out


def test01_broad_phase_finds_what_every_shape_finds(rng, per_shape):
    scene = mixed_scene(rng, 40)
    o, d = rays_at(rng, 6000, np.zeros(3), 4.0, 10.0)
    per_shape(False)
    each = everything(scene, to_ray(o, d))
    per_shape(True)
    assert query.broad_phase(mitsdf.sdf_shapes(scene)) is not None
    broad = everything(scene, to_ray(o, d))
    assert np.isfinite(each["t"]).sum() > 2000 and (~np.isfinite(each["t"])).sum() > 500
    # The same marches: the same t and occlusion. Normals and uv go through to_world's
    # inverse, which the broad phase's table holds from float64 (last-bit differences).
    for k in ("t", "blocked"):
        assert np.array_equal(each[k], broad[k]), k
    for k in ("n", "uv", "shadow"):
        assert np.allclose(each[k], broad[k], rtol=0, atol=1e-5), k
    assert each["blocked"].any() and (each["shadow"] < 1).any() and (each["shadow"] > 0).any()


@pytest.mark.parametrize("closed_form", [False, True], ids=["traced", "closed_form"])
def test02_grid_of_spheres_and_boxes_matches_closed_forms(rng, per_shape, closed_form):
    per_shape(True)
    centres = np.array([[x, 0.0, z] for x in np.linspace(-4, 4, 6) for z in np.linspace(-4, 4, 6)])
    d = {"type": "scene"}
    for i, c in enumerate(centres):
        if i % 2:
            d[f"s{i:02d}"] = {"type": "sdf_sphere", "center": c.tolist(), "radius": 0.6}
        else:
            d[f"s{i:02d}"] = {"type": "sdf_box", "center": c.tolist(), "half_extents": [0.5] * 3}
    scene = mi.load_dict(d)
    o, dirs = rays_at(rng, 8000, np.zeros(3), 5.0, 14.0)
    t_ref = np.full(len(o), np.inf)
    clear = np.ones(len(o), bool)
    for i, c in enumerate(centres):
        if i % 2:
            t_ref = np.minimum(t_ref, sphere_t(o, dirs, c, 0.6))
            clear &= sphere_clear(o, dirs, c, 0.6)
        else:
            t_ref = np.minimum(t_ref, box_t(o, dirs, c, np.full(3, 0.5)))
    si = mitsdf.ray_intersect(scene, to_ray(o, dirs), closed_form=closed_form)
    t = np.array(dr.select(si.is_valid(), si.t, dr.inf))
    # Rays that pass every sphere clearly (in float64); a box edge may still be grazed, so a
    # few in a thousand may disagree.
    assert clear.sum() > 4000
    assert (np.isfinite(t[clear]) == np.isfinite(t_ref[clear])).mean() > 0.999
    hit = clear & np.isfinite(t) & np.isfinite(t_ref)
    assert hit.sum() > 1500 and np.quantile(np.abs(t[hit] - t_ref[hit]) / t_ref[hit], 0.99) < 1e-3


def grid_render(n, res=16):
    d = {"type": "scene", "integrator": {"type": "sdf_phong", "shadows": "soft"},
         "sensor": {"type": "perspective", "to_world": T().look_at([0, 5, -8], [0, 0, 0], [0, 1, 0]),
                    "film": {"type": "hdrfilm", "width": res, "height": res}},
         "sun": {"type": "directional", "direction": [0.3, -1, 0.4]}}
    for i in range(n):
        d[f"s{i:03d}"] = {"type": "sdf_sphere", "center": [i % 8 - 3.5, 0.3, i // 8 - 3.0],
                          "radius": 0.3}
    return mi.load_dict(d)


def main_kernels(scene):
    dr.kernel_history()
    dr.eval(mi.render(scene, spp=1))
    return [e for e in dr.kernel_history()
            if e["type"] == dr.KernelType.JIT and e["operation_count"] > 500]


def test03_kernel_size_does_not_depend_on_the_count_within_a_dispatch_regime(per_shape):
    per_shape(True)
    history = dr.flag(dr.JitFlag.KernelHistory)
    dr.set_flag(dr.JitFlag.KernelHistory, True)
    try:
        # Within each regime of mitsdf.trace.dispatch (a dr.switch over the scene's BSDFs up to
        # SWITCH_MAX of them, Mitsuba's calls above): each shape has a BSDF of its own here.
        counts = (dispatch.SWITCH_MAX // 2, dispatch.SWITCH_MAX, dispatch.SWITCH_MAX + 8,
                  3 * dispatch.SWITCH_MAX)
        sizes = [main_kernels(grid_render(n))[0]["operation_count"] for n in counts]
        # Edits compile nothing (after the second render: see mitsdf.shapes.shape_table).
        scene = grid_render(16)
        main_kernels(scene)
        warm = main_kernels(scene)
        params = mi.traverse(scene)
        params["s003.radius"] = 0.25
        params.update()
        edited = main_kernels(scene)
    finally:
        dr.set_flag(dr.JitFlag.KernelHistory, history)
    assert sizes[0] == sizes[1] and sizes[2] == sizes[3]
    assert [k["hash"] for k in edited] == [k["hash"] for k in warm]
    assert all(k["cache_hit"] for k in edited)


def test04_edits_reach_the_broad_phase(per_shape):
    per_shape(True)
    scene = grid_render(16)
    ray = mi.Ray3f(mi.Point3f(-3.5, 0.3, -9), mi.Vector3f(0, 0, 1))
    assert float(mitsdf.ray_intersect(scene, ray).t[0]) == pytest.approx(9 - 3.0 - 0.3, rel=1e-5)
    params = mi.traverse(scene)
    params["s000.radius"] = 0.4
    params["s000.center"] = mi.Point3f(-3.5, 0.3, -3.5)
    params.update()
    assert float(mitsdf.ray_intersect(scene, ray).t[0]) == pytest.approx(9 - 3.5 - 0.4, rel=1e-5)


def test05_a_deleted_scene_leaves_no_broad_phase_behind(per_shape):
    # Kept alive, a deleted scene's broad phase would hold its shapes' records.
    import gc
    per_shape(True)
    scene = grid_render(16)
    dr.eval(mi.render(scene, spp=1))
    assert len(query._broad_phases) == 1
    del scene
    gc.collect()
    query.broad_phase([])           # any query purges the entries of deleted scenes
    assert query._broad_phases == []
