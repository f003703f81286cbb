"""Grids from elsewhere and the helpers of a reconstruction (issue 28, items 2 and 3):
``grid_from_mesh`` against the mesh's own hits (Mitsuba's ``ply`` shape), ``grid_from_shape``
against a closed-form sphere, ``redistance`` against the true distance of the same zero set,
``resample`` against SciPy's trilinear interpolant, the regularisers against closed forms and
their AD gradients against finite differences; refusals."""

import drjit as dr
import mitsuba as mi
import numpy as np
import pytest

import mitsdf
import mitsdf.mesh
from mitsdf_studies.rays import inward_rays, to_mi_ray

T = mi.ScalarTransform4f


def torus_mesh(R=0.6, r=0.25, nu=128, nv=64):
    """A closed torus about the y axis from its parameterisation (NumPy alone, no mitsdf code):
    (vertices (nu nv, 3), faces (2 nu nv, 3)), outward-wound."""
    u, v = np.meshgrid(2 * np.pi * np.arange(nu) / nu, 2 * np.pi * np.arange(nv) / nv,
                       indexing="ij")
    p = np.stack([(R + r * np.cos(v)) * np.cos(u), r * np.sin(v),
                  (R + r * np.cos(v)) * np.sin(u)], -1).reshape(-1, 3)
    i, j = np.meshgrid(np.arange(nu), np.arange(nv), indexing="ij")
    a, b = i * nv + j, ((i + 1) % nu) * nv + j
    c, d = ((i + 1) % nu) * nv + (j + 1) % nv, i * nv + (j + 1) % nv
    f = np.concatenate([np.stack([a, d, b], -1).reshape(-1, 3),
                        np.stack([b, d, c], -1).reshape(-1, 3)])
    n = np.cross(p[f[:, 1]] - p[f[:, 0]], p[f[:, 2]] - p[f[:, 0]])
    centre = p[f].mean(1)
    radial = centre - (R * centre * [1, 0, 1]) / np.linalg.norm(centre * [1, 0, 1], axis=1,
                                                                  keepdims=True)
    if np.mean(np.sum(n * radial, 1) > 0) < 0.5:
        f = f[:, ::-1]
    return p, f


def rays(n, seed, radius=2.5, spread=0.8):
    o, d = inward_rays(n, seed, radius, spread)
    return to_mi_ray(o, d), o, d


def extent(g):
    """The world extent per axis of an sdf_grid dict's to_world (a translate and a scale)."""
    m = np.array(g["to_world"].matrix, np.float64)
    return np.diag(m)[:3], m[:3, 3]


def test01_grid_from_mesh_matches_the_meshs_hits_within_a_voxel(tmp_path):
    """A torus mesh written to PLY and read back: the sdf_grid from it hits where Mitsuba's
    own ``ply`` shape is hit, within one voxel along the ray, on all but grazing rays; the
    signs are right at the tube's centre and the hole's."""
    v, f = torus_mesh()
    path = str(tmp_path / "torus.ply")
    mitsdf.mesh.write(path, v, f)
    g = mitsdf.grid_from_mesh(path, 48)
    (sx, sy, sz), lo = extent(g)
    h = sx / (g["data"].shape[2] - 1)
    assert np.allclose([sx, sy, sz] / h, np.array(g["data"].shape[::-1]) - 1, atol=1e-4)
    assert lo[0] < -0.85 and lo[1] < -0.25 and lo[0] + sx > 0.85   # the box and its padding
    ours = mi.load_dict({"type": "scene", "g": g})
    theirs = mi.load_dict({"type": "scene", "m": {"type": "ply", "filename": path}})
    ray, o, d = rays(20000, seed=4)
    s1, s2 = mitsdf.ray_intersect(ours, ray), theirs.ray_intersect(ray)
    v1, v2 = np.array(s1.is_valid()), np.array(s2.is_valid())
    t1, t2 = np.array(s1.t), np.array(s2.t)
    assert v2.sum() > 4000
    disagree = v1 != v2
    assert disagree.sum() < 0.01 * v2.sum(), disagree.sum()
    # a graze (the ray within the grid's error of tangent) may hit the other side or
    # another part of the torus: not a voxel apart, so only rays at 6 degrees or more
    cos = np.abs(np.sum(np.array(s2.n).T * d, 1))
    both = v1 & v2 & (cos > 0.1)
    dt = np.abs(t1[both] - t2[both])
    print(f"h {h:.4f}, hits {both.sum()} (of {(v1 & v2).sum()}), disagree {disagree.sum()}, "
          f"|dt| p99 {np.quantile(dt, 0.99) / h:.3f} h, max {dt.max() / h:.3f} h")
    assert both.sum() > 0.95 * (v1 & v2).sum()
    assert np.quantile(dt, 0.99) < 0.25 * h and dt.max() < h, dt.max() / h
    # signs: the tube's centre inside, the hole's centre and a far corner outside
    data = np.array(g["data"], np.float64)
    def at(p):
        i = np.round((np.asarray(p) - lo) / h).astype(int)
        return data[i[2], i[1], i[0]]
    assert at([0.6, 0, 0]) < 0 < at([0, 0, 0]) and at(lo + 0.5 * h) > 0


def test02_grid_from_mesh_refuses_an_open_mesh():
    v, f = torus_mesh(nu=16, nv=8)
    with pytest.raises(ValueError, match="the mesh given as .vertices, faces. is not "
                                         "watertight: 3 of its .* edges"):
        mitsdf.grid_from_mesh((v, f[1:]), 16)
    with pytest.raises(ValueError, match="names no file"):
        mitsdf.grid_from_mesh("/nonexistent/bunny.ply", 16)
    with pytest.raises(ValueError, match="resolution must be an integer >= 2"):
        mitsdf.grid_from_mesh((v, f), 1)


def test03_grid_from_shape_is_the_sphere_within_the_trilinear_error():
    """A scene's sdf_sphere (off the origin, radius 0.4) sampled into a cube grid: its hits lie
    on the float64 sphere within the interpolant's error bound h^2 / (4 (R - sqrt(3) h))
    (test_sdf_grid's test03), and a box's grid has its aspect."""
    c, R = np.array([0.2, -0.1, 0.3]), 0.4
    scene = mi.load_dict({"type": "scene", "s": {"type": "sdf_sphere", "radius": R,
                                                 "center": c.tolist()}})
    g = mitsdf.grid_from_shape(scene, 40, padding=0.05, cube=True)
    assert tuple(g["data"].shape) == (40, 40, 40)
    (sx, _, _), lo = extent(g)
    h = sx / 39
    assert np.allclose(lo + 0.5 * sx, c, atol=1e-6)
    grid_scene = mi.load_dict({"type": "scene", "g": g})
    ray, o, d = rays(20000, seed=5, spread=0.5)
    si = mitsdf.ray_intersect(grid_scene, ray)
    valid, t = np.array(si.is_valid()), np.array(si.t, np.float64)
    oc = o - c
    b = np.sum(oc * d, 1)
    disc = b * b - (np.sum(oc * oc, 1) - R * R)
    assert np.sum(valid != (disc > 0)) < 0.005 * valid.sum()
    p = o[valid] + t[valid, None] * d[valid]
    err = np.abs(np.linalg.norm(p - c, axis=1) - R)
    bound = h * h / (4 * (R - np.sqrt(3) * h))
    print(f"h {h:.4f}, radial error max {err.max():.2e}, bound {bound:.2e}")
    assert err.max() <= 1.05 * bound + 2e-6, (err.max(), bound)
    box = mi.load_dict({"type": "sdf_box", "half_extents": [0.5, 0.2, 0.3]})
    gb = mitsdf.grid_from_shape(box, 21, padding=0.0)
    size = np.array(box.bbox().extents(), np.float64)     # the shape's box (grown by 1e-3)
    h = size[0] / 20                                      # 21 samples along x, the longest
    want = np.ceil(size / h - 1e-6).astype(int) + 1       # the fewest cells covering y and z
    assert tuple(gb["data"].shape) == tuple(want[::-1]) == (14, 10, 21)


def sphere_data(n, R=0.3, scale=None):
    x = np.linspace(0, 1, n)
    z, y, x = np.meshgrid(x, x, x, indexing="ij")
    d = np.sqrt((x - 0.5) ** 2 + (y - 0.5) ** 2 + (z - 0.5) ** 2) - R
    return d if scale is None else d * scale(x, y, z)


def test04_redistance_keeps_the_zero_set_and_makes_a_distance():
    """A sphere's distance times (1 + 2x) (same zero set, |grad| up to 3): redistanced, every
    sign kept, the same field as the exact distance redistanced (within 0.05 cell: the crossings
    along the edges are interpolated linearly, an error up to h^2 |f"| / (8 |f'|), about 0.04
    cell for this f at 48 samples; measured 0.023), and so the
    true distance within fast marching's own error near the surface (measured on the exact
    distance at 24, 48, 96 samples: 0.28, 0.21, 0.29 cell at most, 0.05 on average), |grad| 1
    (the eikonal loss falls by orders of magnitude)."""
    n = 48
    h = 1 / (n - 1)
    truth = sphere_data(n)
    warped = sphere_data(n, scale=lambda x, y, z: 1 + 2 * x)
    d = np.array(mitsdf.redistance(warped), np.float64)
    assert d.shape == warped.shape
    assert np.all(np.sign(d) == np.sign(warped))
    near = np.abs(truth) < 0.2
    same = np.abs(d - np.array(mitsdf.redistance(truth), np.float64))[near]
    err = np.abs(d - truth)[near]
    print(f"redistance near the surface: from the exact distance's {same.max() / h:.4f} h, "
          f"from the truth max {err.max() / h:.3f} h, mean {err.mean() / h:.3f} h")
    assert same.max() < 0.05 * h, same.max() / h
    assert err.max() < 0.3 * h and err.mean() < 0.1 * h, (err.max() / h, err.mean() / h)
    assert float(mitsdf.eikonal_loss(mi.TensorXf(d.astype(np.float32)))[0]) < \
        0.01 * float(mitsdf.eikonal_loss(mi.TensorXf(warped.astype(np.float32)))[0])
    with pytest.raises(ValueError, match="values of both signs"):
        mitsdf.redistance(np.abs(warped) + 0.1)


def test05_resample_is_the_trilinear_interpolant():
    """Against SciPy's RegularGridInterpolator (linear) at a finer and a coarser resolution;
    the old vertices' values unchanged at resolution (n - 1) k + 1; the 4-D layout kept."""
    from scipy.interpolate import RegularGridInterpolator
    rng = np.random.default_rng(2)
    data = rng.normal(size=(5, 6, 7)).astype(np.float32)         # Z, Y, X
    ref = RegularGridInterpolator([np.linspace(0, 1, m) for m in data.shape],
                                  data.astype(np.float64))
    for res in (13, (9, 4, 11)):
        rx, ry, rz = (res,) * 3 if isinstance(res, int) else res
        out = np.array(mitsdf.resample(data, res), np.float64)
        assert out.shape == (rz, ry, rx)
        z, y, x = np.meshgrid(*[np.linspace(0, 1, m) for m in (rz, ry, rx)], indexing="ij")
        want = ref(np.stack([z, y, x], -1))
        assert np.abs(out - want).max() < 1e-5, np.abs(out - want).max()
    fine = np.array(mitsdf.resample(data[..., None], (19, 16, 13)))    # 3 + 1 per axis
    assert fine.shape == (13, 16, 19, 1)
    assert np.array_equal(fine[::3, ::3, ::3, 0], data)


def test06_regularisers_against_closed_forms_and_finite_differences():
    """eikonal: 0 on a unit-gradient affine field, (a - 1)^2 on a gradient of norm a;
    laplacian: (2 + 2 + 2)^2 on |x|^2; their AD gradients in the data against central
    differences of a float64 NumPy copy of the same formulas."""
    n = 9
    x = np.linspace(0, 1, n)
    z, y, x = np.meshgrid(x, x, x, indexing="ij")
    g = np.array([0.6, 0.0, 0.8])
    affine = g[0] * x + g[1] * y + g[2] * z
    assert float(mitsdf.eikonal_loss(affine)[0]) < 1e-9
    assert float(mitsdf.eikonal_loss(2.5 * affine)[0]) == pytest.approx(2.25, rel=1e-5)
    assert float(mitsdf.laplacian_loss(x * x + y * y + z * z)[0]) == pytest.approx(36, rel=1e-4)

    def eikonal64(a):
        h = 1 / (n - 1)
        c = lambda dz, dy, dx: a[dz:n - 1 + dz, dy:n - 1 + dy, dx:n - 1 + dx]
        gx = sum(c(i, j, 1) - c(i, j, 0) for i in (0, 1) for j in (0, 1)) / (4 * h)
        gy = sum(c(i, 1, j) - c(i, 0, j) for i in (0, 1) for j in (0, 1)) / (4 * h)
        gz = sum(c(1, i, j) - c(0, i, j) for i in (0, 1) for j in (0, 1)) / (4 * h)
        return np.mean((np.sqrt(gx * gx + gy * gy + gz * gz + 1e-12) - 1) ** 2)

    def laplacian64(a):
        h2 = (1 / (n - 1)) ** 2
        c = a[1:-1, 1:-1, 1:-1]
        lap = sum(np.roll(a, s, ax)[1:-1, 1:-1, 1:-1] for ax in range(3) for s in (1, -1)) \
            - 6 * c
        return np.mean((lap / h2) ** 2)

    rng = np.random.default_rng(1)
    data = (sphere_data(n) * 1.3 + 0.02 * rng.normal(size=(n,) * 3)).astype(np.float32)
    for loss, loss64 in ((mitsdf.eikonal_loss, eikonal64), (mitsdf.laplacian_loss, laplacian64)):
        t = mi.TensorXf(data)
        dr.enable_grad(t)
        value = loss(t)
        assert float(value[0]) == pytest.approx(loss64(data.astype(np.float64)), rel=1e-4)
        dr.backward(value)
        grad = np.array(dr.grad(t))
        for idx in [(4, 4, 4), (0, 3, 8), (2, 5, 1)]:
            e = 1e-4
            a, b = data.astype(np.float64), data.astype(np.float64)
            a[idx] += e
            b[idx] -= e
            fd = (loss64(a) - loss64(b)) / (2 * e)
            assert grad[idx] == pytest.approx(fd, rel=2e-3, abs=1e-6 * max(1, abs(fd))), \
                (loss.__name__, idx, grad[idx], fd)
