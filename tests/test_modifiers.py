"""Modifiers on every SDF shape (mitsdf.shapes.modifiers): hits against float64 fields written out in
tests/sdf64.py (repetition with copies wider than their cell, limited and infinite, elongate,
twist, bend, round, onion, on primitives and a register_sdf shape), the Lipschitz factor of
twist and bend (no step crosses the surface), bounds, kernels (a modifier at its default adds
no instruction), traversal and interior derivatives."""

import drjit as dr
import mitsuba as mi
import numpy as np
import pytest

import mitsdf
from mitsdf.platform import kernel_data
from hit_derivatives import dt_ad_and_fd
from mitsdf_studies import reference as ref
import sdf64

T = mi.ScalarTransform4f


def scene_of(shape):
    return mi.load_dict({"type": "scene", "s": shape})


def sphere64(q, r):
    return ref.sdf_sphere64(q, r)


CASES = {
    # copies (radius 0.45) wider than their cell (0.6): neighbour cells decide
    "repeat_wide_limited": (
        {"type": "sdf_sphere", "radius": 0.45, "repeat": [0.6, 0, 0.6], "repeat_count": [2, 0, 1]},
        lambda q: sdf64.repeat(lambda x: sphere64(x, 0.45), q, [0.6, 0, 0.6], [2, 0, 1]),
        [0, 0, 0], 1.8, 1.0, None),
    "repeat_infinite": (
        {"type": "sdf_box", "half_extents": [0.2, 0.3, 0.2], "repeat": [1.0, 0, 0.7]},
        lambda q: sdf64.repeat(lambda x: ref.sdf_box64(x, np.array([0.2, 0.3, 0.2])), q,
                               [1.0, 0, 0.7]),
        [0.3, 0, 0.1], 1.5, 1.0, (0.0, 8.0)),
    "repeat_3d_wide": (
        {"type": "sdf_sphere", "radius": 0.5, "repeat": [0.8, 0.8, 0.8], "repeat_count": [1, 1, 1]},
        lambda q: sdf64.repeat(lambda x: sphere64(x, 0.5), q, [0.8] * 3, [1, 1, 1]),
        [0, 0, 0], 1.6, 1.0, None),
    "elongate": (
        {"type": "sdf_torus", "major_radius": 0.5, "minor_radius": 0.2, "elongate": [0.3, 0.0, 0.1]},
        lambda q: ref.sdf_torus64(sdf64.elongate(q, [0.3, 0, 0.1]), 0.5, 0.2),
        [0, 0, 0], 1.0, 1.0, None),
    "twist": (
        {"type": "sdf_box", "half_extents": [0.5, 1.0, 0.25], "twist": 1.2},
        lambda q: ref.sdf_box64(sdf64.twist(q, 1.2), np.array([0.5, 1.0, 0.25])),
        [0, 0, 0], 1.1, 2.0, None),
    "bend": (
        {"type": "sdf_box", "half_extents": [1.0, 0.2, 0.3], "bend": 0.6},
        lambda q: ref.sdf_box64(sdf64.bend(q, 0.6), np.array([1.0, 0.2, 0.3])),
        [0, 0, 0], 1.1, 1.8, None),
    "round_onion": (
        {"type": "sdf_box", "half_extents": [0.5, 0.4, 0.3], "round": 0.1, "onion": 0.05},
        lambda q: np.abs(ref.sdf_box64(q, np.array([0.5, 0.4, 0.3])) - 0.1) - 0.05,
        [0, 0, 0], 0.9, 1.0, None),
    "distorted_twisted_repeated": (
        {"type": "sdf_sphere", "radius": 0.3, "distort_alpha": 4.0, "distort_beta": 0.05,
         "twist": 0.8, "repeat": [0.7, 0, 0], "repeat_count": [1, 0, 0],
         "to_world": T().rotate([0, 1, 0], 30).scale(1.2)},
        None, [0, 0, 0], 1.3, 2.0, None),
}


def _field(name):
    shape, F, target, spread, L, span = CASES[name]
    if name == "distorted_twisted_repeated":
        m = np.array(shape["to_world"].matrix, float)

        def inner(x):
            return sphere64(ref.distort(sdf64.twist(x, 0.8), 4.0, 0.05), 0.3)

        def F(p):
            return 1.2 * sdf64.repeat(inner, sdf64.local(p, m), [0.7, 0, 0], [1, 0, 0])
    return shape, F, target, spread, L, span


@pytest.mark.parametrize("name", list(CASES))
def test01_hits_where_the_float64_field_is_crossed(name):
    shape, F, target, spread, L, span = _field(name)
    rays = sdf64.rays_down(1500) if span else None    # an infinite field: from outside it
    result = sdf64.compare_hits(scene_of(shape), F, target, spread, 4.0, lipschitz=L,
                                t_range=span, rays=rays)
    sdf64.assert_matches(result)


def test02_a_register_sdf_shape_takes_the_modifiers():
    from mitsdf.shapes.primitives import safe_norm

    def pill(q, half, radius):      # a segment along x, thickened: a user's capsule
        x = dr.clip(q.x, -half, half)
        return safe_norm(mi.Vector3f(q.x - x, q.y, q.z)) - radius
    name = "test_modifiers_pill"
    if name not in mitsdf.shapes.user_sdf.registered():
        mitsdf.register_sdf(name, pill, params={"half": 0.4, "radius": 0.15},
                            bounds=lambda v: ([-v["half"] - v["radius"], -v["radius"],
                                               -v["radius"]], [v["half"] + v["radius"],
                                                               v["radius"], v["radius"]]))

    def pill64(q):
        x = np.clip(q[:, 0], -0.4, 0.4)
        return np.linalg.norm(np.stack([q[:, 0] - x, q[:, 1], q[:, 2]], 1), axis=1) - 0.15
    shape = {"type": name, "bend": 0.7, "round": 0.05, "repeat": [0, 0.5, 0],
             "repeat_count": [0, 2, 0]}

    def F(p):
        return sdf64.repeat(lambda x: pill64(sdf64.bend(x, 0.7)), p, [0, 0.5, 0], [0, 2, 0]) - 0.05
    result = sdf64.compare_hits(scene_of(shape), F, [0, 0, 0], 1.3, 4.0, lipschitz=1.5)
    sdf64.assert_matches(result)


def test03_twist_and_bend_factors_bound_the_gradient_everywhere_a_march_can_evaluate():
    """|grad f| <= L (the record's factor) at points of the clipping box, of the soft-shadow
    box beyond it and of the repetition's neighbour cells: no step can cross the surface."""
    rng = np.random.default_rng(3)
    for shape in (CASES["twist"][0], CASES["bend"][0], CASES["distorted_twisted_repeated"][0],
                  {"type": "sdf_box", "half_extents": [0.6, 0.6, 0.2], "twist": 2.0, "bend": 1.0}):
        rec = mitsdf.sdf_shapes(scene_of(shape))[0].record
        L = 1.0 / float(rec.values["inv_lipschitz"][0])
        lo = np.array(rec.values["shadow_lo"]).ravel() if "shadow_lo" in rec.values else None
        hi = np.array(rec.values["shadow_hi"]).ravel()
        q = lo + (hi - lo) * rng.uniform(size=(20000, 3))
        x = kernel_data.from_numpy(mi.Vector3f, *q.T)
        dr.enable_grad(x)
        f = rec.local_distance(x)
        dr.backward_from(f)
        g = np.linalg.norm(np.stack([np.array(c) for c in dr.grad(x)], 1), axis=1)
        assert np.all(np.isfinite(g))
        assert g.max() <= L * 1.001, (shape, g.max(), L)
        assert g.max() > 0.5 * L / (1 + np.sqrt(3) * 0.2)   # the factor is not wildly loose


def test04_bounds():
    def bound(shape):
        return mitsdf.sdf_shapes(scene_of(shape))[0].record.bound
    b = bound({"type": "sdf_sphere", "radius": 0.5, "elongate": [1.0, 0, 0]})
    assert b[0] == "box" and abs(float(b[2].x[0]) - 1.5) < 5e-3
    b = bound({"type": "sdf_sphere", "radius": 0.5, "round": 0.2, "onion": 0.1})
    assert abs(float(b[2].y[0]) - 0.8) < 5e-3
    b = bound({"type": "sdf_sphere", "radius": 0.5, "repeat": [2, 0, 0], "repeat_count": [3, 0, 0]})
    pad = 1e-3 * 6.5     # make_record pads a box by 1e-3 of its largest coordinate
    assert b[0] == "box" and abs(float(b[2].x[0]) - 6.5 - pad) < 1e-5
    assert abs(float(b[2].z[0]) - 0.5 - pad) < 1e-5
    assert bound({"type": "sdf_sphere", "repeat": [2, 0, 2]})[0] == "slab"
    assert bound({"type": "sdf_sphere", "repeat": [2, 2, 2]})[0] == "slab"   # unbounded: "all"
    b = bound({"type": "sdf_sphere", "repeat": [2, 2, 2]})
    assert not np.isfinite(float(b[3][0]))


def _ops(shape):
    scene = mi.load_dict({"type": "scene", "integrator": {"type": "sdf_phong"},
                          "sensor": {"type": "perspective", "film": {
                              "type": "hdrfilm", "width": 8, "height": 8},
                              "to_world": T().look_at([0, 0, -4], [0, 0, 0], [0, 1, 0])},
                          "s": shape})
    dr.kernel_history()
    dr.eval(mi.render(scene, spp=1))
    return sum(e.get("operation_count", 0) for e in dr.kernel_history()
               if e["type"] == dr.KernelType.JIT)


def test05_a_modifier_at_its_default_adds_no_instruction():
    dr.set_flag(dr.JitFlag.KernelHistory, True)
    try:
        plain = _ops({"type": "sdf_sphere", "radius": 0.5, "distort_beta": 0.1,
                      "distort_alpha": 3.0})
        defaults = _ops({"type": "sdf_sphere", "radius": 0.5, "distort_beta": 0.1,
                         "distort_alpha": 3.0, "repeat": [0, 0, 0], "elongate": [0, 0, 0],
                         "twist": 0.0, "bend": 0.0, "round": 0.0, "onion": 0.0})
        twisted = _ops({"type": "sdf_sphere", "radius": 0.5, "distort_beta": 0.1,
                        "distort_alpha": 3.0, "twist": 0.5})
    finally:
        dr.set_flag(dr.JitFlag.KernelHistory, False)
    assert plain > 0 and defaults == plain, (plain, defaults)
    assert twisted > plain


def test06_modifier_values_are_traversable_and_edits_follow():
    scene = scene_of({"type": "sdf_sphere", "radius": 0.5})
    params = mi.traverse(scene)
    for k in ("repeat", "elongate", "twist", "bend", "round", "onion"):
        assert f"s.{k}" in params
        # At their defaults repeat (no copies) and onion (the solid itself) have no derivative.
        fixed = bool(params.flags(f"s.{k}") & mi.ParamFlags.NonDifferentiable)
        assert fixed == (k in ("repeat", "onion")), k
    ray = mi.Ray3f(mi.Point3f(0, 0, -4), mi.Vector3f(0, 0, 1))
    assert abs(mitsdf.ray_intersect(scene, ray).t[0] - 3.5) < 1e-5
    params["s.round"] = 0.25
    params.update()
    assert abs(mitsdf.ray_intersect(scene, ray).t[0] - 3.25) < 1e-5
    params["s.round"] = -0.1
    with pytest.raises(Exception, match="round"):
        params.update()
    assert float(params["s.round"][0]) == 0.25
    assert abs(mitsdf.ray_intersect(scene, ray).t[0] - 3.25) < 1e-5


@pytest.mark.parametrize("key,shape", [
    ("twist", {"type": "sdf_box", "half_extents": [0.5, 1.0, 0.25], "twist": 0.6}),
    ("round", {"type": "sdf_box", "half_extents": [0.5, 0.4, 0.3], "round": 0.1}),
    ("elongate", {"type": "sdf_sphere", "radius": 0.4, "elongate": [0.3, 0.1, 0.0]}),
    ("repeat", {"type": "sdf_sphere", "radius": 0.3, "repeat": [0.5, 0, 0], "repeat_count": [1, 0, 0]}),
])
def test07_interior_derivatives_of_modifier_values_match_central_differences(key, shape):
    scene = scene_of(shape)
    u, v = np.meshgrid(np.linspace(-0.7, 0.7, 24), np.linspace(-0.7, 0.7, 16))
    ray = mi.Ray3f(kernel_data.from_numpy(mi.Point3f, u.ravel(), v.ravel(), np.full(u.size, -4.0)),
                   dr.normalize(mi.Vector3f(0.1, -0.05, 1.0)))
    name = "s." + key
    vector = isinstance(mi.traverse(scene)[name], mi.Vector3f)
    ad, fd, ok = dt_ad_and_fd(scene, name, ray, vector_axis=0 if vector else None)
    sig = ok & (np.abs(fd) > 1e-2)
    assert sig.sum() > 40, sig.sum()
    rel = np.abs(ad[sig] - fd[sig]) / np.abs(fd[sig])
    assert np.median(rel) <= 1e-2, np.median(rel)


@pytest.mark.parametrize("name", ["twist", "repeat_wide_limited"])
def test08_the_shared_reference_is_march_first_root_and_clear_rays(name):
    """sdf64.first_root_and_clear (one sampling, F skipped where a coarse sample proves the
    answer) gives what the two reference functions give on their own."""
    _, F, target, spread, L, _ = _field(name)
    rng = np.random.default_rng(11)
    o, d = ref.rays_at(rng, 300, np.asarray(target, float), spread, 4.0)
    t0, t1 = 4.0 - spread - 0.5, 4.0 + spread + 0.5
    t_ref, _ = ref.march_first_root(F, o, d, t0, t1, 3e-3)
    robust = ref.clear_rays(lambda p: F(p) / L, o, d, t_ref, t1, 3e-3, t_start=t0)
    t, clear = sdf64.first_root_and_clear(F, o, d, t0, t1, 3e-3, L)
    assert np.array_equal(np.isfinite(t), np.isfinite(t_ref)) and np.array_equal(clear, robust)
    hit = np.isfinite(t)
    assert hit.sum() > 100 and np.max(np.abs(t[hit] - t_ref[hit])) <= 1e-12
