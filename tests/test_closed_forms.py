"""sdf_box, sdf_ellipsoid, sdf_torus and sdf_plane against float64 closed-form intersections:
sphere-traced (``closed_form`` off) and, for the box, the ellipsoid and the plane, in
mitsdf's own closed form (the default for an undistorted shape)."""

import numpy as np
import pytest

import mitsuba as mi

from mitsdf_studies import reference as ref
from mitsdf_studies.rays import mitsdf_hits
from mitsdf_studies.reference import angle, clear_rays, rays_at

N_RAYS = 10000


def load(shape):
    return mi.load_dict({"type": "scene", "s": shape})


MODES = pytest.mark.parametrize("closed_form", [False, True], ids=["traced", "closed_form"])


def check(scene, intersect, gradient, sdf, o, d, size, closed_form=False):
    t_ref = intersect(o, d)
    ok = clear_rays(sdf, o, d, t_ref, t_end=np.linalg.norm(o, axis=1).max() + 3 * size,
                    h=2e-3 * size)
    t, n = mitsdf_hits(scene, o, d, closed_form=closed_form)
    hit_ref = np.isfinite(t_ref)
    assert ok.mean() > 0.8 and 0.1 < hit_ref[ok].mean() < 0.95   # not a vacuous ray set
    disagree = ok & (np.isfinite(t) != hit_ref)
    assert disagree.sum() == 0, f"{disagree.sum()} of {ok.sum()} robust rays disagree"
    both = hit_ref & np.isfinite(t)
    n_ref = ref.unit(gradient(o + t_ref[:, None] * d, both))
    steep = both & (np.abs(np.sum(n_ref * d, 1)) > 0.2)
    rel = np.abs(t[steep] - t_ref[steep]) / t_ref[steep]
    assert rel.max() <= 5e-4, rel.max()
    assert angle(n[steep], n_ref[steep]).max() <= 1e-3


@MODES
@pytest.mark.parametrize("half", [(1, 1, 1), (2, 0.5, 0.1)])
def test01_box(rng, half, closed_form):
    c, b = np.array([0.5, -1.0, 2.0]), np.array(half, float)
    o, d = rays_at(rng, N_RAYS, c, 1.5 * b.max(), 4 * b.max())
    scene = load({"type": "sdf_box", "center": c.tolist(), "half_extents": b.tolist()})

    def grad(p, m):  # the face normal: the axis of largest |q| / half
        q = (p - c) / b
        k = np.argmax(np.abs(q), 1)
        g = np.zeros_like(p)
        g[np.arange(len(p)), k] = np.sign(q[np.arange(len(p)), k])
        return g + (~m)[:, None]
    check(scene, lambda o, d: ref.box_t(o, d, c, b), grad,
          lambda p: ref.sdf_box64(p - c, b), o, d, b.max(), closed_form)


@MODES
@pytest.mark.parametrize("radii", [(1, 1, 1), (1.5, 0.5, 0.8), (2, 0.4, 0.4)])
def test02_ellipsoid(rng, radii, closed_form):
    c, r = np.array([-1.0, 0.5, 0.0]), np.array(radii, float)
    o, d = rays_at(rng, N_RAYS, c, 1.3 * r.max(), 4 * r.max())
    scene = load({"type": "sdf_ellipsoid", "center": c.tolist(), "radii": r.tolist()})
    grad = lambda p, m: (p - c) / r ** 2 + (~m)[:, None]  # noqa: E731
    # |(|q / r| - 1) min(r)| never exceeds the distance: ambiguous rays are all excluded.
    lower = lambda p: (np.linalg.norm((p - c) / r, axis=1) - 1) * r.min()  # noqa: E731
    check(scene, lambda o, d: ref.ellipsoid_t(o, d, c, r), grad, lower, o, d, r.max(),
          closed_form)


@pytest.mark.parametrize("R,r", [(1.0, 0.25), (1.0, 0.6), (0.5, 0.05)])
def test03_torus(rng, R, r):
    c = np.array([0.3, 0.2, -0.4])
    o, d = rays_at(rng, N_RAYS, c, 1.2 * (R + r), 4 * (R + r))
    scene = load({"type": "sdf_torus", "center": c.tolist(), "major_radius": R,
                  "minor_radius": r})

    def grad(p, m):
        q = p - c
        ring = np.stack([q[:, 0], np.zeros(len(q)), q[:, 2]], 1)
        return q - R * ref.unit(ring + (~m)[:, None])
    check(scene, lambda o, d: ref.torus_t(o, d, c, R, r), grad,
          lambda p: ref.sdf_torus64(p - c, R, r), o, d, R + r)


@MODES
@pytest.mark.parametrize("degrees", [2, 5, 20, 60, 89])
def test04_plane_grazing(rng, degrees, closed_form):
    """Rays leaving a camera at height 1 at the given elevation below the horizon."""
    n_axis, offset = np.array([0.0, 1.0, 0.0]), -0.5
    k = 4000
    az = rng.uniform(0, 2 * np.pi, k)
    el = np.radians(degrees) * rng.uniform(0.9, 1.1, k)
    d = np.stack([np.cos(el) * np.cos(az), -np.sin(el), np.cos(el) * np.sin(az)], 1)
    o = np.tile([0.0, 0.5, 0.0], (k, 1)) + rng.normal(size=(k, 3)) * [1, 0, 1]
    scene = load({"type": "sdf_plane", "normal": [0, 2, 0], "offset": 2 * offset})
    t_ref = ref.plane_t(o, d, n_axis, offset)
    t, n = mitsdf_hits(scene, o, d, closed_form=closed_form)
    assert np.isfinite(t).all()
    assert (np.abs(t - t_ref) / t_ref).max() <= 5e-4
    assert angle(n, np.tile(n_axis, (k, 1))).max() <= 1e-3


@MODES
def test05_plane_from_below_and_parallel(closed_form):
    scene = load({"type": "sdf_plane"})
    o = np.array([[0, -1.0, 0], [0, 1.0, 0], [0, 1.0, 0]])
    d = np.array([[0, 1.0, 0], [1.0, 0, 0], [0, 1.0, 0]])
    t, n = mitsdf_hits(scene, o, d, closed_form=closed_form)
    assert t[0] == pytest.approx(1.0) and n[0] == pytest.approx([0, 1, 0])  # exit, out-facing
    assert np.isinf(t[1:]).all()


def test06_sphere_gradient_in_closed_form():
    """An undistorted sphere's normals come from its closed-form gradient (``GRADIENT``), equal
    to reverse-mode AD of its distance, which a distorted or modified sphere keeps using."""
    import dataclasses
    import drjit as dr
    from mitsdf.platform import kernel_data
    from mitsdf.trace import shape_trace
    plain = load({"type": "sdf_sphere", "radius": 0.7, "center": [0.1, 0.2, 0.3]}).shapes()[0]
    record = plain.record
    assert record.gradient is not None
    rng = np.random.default_rng(3)
    pts = np.concatenate([rng.normal(size=(2000, 3)) * s for s in (1e-3, 0.7, 30.0)])
    q = kernel_data.from_numpy(mi.Vector3f, *pts.T)
    closed = np.array(shape_trace.local_gradient(record, q))
    by_ad = np.array(shape_trace.local_gradient(dataclasses.replace(record, gradient=None), q))
    np.testing.assert_allclose(closed, by_ad, atol=1e-6)
    for changed in ({"distort_beta": 0.1}, {"onion": 0.05}, {"round": 0.05},
                    {"repeat": [3.0, 0.0, 0.0]}):
        shape = load({"type": "sdf_sphere", "radius": 0.7, **changed}).shapes()[0]
        assert shape.record.gradient is None, changed
    assert dr.all(dr.isfinite(shape_trace.local_gradient(record, mi.Vector3f(0.0))), axis=None)
    # normals "fd" keeps its central differences: the closed form is not called.
    from mitsdf.trace.tracer import TracerSettings

    def refused(q, params):
        raise AssertionError("closed-form gradient called")
    probe = dataclasses.replace(record, gradient=refused)
    fd = np.array(shape_trace.local_gradient(probe, q, TracerSettings.make(normals="fd")))
    fd = fd / np.linalg.norm(fd, axis=0)          # a direction (differences, not over 2h)
    assert np.abs(fd[:, 2000:4000] - closed[:, 2000:4000]).max() < 1e-2   # |q| ~ 0.7
    with pytest.raises(AssertionError, match="closed-form"):
        shape_trace.local_gradient(probe, q, TracerSettings.make(normals="ad"))
