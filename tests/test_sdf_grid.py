"""sdf_grid (issue 28, part 1): a grid of distance values as a mitsdf shape.

Against Mitsuba's own ``sdfgrid`` on the same data and ``to_world`` (hits), against
``sdf_sphere`` (a sampled sphere), derivatives in the data against finite differences (warp),
composition, loading from .npy and .vol, the broad phase, edits and refusals.
"""

import math

import drjit as dr
import mitsuba as mi
import numpy as np
import pytest

from mitsdf_studies import image_derivatives
from mitsdf_studies.rays import inward_rays, to_mi_ray
import mitsdf
from mitsdf.shapes import grid

T = mi.ScalarTransform4f


def sphere_grid(res, center=(0.5, 0.5, 0.5), radius=0.35):
    """Distance to a sphere at the vertices i / (res - 1) of the unit cube, data[z, y, x];
    ``res`` an int or (Z, Y, X)."""
    nz, ny, nx = (res,) * 3 if isinstance(res, int) else res
    z, y, xx = np.meshgrid(np.linspace(0, 1, nz), np.linspace(0, 1, ny), np.linspace(0, 1, nx),
                           indexing="ij")
    c = center
    return (np.sqrt((xx - c[0]) ** 2 + (y - c[1]) ** 2 + (z - c[2]) ** 2) - radius).astype(
        np.float32)


def lumpy_grid(shape=(20, 24, 28), seed=3):
    """An anisotropic grid (Z, Y, X differ) that is no distance field: a sphere plus bumps,
    scaled by 1.7 (|grad| about 1.7)."""
    nz, ny, nx = shape
    z, y, x = np.meshgrid(np.linspace(0, 1, nz), np.linspace(0, 1, ny), np.linspace(0, 1, nx),
                          indexing="ij")
    r = np.sqrt((x - 0.5) ** 2 + (y - 0.45) ** 2 + (z - 0.55) ** 2)
    bumps = 0.04 * np.sin(9 * x) * np.cos(7 * y) * np.sin(5 * z + 1)
    return (1.7 * (r - 0.33 + bumps)).astype(np.float32)


def rays(n, seed, radius=2.5, spread=0.6):
    """Rays from a sphere of ``radius`` towards random points within ``spread`` of 0."""
    return to_mi_ray(*inward_rays(n, seed, radius, spread))


def hits(scene, ray, ours=True):
    si = mitsdf.ray_intersect(scene, ray) if ours else scene.ray_intersect(ray)
    return np.array(si.is_valid()), np.array(si.t), np.array(si.n).T


def grid_shape(data, **kw):
    return dict({"type": "sdf_grid", "data": mi.TensorXf(data)}, **kw)


# Mitsuba 3.9.1's sdfgrid hits (almost) nothing under a rotation (it warns that to_world
# "shouldn't perform any rotations") and on a grid whose x and z resolutions differ (2 of
# 20,000 rays at a (20, 20, 24) grid that sdf_grid hits 2101 times, measured): the comparison
# uses a translation with a non-uniform scale and a grid of Z = X != Y. Axis order on X != Z
# is checked against sdf_sphere instead (test03).
PLACEMENT = T().translate([-0.3, 0.1, -0.5]).scale([1.1, 0.8, 1.3])
ROTATED = PLACEMENT @ T().rotate([1, 2, 0.5], 37.0)


def test01_hits_agree_with_sdfgrid():
    """Random rays at a non-distance grid (values scaled by 1.7, Y resolution not X's) under
    a non-uniformly scaled to_world: the same rays hit, nearest t within 1e-4 t, and the same
    normals (sdfgrid's are its interpolant's gradient too)."""
    data = lumpy_grid((20, 26, 20))
    ours = mi.load_dict({"type": "scene", "g": grid_shape(data, to_world=PLACEMENT)})
    theirs = mi.load_dict({"type": "scene", "g": {"type": "sdfgrid",
                                                  "grid": mi.TensorXf(data[..., None]),
                                                  "to_world": PLACEMENT}})
    ray = rays(20000, seed=1)
    v1, t1, n1 = hits(ours, ray)
    v2, t2, n2 = hits(theirs, ray, ours=False)
    assert v2.sum() > 3000
    # grazes of the surface may go either way: a handful of rays at most
    assert (v1 != v2).sum() <= 5, (v1 != v2).sum()
    both = v1 & v2
    rel = np.abs(t1[both] - t2[both]) / t2[both]
    print(f"hits {both.sum()}, disagree {(v1 != v2).sum()}, max |dt|/t {rel.max():.2e}, "
          f"p99 {np.quantile(rel, 0.99):.2e}")
    assert rel.max() <= 1e-4, rel.max()
    cos = np.sum(n1[both] * n2[both], axis=1)
    assert np.quantile(cos, 0.01) > 0.999, np.quantile(cos, 0.01)


def test02_lipschitz_is_the_interpolants_largest_gradient():
    """grid.lipschitz (the largest |grad| at the cells' corners) bounds |grad| of the
    interpolant at random points and is reached at a corner; the field is 1-Lipschitz
    (AD gradients inside and outside the cube, both signs)."""
    rng = np.random.default_rng(0)
    data = rng.normal(size=(3, 4, 5)).astype(np.float32)
    data[1, 2, 2] = -3.0
    L = grid.lipschitz(data)
    q = mi.Point3f(*[mi.Float(rng.random(100000).astype(np.float32)) for _ in range(3)])
    dr.enable_grad(q)
    f = grid.trilinear(q, mi.Float(data.ravel()), (5, 4, 3))
    dr.backward(f)
    g = np.array(dr.norm(dr.grad(q)))
    assert g.max() <= L * (1 + 1e-5) and g.max() > 0.8 * L, (g.max(), L)
    lp, ln = grid.lipschitz(data, by_sign=True)
    assert max(lp, ln) == pytest.approx(L)
    # the field itself: 1-Lipschitz from -0.5 to 1.5 on each axis
    field = grid.field((5, 4, 3))
    P = {"data": mi.Float(data.ravel()), "grid_inv_lipschitz": mi.Vector3f(1 / lp, 1 / ln, 0)}
    q = mi.Point3f(*[mi.Float((2 * rng.random(100000) - 0.5).astype(np.float32))
                     for _ in range(3)])
    dr.enable_grad(q)
    dr.backward(field(q, P))
    g = np.array(dr.norm(dr.grad(q)))
    assert np.isfinite(g).all() and g.max() <= 1 + 1e-4, g.max()
    # a sampled sphere: L+ (outside, where rays march) near 1; the centre cell's kink more
    lp, ln = grid.lipschitz(sphere_grid(32), by_sign=True)
    assert 1.0 < lp < 1.1 and ln > 1.3, (lp, ln)


def test03_sphere_grid_matches_sdf_sphere():
    """A 48^3 grid of a sphere's distance against sdf_sphere: the grid's hits lie on the
    sphere within the trilinear error (the interpolant of |x - c| - R errs by at most
    (h^2 / 8) times the largest sum of the second derivatives along the axes over the cell,
    2 / r at radius r >= R - sqrt(3) h: h^2 / (4 (R - sqrt(3) h)) in the cube's units, h the
    spacing; twice that in world units here), the same rays hit and
    the normals agree; a grid with three different resolutions too (axis order); and the
    rendered images within 2% of their mean (sdf_phong, one light)."""
    res, r = 48, 0.35
    to_world = T().translate([-1, -1, -1]).scale(2.0)

    def radial(ray, t, v, center):
        o, d = (np.array(x).T for x in (ray.o, ray.d))
        p = o[v] + t[v, None] * d[v]
        return np.linalg.norm(p - np.array(center), axis=1)

    ray = rays(20000, seed=2, spread=0.8)
    for shape, center, radius in (((res,) * 3, (0.5, 0.5, 0.5), r),
                                  ((14, 22, 30), (0.4, 0.5, 0.6), 0.3)):
        h = 1.0 / (min(shape) - 1)
        # the second derivatives grow inside: at the cells' nearest radius R - sqrt(3) h
        tol = 2.0 * h * h / (4 * (radius - math.sqrt(3) * h))
        world_c = [2 * c - 1 for c in center]
        a = mi.load_dict({"type": "scene", "g": grid_shape(
            sphere_grid(shape, center=center, radius=radius), to_world=to_world)})
        b = mi.load_dict({"type": "scene", "s": {"type": "sdf_sphere", "radius": 2 * radius,
                                                 "center": world_c}})
        v1, t1, n1 = hits(a, ray)
        v2, t2, n2 = hits(b, ray)
        err = np.abs(radial(ray, t1, v1, world_c) - 2 * radius)
        both = v1 & v2
        print(f"{shape}: max radial error {err.max():.2e} (bound {tol:.2e}), "
              f"disagree {(v1 != v2).sum()} of {v2.sum()}")
        assert v2.sum() > 3000 and err.max() <= tol
        # the rays only one of them hits pass the sphere within that error
        o, d = (np.array(x).T for x in (ray.o, ray.d))
        odd = v1 != v2
        w = o[odd] - np.array(world_c)
        miss = np.linalg.norm(w - np.sum(w * d[odd], axis=1)[:, None] * d[odd], axis=1)
        assert (np.abs(miss - 2 * radius) <= tol).all()
        # the interpolant's gradient errs by O(h / R) in angle
        assert np.quantile(np.sum(n1[both] * n2[both], axis=1), 0.01) > 1 - (h / radius) ** 2

    def image(shape):
        return np.array(mi.render(mi.load_dict({
            "type": "scene", "integrator": {"type": "sdf_phong"}, "s": shape,
            "light": {"type": "point", "position": [2, 3, 4], "intensity": 100.0},
            "sensor": {"type": "perspective", "fov": 40,
                       "to_world": T().look_at([0, 0, 3], [0, 0, 0], [0, 1, 0]),
                       "film": {"type": "hdrfilm", "width": 64, "height": 64}}}), spp=4))
    ia = image(grid_shape(sphere_grid(res, radius=r), to_world=to_world))
    ib = image({"type": "sdf_sphere", "radius": 2 * r})
    diff = np.abs(ia - ib).mean()
    print(f"image mean abs difference {diff:.2e}, mean {ib.mean():.3f}")
    assert ib.mean() > 0.05 and diff < 0.02 * ib.mean()


def _silhouette_scene(warp, res=24):
    from test_silhouettes import scene
    x = np.linspace(-1, 1, res)
    z, y, xx = np.meshgrid(x, x, x, indexing="ij")
    data = ((np.sqrt((xx - 0.1) ** 2 + (y - 0.05) ** 2 + z ** 2) - 0.8) / 2).astype(np.float32)
    shape = grid_shape(data, to_world=T().translate([-1, -1, -1]).scale(2.0),
                       bsdf={"type": "diffuse", "reflectance": {"type": "rgb", "value": 0.3}})
    return scene(warp, shape=shape)


def test04_data_derivative_matches_finite_differences():
    """d/d(a global offset of every value) of sum(image * W), sdf_path with warp: forward
    mode averaged over seeds against central differences, reverse mode equal to forward on
    the same samples (the sum of the voxels' gradients); without warp (interior derivatives
    only) it is far off: the derivative is at the silhouette.

    Why a mean over seeds: one render's derivative spreads widely (near the silhouette the
    field jumps at every cell face of the trilinear interpolant). Measured (2026-12-25, 32
    seeds at 64 spp): sd 306 per render about a mean of 6474 +- 54; finite differences
    6390-6397 over three seeds. The mean of 12 has an sd of about 88 (1.4%), so the 5% bound
    is 2.8 of them beyond the measured mean."""
    from mitsdf_studies.image_derivatives import FD_SPP, SEED, WEIGHTS
    fd = image_derivatives.finite_difference(_silhouette_scene(False), "s.data", WEIGHTS,
                                             1.5e-2, SEED, FD_SPP)
    scene = _silhouette_scene(True)
    fws = [image_derivatives.forward(scene, "s.data", WEIGHTS, seed, spp=64)
           for seed in range(1, 13)]
    fw = float(np.mean(fws))
    rv = image_derivatives.reverse(_silhouette_scene(True), "s.data", WEIGHTS, 1, spp=64)
    plain = image_derivatives.forward(_silhouette_scene(False), "s.data", WEIGHTS, SEED)
    print(f"FD {fd:.1f}, forward {fw:.1f} (mean of {len(fws)}; sd {np.std(fws):.1f}), "
          f"reverse {rv:.1f} (forward {fws[0]:.1f} on its samples), no warp {plain:.1f}")
    assert abs(fd) > 1000
    assert abs(fw - fd) <= 0.05 * abs(fd), (fw, fd)
    assert abs(rv - fws[0]) <= 1e-4 * abs(fws[0]), (rv, fws[0])
    assert abs(plain) < 0.1 * abs(fd)


def test05_one_voxel_interior_derivative():
    """The derivative of hit t in one voxel value (reverse, by implicit differentiation)
    against central differences of the traced t: a ray through a sphere grid's surface near
    the voxel; dt/dv is -w / (grad f . d), w the voxel's trilinear weight at the hit."""
    data = sphere_grid(16)
    scene = mi.load_dict({"type": "scene", "g": grid_shape(data)})
    params = mi.traverse(scene)
    assert "g.data" in params
    ray = mi.Ray3f(mi.Point3f(0.52, 0.47, -1.0), mi.Vector3f(0, 0, 1))
    t0 = float(mitsdf.ray_intersect(scene, ray).t[0])
    z = -1.0 + t0       # the hit's z
    idx = (int(round(z * 15)), int(0.47 * 15), int(0.52 * 15))    # a vertex of its cell

    def t_of(delta):
        d = data.copy()
        d[idx] += delta
        params["g.data"] = mi.TensorXf(d)
        params.update()
        return float(mitsdf.ray_intersect(scene, ray).t[0])
    h = 1e-3
    fd = (t_of(h) - t_of(-h)) / (2 * h)
    params["g.data"] = mi.TensorXf(data)
    params.update()
    dr.enable_grad(params["g.data"])
    params.update()
    si = mitsdf.ray_intersect(scene, ray)
    dr.backward(si.t)
    g = np.array(dr.grad(params["g.data"]))
    print(f"FD {fd:.4f}, AD {g[idx]:.4f}")
    assert abs(fd) > 0.05
    assert g[idx] == pytest.approx(fd, rel=2e-2)
    assert np.count_nonzero(g) <= 8


def test06_blends_with_a_sphere():
    """A grid in an sdf_union with a sphere, smoothness 0.3, rounded by 0.02: traced (the
    blend fills the crease: hits where neither child is hit), rendered with sdf_path (finite,
    the union's coverage), and its data still differentiable through the composite."""
    data = sphere_grid(24, radius=0.3)
    grid_child = grid_shape(data, to_world=T().translate([-1.2, -0.5, -0.5]))
    sphere = {"type": "sdf_sphere", "radius": 0.35, "center": [0.55, 0.0, 0.0]}
    union = {"type": "sdf_union", "smoothness": 0.3, "round": 0.02, "grid": grid_child,
             "sphere": sphere, "bsdf": {"type": "diffuse"}}
    ray = rays(20000, seed=4, radius=3.0, spread=1.0)
    vu, tu, _ = hits(mi.load_dict({"type": "scene", "u": union}), ray)
    vg, tg, _ = hits(mi.load_dict({"type": "scene", "g": dict(grid_child)}), ray)
    vs, ts, _ = hits(mi.load_dict({"type": "scene", "s": dict(sphere)}), ray)
    assert (vg & ~vu).sum() == 0 and (vs & ~vu).sum() == 0
    assert (vu & ~vg & ~vs).sum() > 50       # the blend and the rounding
    both = vu & vg
    assert (tu[both] <= tg[both] + 1e-4).all()  # the union is outside its child
    scene = mi.load_dict({
        "type": "scene", "integrator": {"type": "sdf_path", "max_depth": 3}, "u": union,
        "env": {"type": "constant"},
        "sensor": {"type": "perspective", "fov": 45,
                   "to_world": T().look_at([0, 0, 3.5], [0, 0, 0], [0, 1, 0]),
                   "film": {"type": "hdrfilm", "width": 32, "height": 32}}})
    img = np.array(mi.render(scene, spp=4))
    assert np.isfinite(img).all() and img.std() > 0.01
    params = mi.traverse(scene)
    key = "u.child0.data"
    assert key in params
    dr.enable_grad(params[key])
    params.update()
    si = mitsdf.ray_intersect(scene, rays(256, seed=5, radius=3.0, spread=0.3))
    dr.backward(dr.sum(dr.select(si.is_valid(), si.t, 0.0)))
    assert np.abs(np.array(dr.grad(params[key]))).sum() > 0


def test07_files_load_the_same_shape(tmp_path):
    """.npy (3-D and 4-D) and Mitsuba's .vol (written by mi.VolumeGrid(...).write) give the
    same hits as the same data from Python; so does an XML scene naming the file."""
    data = lumpy_grid((10, 12, 10))     # X = Z for sdfgrid (see PLACEMENT)
    np.save(tmp_path / "g.npy", data)
    np.save(tmp_path / "g4.npy", data[..., None])
    mi.VolumeGrid(data[..., None]).write(str(tmp_path / "g.vol"))
    ray = rays(4000, seed=6)
    ref = hits(mi.load_dict({"type": "scene", "g": grid_shape(data, to_world=ROTATED)}), ray)
    assert ref[0].sum() > 300
    for name in ("g.npy", "g4.npy", "g.vol"):
        got = hits(mi.load_dict({"type": "scene", "g": {"type": "sdf_grid", "to_world": ROTATED,
                                                        "filename": str(tmp_path / name)}}), ray)
        assert (got[0] == ref[0]).all(), name
        assert np.array_equal(got[1][ref[0]], ref[1][ref[0]]), name
    xml = tmp_path / "s.xml"
    xml.write_text('<scene version="3.0.0"><shape type="sdf_grid" id="g">'
                   '<string name="filename" value="g.vol"/></shape></scene>')
    got = hits(mi.load_file(str(xml)), ray)
    plain = hits(mi.load_dict({"type": "scene", "g": grid_shape(data)}), ray)
    assert (got[0] == plain[0]).all()
    # the same .vol as Mitsuba's sdfgrid reads it
    theirs = hits(mi.load_dict({"type": "scene", "g": {"type": "sdfgrid",
                                                       "filename": str(tmp_path / "g.vol")}}),
                  ray, ours=False)
    both = got[0] & theirs[0]
    assert both.sum() > 300
    assert (np.abs(got[1][both] - theirs[1][both]) <= 1e-4 * theirs[1][both]).all()


def test08_broad_phase_and_edits(per_shape):
    """Grids among 9 shapes through the broad phase give the hits of each shape traced on its
    own; an edit of one grid's data (a new resolution) is followed; a refused edit leaves
    the data as it was."""
    shapes = {f"s{i}": {"type": "sdf_sphere", "radius": 0.2, "center": [i - 3.0, 1.0, 0.0]}
              for i in range(7)}
    shapes["ga"] = grid_shape(sphere_grid(12), to_world=T().translate([-1, -1.5, -0.5]))
    shapes["gb"] = grid_shape(lumpy_grid((8, 9, 10)), to_world=T().translate([0.5, -1.5, -0.5]))
    ray = rays(8000, seed=7, radius=6.0, spread=2.0)
    out = {}
    for on in (True, False):
        per_shape(on)
        scene = mi.load_dict(dict({"type": "scene"}, **shapes))
        out[on] = hits(scene, ray)
        if on:
            from mitsdf.trace import query
            assert query.broad_phase(mitsdf.sdf_shapes(scene)) is not None
    assert (out[True][0] == out[False][0]).all()
    v = out[True][0]
    assert np.allclose(out[True][1][v], out[False][1][v], rtol=1e-5, atol=1e-6)
    per_shape(True)
    scene = mi.load_dict(dict({"type": "scene"}, **shapes))
    params = mi.traverse(scene)
    params["ga.data"] = mi.TensorXf(sphere_grid(20, radius=0.45))
    params.update()
    after = hits(scene, ray)
    edited = dict(shapes, ga=grid_shape(sphere_grid(20, radius=0.45),
                                        to_world=T().translate([-1, -1.5, -0.5])))
    per_shape(False)
    fresh = hits(mi.load_dict(dict({"type": "scene"}, **edited)), ray)
    assert (after[0] != out[True][0]).sum() > 50       # the edit changed hits
    assert (after[0] == fresh[0]).all()
    v = after[0]
    assert np.allclose(after[1][v], fresh[1][v], rtol=1e-5, atol=1e-6)
    before = np.array(params["ga.data"])
    params["ga.data"] = mi.TensorXf(np.full((4, 4, 4), np.nan, np.float32))
    with pytest.raises(Exception, match="sdf_grid: parameter 'data' must be finite"):
        params.update()
    assert np.array_equal(np.array(params["ga.data"]), before)


BAD = [
    ("ndim", np.zeros((4, 4)), "must have 3 dimensions"),
    ("channels", np.zeros((4, 4, 4, 2)), "must have one channel"),
    ("samples", np.linspace(-1, 1, 16).reshape(4, 4, 1), "must have at least 2 samples on every axis"),
    ("nan", np.where(np.arange(64).reshape(4, 4, 4) == 5, np.nan,
                     np.linspace(-1, 1, 64).reshape(4, 4, 4)), "must be finite"),
    ("inf", np.where(np.arange(64).reshape(4, 4, 4) == 7, np.inf,
                     np.linspace(-1, 1, 64).reshape(4, 4, 4)), "must be finite"),
    ("empty", np.ones((4, 4, 4)), "has no zero crossing: every value is positive"),
    ("solid", -np.ones((4, 4, 4)), "has no zero crossing: every value is negative"),
]


@pytest.mark.parametrize("what, data, message", BAD, ids=[b[0] for b in BAD])
def test09_refusals(what, data, message):
    """Refused at load, naming the plugin and the part."""
    with pytest.raises(Exception, match=f"sdf_grid: parameter 'data' {message}"):
        mi.load_dict({"type": "sdf_grid", "data": mi.TensorXf(np.asarray(data, np.float32))})


def test10_refusals_of_the_source(tmp_path):
    data = mi.TensorXf(sphere_grid(4))
    with pytest.raises(Exception, match="sdf_grid: parameter 'data' or 'filename' must be "
                       "given, exactly one of them \\(got neither\\)"):
        mi.load_dict({"type": "sdf_grid"})
    with pytest.raises(Exception, match="got data and filename"):
        mi.load_dict({"type": "sdf_grid", "data": data, "filename": "x.npy"})
    with pytest.raises(Exception, match="sdf_grid: parameter 'filename' must be a .vol"):
        mi.load_dict({"type": "sdf_grid", "filename": "x.txt"})
    with pytest.raises(Exception, match="sdf_grid: parameter 'filename' names no file"):
        mi.load_dict({"type": "sdf_grid", "filename": str(tmp_path / "none.npy")})
    np.save(tmp_path / "flat.npy", np.ones((4, 4, 4), np.float32))
    with pytest.raises(Exception, match="sdf_grid: parameter 'filename' has no zero crossing"):
        mi.load_dict({"type": "sdf_grid", "filename": str(tmp_path / "flat.npy")})


def test11_uv_is_the_boxs():
    """uv of a hit on the cube's +z face of a grid filling the cube is sdf_box's on a box
    of half-extents 0.5 centred at (0.5, 0.5, 0.5)."""
    x = np.linspace(0, 1, 6)
    z, y, xx = np.meshgrid(x, x, x, indexing="ij")
    d = np.maximum.reduce([np.abs(xx - 0.5), np.abs(y - 0.5), np.abs(z - 0.5)]) - 0.4
    ray = rays(2000, seed=8, radius=3.0, spread=0.3)
    a = mitsdf.ray_intersect(mi.load_dict({"type": "scene", "g": grid_shape(
        d.astype(np.float32), to_world=T().translate([-0.5, -0.5, -0.5]))}), ray)
    b = mitsdf.ray_intersect(mi.load_dict({"type": "scene", "b": {
        "type": "sdf_box", "half_extents": [0.4, 0.4, 0.4]}}), ray)
    v = np.array(a.is_valid() & b.is_valid())
    assert v.sum() > 500
    # the box layout divides by the largest |a_i| (a = q / half-extents): the same uv on the
    # same point of both surfaces, though the grid's box is the unit cube and sdf_box's 0.4
    ua, ub = np.array(a.uv)[:, v], np.array(b.uv)[:, v]
    close = np.all(np.abs(np.array(a.p)[:, v] - np.array(b.p)[:, v]) < 1e-4, axis=0)
    assert close.sum() > 300
    assert np.allclose(ua[:, close], ub[:, close], atol=1e-3)
