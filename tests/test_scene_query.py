"""mitsdf.ray_intersect over scenes that mix SDF shapes with Mitsuba's native shapes."""

import numpy as np
import pytest

import drjit as dr
import mitsuba as mi

import mitsdf
from mitsdf.platform.kernel_data import from_numpy
from mitsdf_studies import reference as ref
from mitsdf_studies.rays import mitsuba_hits, to_mi_ray

T = mi.ScalarTransform4f


def mixed_scene():
    return mi.load_dict({
        "type": "scene",
        "sdf_ball": {"type": "sdf_sphere", "center": [0, 0, 0], "radius": 1.0},
        "sdf_box": {"type": "sdf_box", "center": [2.5, 0, 0], "half_extents": [0.6, 0.6, 0.6]},
        "sdf_ring": {"type": "sdf_torus", "center": [-2.5, 0, 0], "major_radius": 0.8,
                     "minor_radius": 0.3},
        "native_ball": {"type": "sphere", "center": [0, 0, 2.0], "radius": 0.8},
        "native_rect": {"type": "rectangle",
                        "to_world": T().translate([0, 0, -2.5]).scale(3)},
        "native_mesh": {"type": "cube", "to_world": T().translate([0, 2.2, 0]).scale(0.5)},
    })


def separate_t(o, d):
    """Nearest t over every shape, each intersected on its own by an independent reference:
    closed forms for the SDF shapes, Mitsuba's own intersector for the native ones."""
    ts = {
        "sdf_ball": ref.sphere_t(o, d, np.zeros(3), 1.0),
        "sdf_box": ref.box_t(o, d, np.array([2.5, 0, 0]), np.full(3, 0.6)),
        "sdf_ring": ref.torus_t(o, d, np.array([-2.5, 0, 0]), 0.8, 0.3),
    }
    natives = mi.load_dict({
        "type": "scene",
        "native_ball": {"type": "sphere", "center": [0, 0, 2.0], "radius": 0.8},
        "native_rect": {"type": "rectangle", "to_world": T().translate([0, 0, -2.5]).scale(3)},
        "native_mesh": {"type": "cube", "to_world": T().translate([0, 2.2, 0]).scale(0.5)},
    })
    ts["native"] = mitsuba_hits(natives, o, d)[0]
    names = list(ts)
    stack = np.stack([ts[k] for k in names], 1)
    return stack.min(1), np.array(names)[stack.argmin(1)], stack


def test01_nearest_of_either_kind(rng):
    o, d = ref.rays_at(rng, 20000, np.zeros(3), 3.5, 9.0)
    scene = mixed_scene()
    si = mitsdf.ray_intersect(scene, to_mi_ray(o, d))
    t = np.array(dr.select(si.is_valid(), si.t, dr.inf), dtype=np.float64)
    t_ref, winner, stack = separate_t(o, d)

    # Rays where two shapes are within 1e-3 t of each other, or a graze, are ambiguous.
    first, second = np.sort(stack, 1)[:, :2].T
    with np.errstate(invalid="ignore"):
        distinct = ~(np.isfinite(second) & (second - first < 1e-3 * first))
    agree = np.isfinite(t) == np.isfinite(t_ref)
    assert (~agree & distinct).mean() < 1e-3
    both = np.isfinite(t) & np.isfinite(t_ref) & distinct
    assert {"sdf_ball", "sdf_box", "sdf_ring", "native"} <= set(winner[both])
    assert np.percentile(np.abs(t[both] - t_ref[both]) / t_ref[both], 99) < 1e-4

    # The hit shape is the nearest one, and its own object.
    by_ptr = {s.id(): np.array(si.shape == mi.ShapePtr(s)) for s in scene.shapes()}
    for name in ("sdf_ball", "sdf_box", "sdf_ring"):
        sel = both & (winner == name)
        assert by_ptr[name][sel].mean() > 0.999
    sel = both & (winner == "native")
    native_ids = [k for k in by_ptr if k.startswith("native")]
    assert np.any([by_ptr[k] for k in native_ids], axis=0)[sel].mean() > 0.999


def test02_interaction_fields():
    scene = mi.load_dict({"type": "scene", "s": {"type": "sdf_sphere", "radius": 2.0}})
    ray = mi.Ray3f(mi.Point3f(0, 0, -5), mi.Vector3f(0, 0, 1), 0.25, mi.Color0f())
    si = mitsdf.ray_intersect(scene, ray)
    assert si.is_valid()[0] and si.t[0] == pytest.approx(3.0, rel=1e-6)
    assert np.allclose(np.array(si.p).ravel(), [0, 0, -2], atol=1e-5)
    assert np.allclose(np.array(si.n).ravel(), [0, 0, -1], atol=1e-6)
    assert np.allclose(np.array(si.sh_frame.n).ravel(), [0, 0, -1], atol=1e-6)
    assert np.allclose(np.array(si.wi).ravel(), [0, 0, 1], atol=1e-6)   # local: toward the ray
    assert si.time[0] == pytest.approx(0.25)
    assert si.shape == mi.ShapePtr(mitsdf.sdf_shapes(scene)[0])
    assert isinstance(si.bsdf(), mi.BSDFPtr)

    miss = mitsdf.ray_intersect(scene, mi.Ray3f(mi.Point3f(0, 5, -5), mi.Vector3f(0, 0, 1)))
    assert not miss.is_valid()[0] and np.isinf(miss.t[0])


def test03_maxt_and_active_are_honoured():
    scene = mi.load_dict({"type": "scene", "s": {"type": "sdf_sphere", "radius": 1.0}})
    ray = mi.Ray3f(mi.Point3f(0, 0, -5), mi.Vector3f(0, 0, 1))
    ray.maxt = 3.5
    assert not mitsdf.ray_intersect(scene, ray).is_valid()[0]
    ray.maxt = 4.5
    assert mitsdf.ray_intersect(scene, ray).is_valid()[0]
    assert not mitsdf.ray_intersect(scene, ray, active=False).is_valid()[0]


def test04_tracer_settings_are_checked():
    scene = mi.load_dict({"type": "scene", "s": {"type": "sdf_sphere"}})
    ray = mi.Ray3f(mi.Point3f(0, 0, -5), mi.Vector3f(0, 0, 1))
    with pytest.raises(TypeError, match="max_step"):
        mitsdf.ray_intersect(scene, ray, max_step=10)
    with pytest.raises(ValueError, match="relaxation"):
        mitsdf.ray_intersect(scene, ray, relaxation=2.5)
    si = mitsdf.ray_intersect(scene, ray, max_steps=64, epsilon=1e-3, relaxation=1.5)
    assert si.t[0] == pytest.approx(4.0, rel=1e-5)


def _compiled(fn):
    """fn() evaluated with the kernel history on: the number of kernels compiled (not a cache
    hit), and fn's value."""
    with dr.scoped_set_flag(dr.JitFlag.KernelHistory, True):
        dr.kernel_history()
        value = fn()
        history = dr.kernel_history()
    return sum(1 for k in history if k["type"] == dr.KernelType.JIT and not k["cache_hit"]), value


@pytest.mark.parametrize("make", ["columns", "rows", "float32"])
def test05_numpy_rays_compile_once(make):
    """Rays made from fresh NumPy arrays of the same size: the second and later identical
    queries compile nothing (issue 26: the kernels' loads were aligned by the arrays' addresses,
    a new kernel on most calls; kernel_data.host_aligned), with the same hits as rays made of
    Dr.Jit's own memory."""
    scene = mixed_scene()
    rng = np.random.default_rng(5)
    n = 1000
    o0 = np.array([0.0, 0.3, -6.0]) + 0.01 * rng.normal(size=(n, 3))
    d0 = np.array([0.0, 0.0, 1.0]) + 0.3 * rng.normal(size=(n, 3))

    def rays():
        o, d = o0.copy(), d0.copy()       # fresh arrays, wherever the allocator puts them
        if make == "columns":             # float64 columns: strided, converted by Dr.Jit
            return mi.Ray3f(mi.Point3f(o[:, 0], o[:, 1], o[:, 2]),
                            mi.Vector3f(d[:, 0], d[:, 1], d[:, 2]))
        if make == "rows":
            return mi.Ray3f(mi.Point3f(o.T), mi.Vector3f(d.T))
        o, d = o.astype(np.float32), d.astype(np.float32)
        return mi.Ray3f(mi.Point3f(o[:, 0], o[:, 1], o[:, 2]),
                        mi.Vector3f(d[:, 0], d[:, 1], d[:, 2]))

    def query():
        si = mitsdf.ray_intersect(scene, rays())
        dr.eval(si.t, si.n)
        return np.array(si.t)

    _compiled(query)
    counts, ts = zip(*[_compiled(query) for _ in range(6)])
    assert counts == (0,) * 6, counts
    reference = mitsdf.ray_intersect(scene, mi.Ray3f(
        from_numpy(mi.Point3f, *o0.T), from_numpy(mi.Vector3f, *d0.T)))
    hit = np.isfinite(ts[0])
    assert 0.2 < hit.mean() < 1.0
    assert np.array_equal(ts[0], np.array(reference.t)), make
