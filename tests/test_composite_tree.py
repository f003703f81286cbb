"""Unions of many children as data (mitsdf.shapes.composite_tree): the value against a float64 left
fold of the smooth minimum in document order (adversarial orders included) and against the
unrolled float32 fold; images against the unrolled fold and the same children as separate
shapes; the kernel's size independent of the number of children; a child's derivative
against finite differences, forward and reverse; the nearest child's material and uv; the
children's traversal keys."""

import drjit as dr
import mitsuba as mi
import numpy as np
import pytest

import mitsdf
from hit_derivatives import dt_ad_and_fd
from mitsdf.platform import kernel_data
from mitsdf.shapes import composite_tree

T = mi.ScalarTransform4f


def union(centres, radii, k, **kw):
    d = {"type": "sdf_union", "smoothness": float(k), **kw}
    for i, (c, r) in enumerate(zip(centres, radii)):
        d[f"c{i}"] = {"type": "sdf_sphere", "radius": float(r), "center": [float(x) for x in c]}
    return d


def unrolled(monkeypatch):
    monkeypatch.setattr(composite_tree, "WIDE_MIN", 10 ** 9)


@pytest.fixture(autouse=True)
def as_data(monkeypatch):
    """Composites of 16 children on are traced as data here (WIDE_MIN is set by speed)."""
    monkeypatch.setattr(composite_tree, "WIDE_MIN", 16)


def values(shape, p):
    q = kernel_data.from_numpy(mi.Vector3f, *p.T.astype(np.float32))
    return np.array(shape.record.local_distance(q), np.float64)


def fold64(p, centres, radii, k):
    """The float64 left fold in document order of the spheres' distances at p."""
    v = np.linalg.norm(p[:, None] - np.asarray(centres)[None], axis=2) - np.asarray(radii)[None]
    acc = v[:, 0]
    for i in range(1, v.shape[1]):
        if k == 0:
            acc = np.minimum(acc, v[:, i])
        else:
            h = np.maximum(k - np.abs(acc - v[:, i]), 0.0)
            acc = np.minimum(acc, v[:, i]) - h * h / (4 * k)
    return acc


def shell(p0, value, n, rng):
    """n spheres whose distance at p0 is ``value``: centres at R from p0, radius R - value."""
    u = rng.normal(size=(n, 3))
    u /= np.linalg.norm(u, axis=1, keepdims=True)
    R = value + 0.3
    return list(p0 + R * u), [R - value] * n


def adversarial_cases():
    """(name, centres, radii, k, p0): orders where a margin relative to the minimum fails."""
    rng = np.random.default_rng(3)
    k, p0 = 0.1, np.zeros(3)
    out = []
    # 100 far children at m + 2k, then one at m + 1.5k, the near child (m = 0.05) last.
    c, r = shell(p0, 0.05 + 2 * k, 100, rng)
    c2, r2 = shell(p0, 0.05 + 1.5 * k, 1, rng)
    c3, r3 = shell(p0, 0.05, 1, rng)
    out.append(("far run, near last", c + c2 + c3, r + r2 + r3, k, p0))
    # A chain, each child a little less than k below the one before, nearest last.
    cc, rr = [], []
    for j in range(40):
        a, b = shell(p0, 0.05 + (39 - j) * 0.09, 1, rng)
        cc += a
        rr += b
    out.append(("descending chain", cc, rr, k, p0))
    # Children exactly at the threshold: the near child first, then many at m + k.
    c, r = shell(p0, 0.05, 1, rng)
    c2, r2 = shell(p0, 0.05 + k, 60, rng)
    out.append(("at the threshold", c + c2, r + r2, k, p0))
    # A random cloud in random order, smooth and hard.
    cc = rng.uniform(-1, 1, (300, 3))
    rr = rng.uniform(0.05, 0.15, 300)
    out.append(("random cloud", list(cc), list(rr), 0.04, None))
    out.append(("random cloud, hard", list(cc), list(rr), 0.0, None))
    return out


@pytest.mark.parametrize("case", adversarial_cases(), ids=lambda c: c[0])
def test01_value_is_the_float64_left_fold_in_document_order(case, monkeypatch):
    name, centres, radii, k, p0 = case
    rng = np.random.default_rng(5)
    if p0 is None:
        p = rng.uniform(-1.2, 1.2, (4000, 3))
    else:
        p = np.concatenate([p0[None], p0 + rng.normal(scale=0.03, size=(500, 3))])
    shape = mi.load_dict(union(centres, radii, k))
    assert "g0.radius" in shape.record.params          # traced as data
    tree = values(shape, p)
    exact = fold64(p, centres, radii, k)
    assert np.abs(tree - exact).max() <= 2e-6, np.abs(tree - exact).max()
    if name == "far run, near last":
        # The case that defeats a margin of 2k around the minimum: the run's accumulation
        # blends with the near child (the fold without the run would be exactly m = 0.05).
        assert exact[0] < 0.05 - 1e-5
    unrolled(monkeypatch)
    flat = values(mi.load_dict(union(centres, radii, k)), p)
    assert np.abs(tree - flat).max() <= 1e-6, np.abs(tree - flat).max()


def cloud(n, seed=1):
    rng = np.random.default_rng(seed)
    c = rng.uniform(-0.8, 0.8, (n, 3))
    return c[np.argsort(c[:, 0])], rng.uniform(0.06, 0.12, n)


def render(shape, res=24, **extra):
    scene = mi.load_dict({
        "type": "scene", "integrator": {"type": "sdf_phong"},
        "sensor": {"type": "perspective", "fov": 40,
                   "to_world": T().look_at([0, 0, 3.5], [0, 0, 0], [0, 1, 0]),
                   "film": {"type": "hdrfilm", "width": res, "height": res}},
        "light": {"type": "directional", "direction": [0.3, -0.4, -1], "irradiance": 3.0},
        **shape, **extra})
    return np.array(mi.render(scene, spp=1))


def camera_rays(n=48):
    u, v = np.meshgrid(np.linspace(-1, 1, n), np.linspace(-1, 1, n))
    d = np.stack([u.ravel() * 0.4, v.ravel() * 0.4, -np.ones(u.size)], 1)
    d /= np.linalg.norm(d, axis=1, keepdims=True)
    o = np.tile([0.0, 0.0, 3.5], (u.size, 1))
    return mi.Ray3f(kernel_data.from_numpy(mi.Point3f, *o.T), kernel_data.from_numpy(
        mi.Vector3f, *d.T))


def test02_hits_and_images_match_separate_shapes_and_the_unrolled_fold(monkeypatch):
    c, r = cloud(300)
    ray = camera_rays()
    hard = mitsdf.ray_intersect(mi.load_dict({"type": "scene", "s": union(c, r, 0.0)}), ray)
    separate = mitsdf.ray_intersect(mi.load_dict({"type": "scene", **{
        f"s{i}": {"type": "sdf_sphere", "radius": float(r[i]), "center": c[i].tolist()}
        for i in range(300)}}), ray)
    t1, t2 = np.array(hard.t), np.array(separate.t)
    hit = np.isfinite(t2)
    assert hit.sum() > 500 and np.array_equal(np.isfinite(t1), hit)
    assert np.abs(t1[hit] - t2[hit]).max() <= 1e-3
    n1, n2 = np.array(hard.n).T, np.array(separate.n).T
    assert np.mean(np.sum(n1[hit] * n2[hit], axis=1) > 0.999) >= 0.99
    c, r = cloud(40)
    smooth = render({"s": union(c, r, 0.1)})
    unrolled(monkeypatch)
    flat = render({"s": union(c, r, 0.1)})
    assert np.abs(smooth - flat).max() <= 1e-3 and smooth.max() > 0.1


def operations(n):
    c, r = cloud(n, seed=n)
    shape = mi.load_dict(union(c, r, 0.04))
    rng = np.random.default_rng(0)
    p = rng.uniform(-1, 1, (1000, 3))
    dr.kernel_history_clear()
    with dr.scoped_set_flag(dr.JitFlag.KernelHistory, True):
        values(shape, p)
        return sum(h.get("operation_count", 0) for h in dr.kernel_history()
                   if h["type"] == dr.KernelType.JIT)


def test03_kernel_size_does_not_grow_with_the_children(monkeypatch):
    small, large = operations(64), operations(512)
    assert small == large > 0, (small, large)
    unrolled(monkeypatch)
    assert operations(64) > 2 * operations(24)     # the check can fail: the unrolled fold


def test04_a_childs_derivative_in_a_large_composite(monkeypatch):
    c, r = cloud(200, seed=4)
    j = int(np.argmin(np.linalg.norm(c - [0, 0, 0.4], axis=1)))     # a child facing the rays
    scene = mi.load_dict({"type": "scene", "s": union(c, r, 0.04)})
    u, v = np.meshgrid(np.linspace(-0.3, 0.3, 24), np.linspace(-0.3, 0.3, 24))
    o = np.stack([u.ravel() + c[j, 0], v.ravel() + c[j, 1], np.full(u.size, 3.0)], 1)
    ray = mi.Ray3f(kernel_data.from_numpy(mi.Point3f, *o.T), mi.Vector3f(0, 0, -1))
    key = f"s.child{j}.radius"
    ad, fd, ok = dt_ad_and_fd(scene, key, ray)
    sig = ok & (np.abs(fd) > 1e-2)
    assert sig.sum() > 20, sig.sum()
    assert np.median(np.abs(ad[sig] - fd[sig]) / np.abs(fd[sig])) <= 1e-2
    # Reverse mode: the sum of t over the rays against the forward derivatives' sum.
    params = mi.traverse(scene)
    dr.enable_grad(params[key])
    params.update()
    t = mitsdf.ray_intersect(scene, ray).t
    dr.backward(dr.sum(dr.select(mi.Bool(sig), t, 0.0)))
    rev = float(dr.grad(params[key])[0])
    assert abs(rev - ad[sig].sum()) <= 1e-3 * abs(ad[sig].sum()), (rev, ad[sig].sum())


def test05_nearest_child_material_uv_and_keys(monkeypatch):
    c, r = cloud(72, seed=6)
    d = union(c, r, 0.04)
    for i in range(72):
        d[f"c{i}"]["bsdf"] = {"type": "diffuse"}
    shape = mi.load_dict(d)
    rng = np.random.default_rng(2)
    p = rng.uniform(-0.9, 0.9, (3000, 3)).astype(np.float32)
    q = kernel_data.from_numpy(mi.Vector3f, *p.T)
    leaf = np.array(shape.record.material(q, shape.record.params))
    near = np.argmin(np.abs(np.linalg.norm(p[:, None] - c[None], axis=2) - r[None]), axis=1)
    assert np.mean(leaf == near) >= 0.999
    uv = np.array(shape.record.uv(q, shape.record.params)[0])
    keys = set(mi.traverse(mi.load_dict({"type": "scene", "s": d})).keys())
    assert {"s.smoothness", "s.child0.radius", "s.child71.center"} <= keys
    unrolled(monkeypatch)
    flat = mi.load_dict(d)
    assert np.array_equal(leaf, np.array(flat.record.material(q, flat.record.params)))
    assert np.abs(uv - np.array(flat.record.uv(q, flat.record.params)[0])).max() <= 1e-5


def metaballs(n, seed=0):
    """n spheres in the unit ball at a constant volume fraction, sorted along x, y, z cells
    (coherent in space, as the bench's Morton order)."""
    rng = np.random.default_rng(seed)
    c = rng.normal(size=(n, 3))
    c *= rng.uniform(size=(n, 1)) ** (1 / 3) / np.linalg.norm(c, axis=1, keepdims=True)
    cell = np.floor((c + 1) * 4).astype(int)
    order = np.lexsort((cell[:, 2], cell[:, 1], cell[:, 0]))
    return c[order], 0.6 * n ** (-1 / 3) * rng.uniform(0.8, 1.2, n)[order]


def cores(monkeypatch):
    """The TreeCores made while the returned list is alive."""
    made, init = [], composite_tree.TreeCore.__init__

    def record(self, *a, **kw):
        init(self, *a, **kw)
        made.append(self)
    monkeypatch.setattr(composite_tree.TreeCore, "__init__", record)
    return made


@pytest.mark.parametrize("k", [0.02, 0.06])
def test06_cell_lists_hold_every_child_below_the_cells_threshold(k, monkeypatch):
    """The property the first walk's certificate rests on, checked with the spheres' float64
    distances at random points of each cell (not the lists' own box arithmetic): a child whose
    value somewhere in a cell is below the cell's threshold t is in the cell's list."""
    made = cores(monkeypatch)
    c, r = metaballs(400)
    mi.load_dict(union(c, r, k))
    cells = made[-1].cells
    assert cells is not None and (cells["count"] > 0).mean() > 0.99
    grid = cells["grid"].astype(np.float64)
    origin, side, dims = grid[:3], 1.0 / grid[3], grid[4:].astype(int)
    rng = np.random.default_rng(7)
    for cell in rng.choice(np.prod(dims), 300, replace=False):
        i = np.array([cell % dims[0], cell // dims[0] % dims[1], cell // (dims[0] * dims[1])])
        p = origin + (i + rng.uniform(size=(64, 3))) * side
        v = np.linalg.norm(p[:, None] - c[None], axis=2) - r[None]
        below = np.flatnonzero((v < cells["t"][cell]).any(axis=0))
        start, count = int(cells["start"][cell]), int(cells["count"][cell])
        listed = cells["items"][start:start + count]
        assert count == 0 or set(below) <= set(listed.tolist()), (cell, set(below) - set(listed))
        assert np.all(np.diff(listed.astype(np.int64)) > 0)         # document order


@pytest.mark.parametrize("k", [0.02, 0.06])
def test07_dense_metaballs_are_the_float64_left_fold(k, monkeypatch):
    """Through the cell lists (most points) and the hierarchy (the rest): near the surface,
    deep inside and around the cloud, within 2e-6 of the float64 fold."""
    c, r = metaballs(400, seed=1)
    shape = mi.load_dict(union(c, r, k))
    rng = np.random.default_rng(9)
    p = np.concatenate([rng.uniform(-1.3, 1.3, (20000, 3)),
                        c[rng.integers(0, len(c), 20000)] + rng.normal(scale=0.1, size=(20000, 3))])
    err = np.abs(values(shape, p) - fold64(p, c, r, k))
    assert err.max() <= 2e-6, err.max()


def test08_points_at_infinity_and_nan_as_the_unrolled_fold(monkeypatch):
    """Points no cell holds (infinite, NaN, far outside the grid) give what the unrolled
    fold gives, and read no cell out of bounds."""
    c, r = metaballs(200, seed=2)
    p = np.array([[np.inf, 0, 0], [-np.inf, 0.1, 0], [0, np.nan, 0], [1e30, 1e30, 1e30],
                  [-1e30, 0, 0], [3.0, 0, 0], [0, 0, -2.5]])
    tree = values(mi.load_dict(union(c, r, 0.03)), p)
    unrolled(monkeypatch)
    flat = values(mi.load_dict(union(c, r, 0.03)), p)
    assert np.array_equal(np.isnan(tree), np.isnan(flat)), (tree, flat)
    ok = ~np.isnan(flat)
    assert np.all((tree[ok] == flat[ok]) | (np.abs(tree[ok] - flat[ok]) <= 1e-6 * np.abs(flat[ok]))), (tree, flat)
