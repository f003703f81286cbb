"""mitsdf.trace.dispatch: the scene's BSDFs and emitters looked up from its own tables give what
Mitsuba's calls give (``si.bsdf()``, ``si.emitter(scene)``, ``mi.DirectionSample3f``), and a
render traces no BSDF of another scene."""

import numpy as np
import pytest

import drjit as dr
import mitsuba as mi

from mitsdf.platform import kernel_data
from mitsdf.trace import dispatch

T = mi.ScalarTransform4f


def _rgb(v):
    return {"type": "rgb", "value": v}


def _scene(n_bsdfs, environment=True):
    """SDF and native shapes, an area light on a native one; ``n_bsdfs`` distinct BSDFs."""
    assert n_bsdfs >= 1
    def kind(i):   # distinct for every i (Mitsuba's loader merges identical objects)
        g = 0.02 * i
        return [{"type": "diffuse", "reflectance": _rgb([0.2, 0.4, g])},
                {"type": "phong", "diffuse_reflectance": _rgb([0.5, 0.3, g])},
                {"type": "roughconductor", "alpha": 0.3 + g},
                {"type": "conductor", "specular_reflectance": _rgb([0.9, 0.9, 0.5 + g])},
                {"type": "plastic", "diffuse_reflectance": _rgb([0.5, g, 0.5])}][i % 5]
    d = {"type": "scene"}
    if environment:
        d["env"] = {"type": "constant", "radiance": _rgb([0.3, 0.2, 0.1])}
    shared = {"type": "diffuse", "reflectance": _rgb([0.7, 0.7, 0.7]), "id": "shared"}
    d["shared"] = shared
    for i in range(max(n_bsdfs, 3)):   # the others and the lamp share one
        bsdf = kind(i) if i < n_bsdfs - 1 else {"type": "ref", "id": "shared"}
        d[f"s{i}"] = {"type": "sdf_sphere" if i % 2 else "sphere", "center": [3.0 * i, 0, 0],
                      "bsdf": bsdf}
    d["lamp"] = {"type": "rectangle", "to_world": T().translate([0, 5, 0]),
                 "bsdf": {"type": "ref", "id": "shared"},
                 "emitter": {"type": "area", "radiance": _rgb([4, 4, 4])}}
    return mi.load_dict(d)


def _interactions(scene, n=64, seed=3):
    """Interactions on random shapes of ``scene`` (every fourth lane a miss), random frames."""
    rng = np.random.default_rng(seed)
    shapes = scene.shapes()
    pick = rng.integers(0, len(shapes), n)
    miss = np.arange(n) % 4 == 3
    si = dr.zeros(mi.SurfaceInteraction3f, n)
    si.shape = dr.gather(mi.ShapePtr, mi.ShapePtr(shapes), mi.UInt32(pick), mi.Bool(~miss))
    si.t = kernel_data.from_numpy(mi.Float, np.where(miss, np.inf, rng.uniform(1, 5, n)))
    si.p = kernel_data.from_numpy(mi.Point3f, *rng.normal(size=(3, n)))
    n_world = dr.normalize(kernel_data.from_numpy(mi.Vector3f, *rng.normal(size=(3, n))))
    si.n = n_world
    si.sh_frame = mi.Frame3f(n_world)
    si.uv = kernel_data.from_numpy(mi.Point2f, *rng.uniform(size=(2, n)))
    wi = rng.normal(size=(3, n))
    wi[2] = np.abs(wi[2])
    si.wi = dr.normalize(kernel_data.from_numpy(mi.Vector3f, *wi))
    wo = kernel_data.from_numpy(mi.Vector3f, *np.abs(rng.normal(size=(3, n))))
    return si, mi.Vector3f(dr.normalize(wo))


def _same(a, b):
    if isinstance(a, tuple):
        for x, y in zip(a, b):
            _same(x, y)
        return
    for field in getattr(a, "DRJIT_STRUCT", {}) or ():
        _same(getattr(a, field), getattr(b, field))
    if not getattr(a, "DRJIT_STRUCT", None):
        np.testing.assert_allclose(np.array(a), np.array(b), rtol=1e-6, atol=1e-7)


def test00_many_bsdfs_are_left_to_mitsubas_calls():
    """Above SWITCH_MAX BSDFs the lookup is Mitsuba's own (nothing of mitsdf to compare)."""
    scene = _scene(dispatch.SWITCH_MAX + 2)
    si, _ = _interactions(scene)
    assert isinstance(dispatch.SceneCalls(scene).bsdf(si), mi.BSDFPtr)


@pytest.mark.parametrize("n_bsdfs", [1, dispatch.INLINE_MAX, dispatch.INLINE_MAX + 2])
def test01_bsdf_methods_match_mitsuba(n_bsdfs):
    scene = _scene(n_bsdfs)
    si, wo = _interactions(scene)
    calls = dispatch.SceneCalls(scene)
    assert len({id(s.bsdf()) for s in scene.shapes()}) == n_bsdfs
    ours, theirs = calls.bsdf(si), si.bsdf()
    assert isinstance(ours, dispatch.SceneBSDF)
    ctx = mi.BSDFContext()
    active = kernel_data.from_numpy(mi.Bool, np.arange(dr.width(si)) % 5 != 1)
    u1, u2 = kernel_data.from_numpy(mi.Float, np.linspace(0.01, 0.99, dr.width(si))), mi.Point2f(0.3, 0.7)
    _same(ours.eval(ctx, si, wo, active), theirs.eval(ctx, si, wo, active))
    _same(ours.eval_pdf(ctx, si, wo), theirs.eval_pdf(ctx, si, wo))
    _same(ours.pdf(ctx, si, wo, active=active), theirs.pdf(ctx, si, wo, active))
    _same(ours.sample(ctx, si, u1, u2, active), theirs.sample(ctx, si, u1, u2, active))
    _same(ours.eval_diffuse_reflectance(si, active), theirs.eval_diffuse_reflectance(si, active))
    _same(ours.flags(), theirs.flags())


@pytest.mark.parametrize("environment", [True, False])
def test02_emitter_and_direction_sample_match_mitsuba(environment):
    scene = _scene(3, environment)
    si, _ = _interactions(scene)
    calls = dispatch.SceneCalls(scene)
    active = kernel_data.from_numpy(mi.Bool, np.arange(dr.width(si)) % 3 != 0)
    as_ids = lambda p: dr.reinterpret_array(mi.UInt32, p)   # noqa: E731
    _same(as_ids(calls.emitter(si, active)), as_ids(si.emitter(scene, active)))
    assert dr.any(calls.emitter(si) != None)   # noqa: E711 (the lamp is met)
    ref = dr.zeros(mi.SurfaceInteraction3f, dr.width(si))
    ref.p = mi.Point3f(0.1, -2.0, 0.3)
    ours, theirs = calls.direction_sample(si, ref), mi.DirectionSample3f(scene, si, ref)
    for field in ("p", "n", "uv", "time", "pdf", "delta", "d", "dist"):
        _same(getattr(ours, field), getattr(theirs, field))
    _same(as_ids(ours.emitter), as_ids(theirs.emitter))


class CountingBSDF(mi.BSDF):
    """A diffuse BSDF that counts the calls of its ``eval`` and ``sample`` (traced or not)."""
    calls = 0

    def __init__(self, props):
        super().__init__(props)
        self.m_flags = mi.BSDFFlags.DiffuseReflection | mi.BSDFFlags.FrontSide
        self.m_components = [self.m_flags]

    def _count(self):
        CountingBSDF.calls += 1

    def eval(self, ctx, si, wo, active=True):
        self._count()
        return dr.select(active & (mi.Frame3f.cos_theta(wo) > 0), 0.1 * wo.z, 0.0)

    def eval_pdf(self, ctx, si, wo, active=True):
        self._count()
        return self.eval(ctx, si, wo, active), dr.maximum(wo.z, 0.0) * dr.inv_pi

    def pdf(self, ctx, si, wo, active=True):
        return dr.maximum(wo.z, 0.0) * dr.inv_pi

    def sample(self, ctx, si, sample1, sample2, active=True):
        self._count()
        bs = dr.zeros(mi.BSDFSample3f)
        bs.wo = mi.warp.square_to_cosine_hemisphere(sample2)
        bs.pdf = mi.warp.square_to_cosine_hemisphere_pdf(bs.wo)
        bs.sampled_type = mi.UInt32(+mi.BSDFFlags.DiffuseReflection)
        return bs, mi.Color3f(0.3)

    def eval_diffuse_reflectance(self, si, active=True):
        self._count()
        return mi.Color3f(0.3)

    def to_string(self):
        return "CountingBSDF"


mi.register_bsdf("mitsdf_test_counting", CountingBSDF)


@pytest.mark.parametrize("own", [2, dispatch.INLINE_MAX + 2], ids=["inlined", "switch"])
@pytest.mark.parametrize("integrator", ["sdf_phong", "sdf_path"])
def test03_render_traces_no_other_scenes_bsdf(integrator, own):
    """Fails on Mitsuba's calls: ``si.bsdf()`` traces every BSDF alive in the process. The
    scene has ``own`` BSDFs, on SDF shapes and on a native rectangle."""
    other_ball = mi.load_dict({"type": "scene", "b": {
        "type": "sdf_sphere", "bsdf": {"type": "mitsdf_test_counting"}}})
    d = {"type": "scene", "integrator": {"type": integrator},
         "sensor": {"type": "perspective", "to_world": T().look_at([0, 0, 4], [0, 0, 0], [0, 1, 0]),
                    "film": {"type": "hdrfilm", "width": 8, "height": 8}},
         "floor": {"type": "rectangle", "to_world": T().translate([0, 0, -1]).scale(5)},
         "sun": {"type": "directional", "direction": [0, -1, -1]}}
    for i in range(own - 1):
        d[f"ball{i}"] = {"type": "sdf_sphere", "center": [i - own / 2, 0, 0], "radius": 0.4,
                         "bsdf": {"type": "diffuse", "reflectance": _rgb([0.1 + 0.05 * i] * 3)}}
    scene = mi.load_dict(d)
    assert len({id(s.bsdf()) for s in scene.shapes()}) == own
    CountingBSDF.calls = 0
    dr.eval(mi.render(scene, spp=1))
    assert CountingBSDF.calls == 0
    # ... while that scene's own render does call it.
    with dr.scoped_set_flag(dr.JitFlag.KernelHistory, False):
        dr.eval(mi.render(other_ball, sensor=scene.sensors()[0], integrator=scene.integrator(),
                          spp=1))
    assert CountingBSDF.calls > 0


def _natives(count):
    """SDF shapes beside ``count`` native shapes of Mitsuba's kinds (mesh, analytic)."""
    kinds = [lambda x: {"type": "sphere", "center": [x, 0, 0], "radius": 0.7},
             lambda x: {"type": "rectangle", "to_world": T().translate([x, 0, 0])},
             lambda x: {"type": "cube", "to_world": T().translate([x, 0, 0]).scale(0.5)},
             lambda x: {"type": "disk", "to_world": T().translate([x, 0, 0])},
             lambda x: {"type": "cylinder", "p0": [x, 0, -0.5], "p1": [x, 0, 0.5],
                        "radius": 0.4}]
    d = {"type": "scene", "ball": {"type": "sdf_sphere", "center": [0, 2, 0]}}
    for i in range(count):
        d[f"n{i}"] = kinds[i % len(kinds)](2.0 * i - count)
    return mi.load_dict(d)


def _lanes(value, n):
    """``value`` as an array of ``n`` lanes (a literal has one)."""
    a = np.array(value)
    return np.broadcast_to(a, a.shape[:-1] + (n,)) if a.shape[-1:] != (n,) else a


@pytest.mark.parametrize("flags", [mi.RayFlags.All, mi.RayFlags.Minimal,
                                   mi.RayFlags.All | mi.RayFlags.FollowShape],
                         ids=["all", "minimal", "follow"])
@pytest.mark.parametrize("count", [1, dispatch.INLINE_MAX + 2])
def test04_surface_interaction_matches_mitsuba(count, flags):
    scene = _natives(count)
    rng = np.random.default_rng(7)
    n = 4000
    o = kernel_data.from_numpy(mi.Point3f, *rng.uniform(-count - 1, count + 1, (3, n))) + \
        mi.Point3f(0, 0, 6)
    target = kernel_data.from_numpy(mi.Point3f, rng.uniform(-count - 1, count + 1, n),
                                    *rng.uniform(-1, 1, (2, n)))
    ray = mi.Ray3f(o, dr.normalize(target - o))
    pi = scene.ray_intersect_preliminary(ray)
    active = kernel_data.from_numpy(mi.Bool, np.arange(n) % 7 != 0)
    ours = dispatch.SceneCalls(scene).surface_interaction(pi, ray, flags, active)
    theirs = pi.compute_surface_interaction(ray, flags, active)
    hit = np.array(theirs.is_valid())
    assert hit.sum() > n // 10
    np.testing.assert_array_equal(np.array(ours.is_valid()), hit)
    for field in ("t", "p", "n", "uv", "dp_du", "dp_dv", "dn_du", "dn_dv", "wi", "time",
                  "prim_index", "duv_dx"):
        a, b = _lanes(getattr(ours, field), n), _lanes(getattr(theirs, field), n)
        np.testing.assert_allclose(a[..., hit], b[..., hit], rtol=1e-6, atol=1e-6, err_msg=field)
    for name in ("s", "t", "n"):
        a, b = _lanes(getattr(ours.sh_frame, name), n), _lanes(getattr(theirs.sh_frame, name), n)
        np.testing.assert_allclose(a[..., hit], b[..., hit], rtol=1e-6, atol=1e-6)
    as_ids = lambda p: np.array(dr.reinterpret_array(mi.UInt32, p))   # noqa: E731
    np.testing.assert_array_equal(as_ids(ours.shape), as_ids(theirs.shape))
    np.testing.assert_array_equal(as_ids(ours.instance), as_ids(theirs.instance))


def _interaction_ops(count):
    """Operations of the kernel that evaluates the native interactions of rays through a row
    of ``count`` rectangles (one class)."""
    d = {"type": "scene", "ball": {"type": "sdf_sphere", "center": [0, 3, 0]}}
    for i in range(count):
        d[f"r{i}"] = {"type": "rectangle", "to_world": T().translate([2.0 * i, 0, 0])}
    scene = mi.load_dict(d)
    x = dr.arange(mi.Float, 64) * (2.0 * count / 64)
    ray = mi.Ray3f(mi.Point3f(x, 0.1, 5.0), mi.Vector3f(0, 0, -1))
    pi = scene.ray_intersect_preliminary(ray)
    dr.eval(pi)
    with dr.scoped_set_flag(dr.JitFlag.KernelHistory, True):
        dr.kernel_history()
        si = dispatch.SceneCalls(scene).surface_interaction(pi, ray)
        assert np.array(si.is_valid()).sum() > 16
        dr.eval(si)
        history = dr.kernel_history()
    return max(k.get("operation_count", 0) for k in history)


def test05_shapes_of_one_class_compile_once():
    """The lookup's switch compiles the shapes of one class once, as Mitsuba's call does: its
    kernel does not grow with their number. (Each shape returned its own pointer, a literal
    that kept their bodies apart: 3 rectangles and a mesh gave 4673 operations on the Cornell
    box against Mitsuba's 4294, now 4224.)"""
    few, many = _interaction_ops(dispatch.INLINE_MAX + 1), _interaction_ops(3 * dispatch.INLINE_MAX)
    print(f"operations: {few} with {dispatch.INLINE_MAX + 1} rectangles, {many} with "
          f"{3 * dispatch.INLINE_MAX}")
    assert many == few
