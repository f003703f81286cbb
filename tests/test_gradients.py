"""Geometry gradients of SDF hits: traversal flags, Mitsuba's differentiable-interaction tests
of its sphere ported to sdf_sphere, ray-level and per-pixel finite differences, forward vs
reverse mode, and an Adam step.

The march is detached; a hit is attached by implicit differentiation
(``mitsdf.trace.shape_trace.attach_hit``). Silhouettes are not differentiated (issue 9 section 3):
per-pixel checks keep the pixels whose finite differences are steady under halving the step,
which a moving silhouette's are not (they grow as 1/h).
"""

import drjit as dr
import mitsuba as mi
import numpy as np
import pytest

import mitsdf
from mitsdf.platform import kernel_data
from mitsdf.trace import query

T = mi.ScalarTransform4f


def scene_of(shape, **extra):
    return mi.load_dict(dict({"type": "scene", "s": shape}, **extra))


def sphere_scene():
    return scene_of({"type": "sdf_sphere"})


def forward(param, out):
    dr.forward(param)
    return dr.grad(out)


# ---- traversal --------------------------------------------------------------------------------

def test01_traverse_flags():
    params = mi.traverse(mi.load_dict({"type": "scene", "s": {
        "type": "sdf_sphere", "distort_alpha": 2.0, "distort_beta": 0.1, "distort_axes": "xy",
        "remap_gamma": 1.0, "remap_delta": -0.3, "remap_epsilon": 0.3},
        "p": {"type": "sdf_plane", "uv_scale": 2.0}, "t": {"type": "sdf_torus"},
        "b": {"type": "sdf_box"}, "e": {"type": "sdf_ellipsoid"}}))
    diff = [k for k in params.keys() if not params.flags(k) & mi.ParamFlags.NonDifferentiable]
    for key in ("s.radius", "s.center", "s.to_world", "s.distort_alpha", "s.distort_beta",
                "s.remap_gamma", "s.remap_delta", "s.remap_epsilon", "p.normal", "p.offset",
                "t.major_radius", "t.minor_radius", "b.half_extents", "e.radii"):
        assert key in diff, key
    assert "p.uv_scale" in params and "p.uv_scale" not in diff
    assert not any("distort_axes" in k for k in params.keys())


# ---- Mitsuba's src/shapes/tests/test_sphere.py, test06-test08, on sdf_sphere ---------------------
# (pi.compute_surface_interaction and shape.ray_intersect would reach the carrier mesh: the
# shape's own compute_surface_interaction and mitsdf.ray_intersect stand in for them.)

def test02_differentiable_surface_interaction_ray_forward():
    scene = sphere_scene()
    shape = mitsdf.sdf_shapes(scene)[0]
    ray = mi.Ray3f(mi.Vector3f(0.0, -10.0, 0.0), mi.Vector3f(0.0, 1.0, 0.0))
    pi = shape.ray_intersect_preliminary(ray)
    dr.enable_grad(ray.o)
    dr.enable_grad(ray.d)

    si = shape.compute_surface_interaction(ray, pi)
    assert dr.allclose(forward(ray.o.x, si.p * 1.0), [1, 0, 0])
    si = shape.compute_surface_interaction(ray, pi)
    assert dr.allclose(forward(ray.o.z, si.p * 1.0), [0, 0, 1])
    si = shape.compute_surface_interaction(ray, pi)
    assert dr.allclose(forward(ray.o.y, si.t * 1.0), -1)
    si = shape.compute_surface_interaction(ray, pi)
    assert dr.allclose(forward(ray.d.x, si.p * 1.0), [9, 0, 0])

    si = mitsdf.ray_intersect(scene, ray)
    assert dr.allclose(forward(ray.o.x, si.uv * 1.0), [1 / (2.0 * dr.pi), 0])
    si = mitsdf.ray_intersect(scene, ray)
    assert dr.allclose(forward(ray.o.z, si.uv * 1.0), [0, -2 / (2.0 * dr.pi)])
    si = mitsdf.ray_intersect(scene, ray)
    assert dr.allclose(forward(ray.o.x, si.n * 1.0), [1, 0, 0])
    si = mitsdf.ray_intersect(scene, ray)
    assert dr.allclose(forward(ray.o.z, si.n * 1.0), [0, 0, 1])


def test03_differentiable_surface_interaction_ray_backward():
    scene = sphere_scene()
    shape = mitsdf.sdf_shapes(scene)[0]
    ray = mi.Ray3f(mi.Vector3f(0.0, 0.0, -10.0), mi.Vector3f(0.0, 0.0, 1.0))
    pi = shape.ray_intersect_preliminary(ray)
    dr.enable_grad(ray.o)

    si = shape.compute_surface_interaction(ray, pi)
    dr.backward(si.p.x)
    assert dr.allclose(dr.grad(ray.o), [1, 0, 0])

    dr.set_grad(ray.o, 0.0)
    si = shape.compute_surface_interaction(ray, pi)
    dr.backward(si.t)
    assert dr.allclose(dr.grad(ray.o), [0, 0, -1])


def test04_differentiable_surface_interaction_ray_forward_follow_shape():
    scene = sphere_scene()
    params = mi.traverse(scene)

    def hit(to_world, ray, flags=mi.RayFlags.All):
        theta = mi.Float(0.0)
        dr.enable_grad(theta)
        params["s.to_world"] = to_world(theta)
        params.update()
        si = mitsdf.ray_intersect(scene, ray, flags)
        dr.forward(theta)
        return si

    # 00: DetachShape and a still ray: no gradient at all.
    ray = mi.Ray3f(mi.Vector3f(0, 0, -2), mi.Vector3f(0, 0, 1))
    si = hit(lambda th: mi.Transform4f().scale(1 + th), ray,
             mi.RayFlags.All | mi.RayFlags.DetachShape)
    for v in (si.p, si.t, si.n, si.uv):
        assert dr.allclose(dr.grad(v), 0.0)

    # 01: an inflating sphere: the hit moves back along the ray; n and uv stay.
    si = hit(lambda th: mi.Transform4f().scale(1 + th), ray)
    assert dr.allclose(dr.grad(si.t), -1)
    assert dr.allclose(dr.grad(si.p), [0, 0, -1])
    assert dr.allclose(dr.grad(si.n), 0)
    assert dr.allclose(dr.grad(si.uv), 0)

    # 02: FollowShape on a translating sphere: the point moves with the pole.
    si = hit(lambda th: mi.Transform4f().translate([th, 0.0, 0.0]), ray,
             mi.RayFlags.All | mi.RayFlags.FollowShape)
    assert dr.allclose(dr.grad(si.p), [1.0, 0.0, 0.0])
    assert dr.allclose(dr.grad(si.n), 0.0)
    assert dr.allclose(dr.grad(si.uv), 0.0)

    # 03: FollowShape on a rotating sphere: point and normal follow the rotation.
    si = hit(lambda th: mi.Transform4f().rotate([0, 1, 0], 90 * th), ray,
             mi.RayFlags.All | mi.RayFlags.FollowShape)
    assert dr.allclose(dr.grad(si.p), [-dr.pi / 2.0, 0.0, 0.0])
    assert dr.allclose(dr.grad(si.n), [-dr.pi / 2.0, 0.0, 0.0])
    assert dr.allclose(dr.grad(si.uv), 0.0)

    # 04: without FollowShape a rotating sphere moves only its uv.
    ray = mi.Ray3f(mi.Vector3f(0.0, -2.0, 0.0), mi.Vector3f(0.0, 1.0, 0.0))
    si = hit(lambda th: mi.Transform4f().rotate([1, 0, 0], 90 * th), ray)
    assert dr.allclose(dr.grad(si.p), 0.0, atol=1e-6)
    assert dr.allclose(dr.grad(si.n), 0.0, atol=1e-6)
    assert dr.allclose(dr.grad(si.uv), [0.0, -0.5])


# ---- to_world, leaks, the broad phase --------------------------------------------------------

def test05_to_world_translation_gradient_is_minus_one():
    """Issue 9: "the to_world gradient is 0 where it should be -1": a sphere translated
    towards the camera along the ray, forward and reverse."""
    scene = sphere_scene()
    params = mi.traverse(scene)
    ray = mi.Ray3f(mi.Vector3f(0.2, 0.1, -5.0), mi.Vector3f(0, 0, 1))
    theta = mi.Float(0.0)
    dr.enable_grad(theta)
    params["s.to_world"] = mi.Transform4f().translate([0.0, 0.0, -theta])
    params.update()
    si = mitsdf.ray_intersect(scene, ray)
    assert dr.allclose(forward(theta, si.t * 1.0), -1.0)
    params["s.to_world"] = mi.Transform4f().translate([0.0, 0.0, -theta])
    params.update()
    dr.backward(mitsdf.ray_intersect(scene, ray).t)
    assert dr.allclose(dr.grad(theta), -1.0)


def test06_normal_does_not_leak_into_parameters():
    """The normal's own gradient (reverse-mode AD on the distance) must not reach a
    grad-enabled parameter: after a hit and before any traversal of ours its gradient is 0, and
    backward from t gives exactly dt/dr = -1."""
    scene = sphere_scene()
    params = mi.traverse(scene)
    dr.enable_grad(params["s.radius"])
    params.update()
    ray = mi.Ray3f(mi.Vector3f(0, 0, -4), mi.Vector3f(0, 0, 1))
    si = mitsdf.ray_intersect(scene, ray)
    dr.eval(si)
    assert dr.grad(params["s.radius"])[0] == 0.0
    dr.backward(si.t)
    assert dr.allclose(dr.grad(params["s.radius"]), -1.0)


def test07_many_shapes_differentiate_per_shape():
    """With >= BROAD_PHASE_MIN box-bounded shapes the broad phase traces the scene, except
    when a parameter has gradients enabled (its gathered arrays are detached)."""
    n = query.BROAD_PHASE_MIN
    scene = mi.load_dict(dict({"type": "scene"}, **{
        f"s{i}": {"type": "sdf_sphere", "radius": 0.4, "center": [1.0 * i, 0, 0]}
        for i in range(n)}))
    ray = mi.Ray3f(mi.Vector3f([1.0 * i for i in range(n)], 0.1, -5.0), mi.Vector3f(0, 0, 1))
    settings = mitsdf.TracerSettings()
    assert query._nearest(scene, ray, mi.Bool(True), settings)[5] is not None
    params = mi.traverse(scene)
    dr.enable_grad(params["s3.radius"])
    params.update()
    assert query._nearest(scene, ray, mi.Bool(True), settings)[5] is None
    si = mitsdf.ray_intersect(scene, ray)
    g = forward(params["s3.radius"], si.t * 1.0).numpy()
    expected = np.zeros(n)
    expected[3] = -0.4 / np.sqrt(0.4 ** 2 - 0.1 ** 2)   # d t / d r on the sphere: -r / sqrt(r^2 - b^2)
    assert np.allclose(g, expected, rtol=1e-4, atol=1e-6)


# ---- ray-level finite differences, every geometric parameter -------------------------------

RAY_CASES = [  # shape, parameter key, how to perturb it
    ({"type": "sdf_sphere", "radius": 0.8, "distort_alpha": 3.0, "distort_beta": 0.1}, "radius"),
    ({"type": "sdf_sphere", "radius": 0.8, "distort_alpha": 3.0, "distort_beta": 0.1}, "distort_alpha"),
    ({"type": "sdf_sphere", "radius": 0.8, "distort_alpha": 3.0, "distort_beta": 0.1}, "distort_beta"),
    ({"type": "sdf_sphere", "radius": 0.8, "distort_alpha": 3.0}, "distort_beta"),   # from beta = 0
    ({"type": "sdf_sphere", "radius": 0.8, "distort_alpha": 3.0, "distort_beta": 0.1}, "center.x"),
    ({"type": "sdf_sphere", "radius": 0.25, "remap_gamma": 1.0, "remap_delta": -0.3,
      "remap_epsilon": 0.3}, "radius"),
    ({"type": "sdf_sphere", "radius": 0.25, "remap_gamma": 1.0, "remap_delta": -0.3,
      "remap_epsilon": 0.3}, "remap_gamma"),
    ({"type": "sdf_sphere", "radius": 0.25, "distort_alpha": 2.0, "distort_beta": 0.1,
      "remap_gamma": 1.0, "remap_delta": -0.3, "remap_epsilon": 0.3}, "remap_epsilon"),
    ({"type": "sdf_torus", "major_radius": 0.7, "minor_radius": 0.3,
      "to_world": T().rotate([1, 0, 0], 60)}, "minor_radius"),
    ({"type": "sdf_torus", "major_radius": 0.7, "minor_radius": 0.3,
      "to_world": T().rotate([1, 0, 0], 60)}, "major_radius"),
    ({"type": "sdf_box", "half_extents": [0.6, 0.5, 0.4],
      "to_world": T().rotate([1, 1, 0], 30)}, "half_extents.y"),
    ({"type": "sdf_ellipsoid", "radii": [0.9, 0.6, 0.5]}, "radii.x"),
    ({"type": "sdf_plane", "normal": [0.2, 0.3, -1.0], "offset": 0.5}, "offset"),
    ({"type": "sdf_plane", "normal": [0.2, 0.3, -1.0], "offset": 0.5}, "normal.x"),
    ({"type": "sdf_plane", "normal": [0.2, 0.3, -1.0], "offset": 0.5, "distort_alpha": 3.0,
      "distort_beta": 0.05}, "normal.y"),
    ({"type": "sdf_sphere", "radius": 0.8, "distort_alpha": 3.0, "distort_beta": 0.1,
      "to_world": T().rotate([0, 1, 0], 20)}, "to_world.rotation"),
]


def _perturbed(params, key, base, x):
    """The parameter ``key`` of the scene set to base + x along the case's direction."""
    name, _, part = key.partition(".")
    if name == "to_world":
        return mi.Transform4f().rotate([0.3, 1, 0.2], x * 57.29578) @ base
    if part:
        e = mi.Vector3f([1.0 if c == part else 0.0 for c in "xyz"])
        return type(base)(base + x * e)
    return type(base)(base + x)


@pytest.mark.parametrize("shape, key", RAY_CASES, ids=[f"{s['type']}-{k}" for s, k in RAY_CASES])
def test08_ray_level_finite_differences(shape, key):
    """d t / d theta and d n / d theta of mitsdf.ray_intersect against central differences
    of the detached hit, on a grid of rays through the shape (hits only, away from
    silhouettes: both differences agree)."""
    scene = scene_of(shape)
    params = mi.traverse(scene)
    name = "s." + key.partition(".")[0]
    base = type(params[name])(params[name])
    u, v = np.meshgrid(np.linspace(-0.7, 0.7, 24), np.linspace(-0.7, 0.7, 24))
    ray = mi.Ray3f(kernel_data.from_numpy(mi.Point3f, u.ravel(), v.ravel(), np.full(u.size, -4.0)),
                   dr.normalize(mi.Vector3f(0.1, -0.05, 1.0)))

    def at(x):
        params[name] = _perturbed(params, key, base, mi.Float(x))
        params.update()
        si = mitsdf.ray_intersect(scene, ray)
        return np.array(si.t, np.float64), np.array(si.n, np.float64)

    h = 1e-3
    (tp, np_), (tm, nm) = at(h), at(-h)
    (tp2, np2), (tm2, nm2) = at(h / 2), at(-h / 2)
    ok = np.isfinite(tp) & np.isfinite(tm) & np.isfinite(tp2) & np.isfinite(tm2)
    tp, tm, tp2, tm2 = (np.where(ok, x, 0.0) for x in (tp, tm, tp2, tm2))
    fd_t, fd_t2 = (tp - tm) / (2 * h), (tp2 - tm2) / h
    fd_n, fd_n2 = (np_ - nm) / (2 * h), (np2 - nm2) / h

    theta = mi.Float(0.0)
    dr.enable_grad(theta)
    params[name] = _perturbed(params, key, base, theta)
    params.update()
    si = mitsdf.ray_intersect(scene, ray)
    dr.forward(theta)
    ad_t, ad_n = np.array(dr.grad(si.t)), np.array(dr.grad(si.n))
    params[name] = base
    params.update()

    ok &= np.abs(fd_t - fd_t2) <= 2e-3 * (1 + np.abs(fd_t))
    ok &= np.all(np.abs(fd_n - fd_n2) <= 5e-3 * (1 + np.abs(fd_n)), axis=0)
    assert ok.sum() > 50
    assert np.abs(fd_t[ok]).max() > 1e-2   # the parameter moves the surface
    assert np.allclose(ad_t[ok], fd_t[ok], rtol=1e-2, atol=2e-3)
    assert np.allclose(ad_n[:, ok], fd_n[:, ok], rtol=1e-2, atol=5e-3)


# ---- renders: per-pixel finite differences, forward vs reverse --------------------------------

RES = 32


def render_scene(shape, integrator="sdf_phong"):
    integ = ({"type": "sdf_phong", "shadows": "none"} if integrator == "sdf_phong"
             else {"type": integrator, "max_depth": 2})
    # A point light: flat faces (the box's) shade with position too.
    return scene_of(shape, integrator=integ, light={
        "type": "point", "position": [1.0, 1.2, 2.0], "intensity": 6.0},
        sensor={"type": "orthographic",
                "to_world": T().look_at([0, 0, 5], [0, 0, 0], [0, 1, 0]) @ T().scale([1.3, 1.3, 1]),
                "film": {"type": "hdrfilm", "width": RES, "height": RES, "pixel_format": "rgb",
                         "rfilter": {"type": "box"}},
                # pixel centres: every render (primal, forward, reverse) sees the same rays
                "sampler": {"type": "stratified", "sample_count": 1, "jitter": False}})


DISTORTED = {"type": "sdf_sphere", "radius": 0.8, "distort_alpha": 3.0, "distort_beta": 0.08,
             "center": [0.05, -0.05, 0.0]}
PIXEL_CASES = [
    (DISTORTED, "radius"), (DISTORTED, "center.y"), (DISTORTED, "distort_alpha"),
    (DISTORTED, "distort_beta"),
    ({"type": "sdf_torus", "major_radius": 0.7, "minor_radius": 0.3,
      "to_world": T().rotate([1, 0, 0], 60)}, "minor_radius"),
    ({"type": "sdf_box", "half_extents": [0.6, 0.5, 0.4], "to_world": T().rotate([1, 1, 0], 30)},
     "half_extents.y"),
]


def _fd_and_forward(scene, key, h):
    params = mi.traverse(scene)
    name = "s." + key.partition(".")[0]
    base = type(params[name])(params[name])

    def img(x):
        params[name] = _perturbed(params, key, base, mi.Float(x))
        params.update()
        return np.array(mi.render(scene, spp=1), np.float64)

    fd = (img(h) - img(-h)) / (2 * h)
    fd2 = (img(h / 2) - img(-h / 2)) / h
    theta = mi.Float(0.0)
    dr.enable_grad(theta)
    params[name] = _perturbed(params, key, base, theta)
    params.update()
    image = mi.render(scene, params, spp=1)
    dr.forward(theta)
    return fd, fd2, np.array(dr.grad(image))


@pytest.mark.parametrize("shape, key", PIXEL_CASES,
                         ids=[f"{s['type']}-{k}" for s, k in PIXEL_CASES])
def test09_pixels_match_finite_differences(shape, key):
    """sdf_phong's forward derivative per pixel against central differences: median relative
    error <= 2% over the pixels where |FD| is above noise and FD with h and h/2 agree (which
    excludes the silhouettes); the FD noise itself is shown small there."""
    fd, fd2, ad = _fd_and_forward(render_scene(shape), key, 2e-3)
    steady = (np.abs(fd) > 1e-2) & (np.abs(fd - fd2) <= 0.02 * np.abs(fd))
    assert steady.sum() >= 100
    noise = np.median(np.abs(fd - fd2)[steady] / np.abs(fd[steady]))
    err = np.median(np.abs(ad - fd)[steady] / np.abs(fd[steady]))
    assert noise < 2e-3, noise
    assert err <= 0.02, (err, noise)


def _derivative(scene, key, weights, mode):
    """d sum(image * weights) / d key, by reverse or forward mode through mi.render."""
    params = mi.traverse(scene)
    name = "s." + key
    dr.enable_grad(params[name])
    params.update()
    image = mi.render(scene, params, spp=1)
    if mode == "reverse":
        dr.backward(dr.sum(image * mi.TensorXf(weights), axis=None))
        return np.array(dr.grad(params[name]))
    dr.forward(params[name])
    return np.sum(np.array(dr.grad(image)) * weights)


@pytest.mark.parametrize("integrator", [
    "sdf_phong",
    "sdf_path"])
@pytest.mark.parametrize("key", ["radius", "distort_beta"])
def test10_forward_equals_reverse(integrator, key):
    """The same geometry derivative of a weighted image sum in forward and reverse mode
    (render_forward / render_backward through mi.render), within 1e-3 relative."""
    weights = np.random.default_rng(3).uniform(0.5, 1.5, (RES, RES, 3))
    fwd = _derivative(render_scene(DISTORTED, integrator), key, weights, "forward")
    rev = _derivative(render_scene(DISTORTED, integrator), key, weights, "reverse")
    assert abs(fwd) > 1.0
    assert abs(fwd - rev[0]) <= 1e-3 * abs(fwd), (fwd, rev)


def test11_adam_step_on_radius():
    """mi.ad.Adam over a traversed radius: a step toward a smaller sphere's image changes the
    radius (validated by params.update()) and the render."""
    scene = render_scene(dict(DISTORTED, radius=0.6))
    target = mi.render(scene, spp=1)
    dr.eval(target)
    scene = render_scene(DISTORTED)
    params = mi.traverse(scene)
    opt = mi.ad.Adam(lr=0.02, params={"s.radius": params["s.radius"]})
    params.update(opt)
    before = np.array(mi.render(scene, params, spp=1))
    for _ in range(2):
        image = mi.render(scene, params, spp=1)
        dr.backward(dr.mean(dr.square(image - target), axis=None))
        opt.step()
        params.update(opt)
    radius = params["s.radius"][0]
    assert radius < 0.8 - 0.03
    after = np.array(mi.render(scene, spp=1))
    assert np.abs(after - before).max() > 0.05
    opt["s.radius"] = mi.Float(-0.1)
    with pytest.raises(Exception, match="radius"):
        params.update(opt)
