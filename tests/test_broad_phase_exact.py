"""The broad phase finds exactly what tracing every shape on its own finds, for any
arrangement of boxes (issue 19): rows and lattices of equal overlapping spheres (whose boxes
have coplanar faces), random overlapping spheres and boxes, shapes inside other shapes,
coincident and touching shapes, rays starting inside several boxes, and the threshold count.

Two references that share no code with the broad phase: the per-shape path (the broad phase
per_shapeed off: bit-equal t, the same occlusion) and float64 closed forms, nearest over every
shape (within 1e-5 of t on rays that pass every surface clearly)."""

import drjit as dr
import mitsuba as mi
import numpy as np
import pytest

import mitsdf
from mitsdf.trace import query
from mitsdf_studies.reference import box_t, rays_at, sdf_box64, sphere_clear, sphere_t
from mitsdf_studies.rays import to_mi_ray


def load(spheres=(), boxes=()):
    d = {"type": "scene"}
    for i, (c, r) in enumerate(spheres):
        d[f"s{i:03d}"] = {"type": "sdf_sphere", "center": list(map(float, c)), "radius": float(r)}
    for i, (c, h) in enumerate(boxes):
        d[f"b{i:03d}"] = {"type": "sdf_box", "center": list(map(float, c)),
                          "half_extents": list(map(float, h))}
    return mi.load_dict(d)


def reference(o, d, spheres=(), boxes=()):
    """float64 nearest t over every shape, and which rays pass every sphere clearly and start
    clearly off every surface (farther than 1e-3: a start within the tracer's tolerance of a
    surface counts as outside it, see ``shape_trace``)."""
    t = np.full(len(o), np.inf)
    clear = np.ones(len(o), bool)
    for c, r in spheres:
        c = np.asarray(c, float)
        t = np.minimum(t, sphere_t(o, d, c, r))
        clear &= sphere_clear(o, d, c, r) & (np.abs(np.linalg.norm(o - c, axis=1) - r) > 1e-3)
    for c, h in boxes:
        c, h = np.asarray(c, float), np.asarray(h, float)
        t = np.minimum(t, box_t(o, d, c, h))
        clear &= np.abs(sdf_box64(o - c, h)) > 1e-3
    return t, clear


def to_ray(o, d, maxt=None):
    ray = to_mi_ray(o, d)
    if maxt is not None:
        ray.maxt = maxt
    return ray


def query_all(scene, o, d, **settings):
    ray = to_ray(o, d)
    si = mitsdf.ray_intersect(scene, ray, **settings)
    short = to_ray(o, d, 2.0)
    return dict(t=np.array(dr.select(si.is_valid(), si.t, dr.inf)),
                blocked=np.array(mitsdf.ray_test(scene, short, **settings)),
                shadow=np.array(mitsdf.soft_shadow(scene, short, 8.0, 96, **settings)))


def check(scene, o, d, per_shape, spheres=(), boxes=(), min_hits=500, **settings):
    """Broad phase against the per-shape path (bit-equal) and against float64 (1e-5)."""
    per_shape(False)
    each = query_all(scene, o, d, **settings)
    per_shape(True)
    assert query.broad_phase(mitsdf.sdf_shapes(scene)) is not None
    broad = query_all(scene, o, d, **settings)
    assert np.array_equal(each["t"], broad["t"])
    assert np.array_equal(each["blocked"], broad["blocked"])
    assert np.array_equal(each["shadow"], broad["shadow"])
    t_ref, clear = reference(o, d, spheres, boxes)
    hit = np.isfinite(t_ref)
    assert (clear & hit).sum() >= min_hits and (clear & ~hit).sum() >= min_hits // 4
    assert np.array_equal(np.isfinite(broad["t"][clear]), hit[clear])
    both = clear & hit
    # Relative to t, or to |o| for short rays: float32 rounding of the origin alone moves a hit
    # by ~6e-8 |o|, far above 1e-5 of a t of 1e-3.
    scale = np.maximum(t_ref[both], np.linalg.norm(o[both], axis=1))
    err = np.abs(broad["t"][both] - t_ref[both]) / scale
    assert err.max() <= 1e-5, err.max()
    return broad


def row(n, radius, spacing):
    return [((spacing * (i - (n - 1) / 2), 0.0, 0.0), radius) for i in range(n)]


@pytest.mark.parametrize("n, radius, spacing", [(8, 0.35, 0.3), (8, 0.5, 0.8), (12, 0.5, 0.5)],
                         ids=["row_r035_s03", "row_r05_s08", "row_half_overlap"])
def test01_rows_of_equal_overlapping_spheres(rng, per_shape, n, radius, spacing):
    spheres = row(n, radius, spacing)
    o, d = rays_at(rng, 20000, np.zeros(3), 0.5 * n * spacing, 6.0)
    check(load(spheres), o, d, per_shape, spheres)


def test02_lattice_of_overlapping_spheres(rng, per_shape):
    g = [-1.2, -0.6, 0.0, 0.6, 1.2]
    spheres = [((x, y, z), 0.4) for x in g for y in g for z in g]
    o, d = rays_at(rng, 20000, np.zeros(3), 3.0, 7.0)
    check(load(spheres), o, d, per_shape, spheres)


def test03_random_overlapping_spheres_and_boxes_and_rays_from_inside(rng, per_shape):
    spheres = [(rng.uniform(-1, 1, 3), rng.uniform(0.2, 0.6)) for _ in range(20)]
    boxes = [(rng.uniform(-1, 1, 3), rng.uniform(0.15, 0.5, 3)) for _ in range(20)]
    scene = load(spheres, boxes)
    o, d = rays_at(rng, 12000, np.zeros(3), 1.5, 5.0)
    check(scene, o, d, per_shape, spheres, boxes)
    # Rays starting inside the cluster, inside several boxes at once.
    o2 = rng.uniform(-1, 1, (12000, 3))
    d2 = rng.normal(size=(12000, 3))
    d2 /= np.linalg.norm(d2, axis=1, keepdims=True)
    check(scene, o2, d2, per_shape, spheres, boxes, min_hits=2000)


def test04_nested_coincident_and_touching_shapes(rng, per_shape):
    spheres = [((0, 0, 0), 1.0), ((0, 0, 0), 0.5), ((0.3, 0.2, 0), 0.2),   # nested
               ((2.5, 0, 0), 0.5), ((2.5, 0, 0), 0.5),                      # coincident
               ((-2.0, 0, 0), 0.5), ((-3.0, 0, 0), 0.5),                    # touching
               ((0, 2.0, 0), 0.4)]
    boxes = [((0, -2.0, 0), (0.5, 0.5, 0.5)), ((0, -2.0, 0), (0.5, 0.5, 0.5)),   # coincident
             ((1.0, -2.0, 0), (0.5, 0.5, 0.5))]                                  # touching
    o, d = rays_at(rng, 20000, np.zeros(3), 3.0, 8.0)
    check(load(spheres, boxes), o, d, per_shape, spheres, boxes)


def test05_threshold_count_with_the_default_per_shape(rng):
    """Exactly BROAD_PHASE_MIN overlapping equal spheres: the broad phase is on by default
    and still exact."""
    query._broad_phases.clear()
    spheres = row(query.BROAD_PHASE_MIN, 0.5, 0.8)
    scene = load(spheres)
    assert query.broad_phase(mitsdf.sdf_shapes(scene)) is not None
    o, d = rays_at(rng, 20000, np.zeros(3), 3.0, 6.0)
    t = query_all(scene, o, d)["t"]
    t_ref, clear = reference(o, d, spheres)
    hit = np.isfinite(t_ref)
    assert np.array_equal(np.isfinite(t[clear]), hit[clear])
    both = clear & hit
    assert both.sum() > 2000
    assert (np.abs(t[both] - t_ref[both]) / t_ref[both]).max() <= 1e-5


def test06_traced_overlapping_row_matches_the_per_shape_path(rng, per_shape):
    """Marched (closed_form off): the same marches, so the same t to the bit."""
    spheres = row(8, 0.35, 0.3)
    scene = load(spheres)
    o, d = rays_at(rng, 6000, np.zeros(3), 1.2, 6.0)
    per_shape(False)
    each = query_all(scene, o, d, closed_form=False)
    per_shape(True)
    broad = query_all(scene, o, d, closed_form=False)
    for k in ("t", "blocked", "shadow"):
        assert np.array_equal(each[k], broad[k]), k
    assert np.isfinite(broad["t"]).sum() > 1000


def test07_deferred_marches_find_what_the_walk_finds(rng, per_shape, monkeypatch):
    """Shadow rays among closed-form and marched (distorted) spheres, overlapping, rays from
    inside several boxes: the walks that defer the marched shapes' visits to a packed list
    (``broad_phase.DEFER_PER_RAY``; 0.01: the list overflows, those rays walked again) block
    exactly the rays, and give bit for bit the penumbra factors, that the walks marching them
    in place give, and the per-shape path."""
    from mitsdf.trace import broad_phase
    centres = rng.uniform(-0.6, 0.6, (24, 3))
    d = {"type": "scene"}
    for i, c in enumerate(centres):
        d[f"s{i:03d}"] = {"type": "sdf_sphere", "center": c.tolist(), "radius": 0.3}
        if i % 3 == 0:
            d[f"s{i:03d}"].update(distort_alpha=12.0, distort_beta=0.02)
    scene = mi.load_dict(d)
    o, dirs = rays_at(rng, 20000, np.zeros(3), 1.0, 3.0)
    short = to_ray(o, dirs, 2.5)
    # One origin for all rays (a width-1 origin, maxt and mask): the widest field decides.
    start = np.array([0.1, -0.2, -3.0])
    aim = rng.normal(size=(20000, 3)) * 0.4
    toward = (aim - start) / np.linalg.norm(aim - start, axis=1, keepdims=True)
    one = mi.Ray3f(mi.Point3f(*map(float, start)), to_ray(aim, toward).d, 3.0)
    calls = {"deferred": 0, "walked again": 0}
    deferred, walk = broad_phase.BroadPhase._deferred, broad_phase.BroadPhase._walk

    def counted(name, fn):
        def call(*a, **k):
            calls[name] += 1
            return fn(*a, **k)
        return call

    monkeypatch.setattr(broad_phase.BroadPhase, "_deferred", counted("deferred", deferred))
    monkeypatch.setattr(broad_phase.BroadPhase, "_walk", counted("walked again", walk))

    def both():
        return tuple(np.array(f) for ray in (short, one) for f in (
            mitsdf.ray_test(scene, ray), mitsdf.soft_shadow(scene, ray, 8.0, 96)))

    got = {}
    per_shape(False)
    got["each"] = both()
    per_shape(True)
    for n in (0, 0.01, broad_phase.DEFER_PER_RAY):
        monkeypatch.setattr(broad_phase, "DEFER_PER_RAY", n)
        before = dict(calls)
        got[n] = both()
        ran = {k: calls[k] - before[k] for k in calls}
        # 0: the walk in place (both queries, both rays); else deferred, and walked again
        # where the list overflowed: always at 0.01, not always at the default (the rays
        # from one origin into the cluster meet more than 4 marched spheres on average).
        if n == 0:
            assert ran == {"deferred": 0, "walked again": 4}, ran
        else:
            assert ran["deferred"] == 4, ran
            assert ran["walked again"] == 4 if n == 0.01 else ran["walked again"] < 4, (n, ran)
    blocked, factor = got["each"][:2]
    assert 2000 < blocked.sum() < len(o) - 2000
    assert ((factor > 0.01) & (factor < 0.99)).sum() > 1000     # penumbrae, not only 0 and 1
    assert 2000 < got["each"][2].sum() < len(o) - 2000
    for k, v in got.items():
        for a, b in zip(v, got["each"]):
            assert np.array_equal(a, b), k


def test08_deferred_marches_of_rays_from_one_origin(per_shape, monkeypatch):
    """Rays of one origin (width-1 origin, maxt and mask; ``mitsdf.ray_test`` accepts them)
    into a row of marched spheres, a few rays each (pairs a large share of the rays): the
    deferred walks find what the walks in place find (a width taken from the origin alone
    gave every pair to ray 0)."""
    from mitsdf.trace import broad_phase
    xs = np.linspace(-1.4, 1.4, 8)
    scene = mi.load_dict({"type": "scene", **{
        f"s{i}": {"type": "sdf_sphere", "center": [float(x), 0.0, 0.0], "radius": 0.15,
                  "distort_alpha": 12.0, "distort_beta": 0.02} for i, x in enumerate(xs)}})
    aim = np.array([[0.0, 1.0, 0.0], [0.0, -1.0, 0.0]] + [[x, 0.0, 0.0] for x in xs]
                   + [[x + 0.3, 0.1, 0.0] for x in xs[:-1]])
    toward = aim - np.array([0.0, 0.0, -3.0])
    toward /= np.linalg.norm(toward, axis=1, keepdims=True)
    ray = mi.Ray3f(mi.Point3f(0.0, 0.0, -3.0), to_ray(aim, toward).d)
    ray.maxt = mi.Float(5.0)
    got = {}
    per_shape(False)
    got["each"] = (np.array(mitsdf.ray_test(scene, ray)),
                   np.array(mitsdf.soft_shadow(scene, ray, 8.0, 96)))
    per_shape(True)
    for n in (0, broad_phase.DEFER_PER_RAY):
        monkeypatch.setattr(broad_phase, "DEFER_PER_RAY", n)
        got[n] = (np.array(mitsdf.ray_test(scene, ray)),
                  np.array(mitsdf.soft_shadow(scene, ray, 8.0, 96)))
    blocked = got["each"][0]
    assert blocked[2:10].all() and not blocked[:2].any()
    for k, (b, f) in got.items():
        assert np.array_equal(b, blocked), k
        assert np.array_equal(f, got["each"][1]), k


def test09_derivative_renders_walk_in_place(per_shape, monkeypatch):
    """sdf_phong's hard shadows among marched spheres defer their marches in a primal render
    and walk in place in a derivative render (``broad_phase.walks_in_place``: a deferral
    evaluated RBIntegrator's unused primal pass), both modes, with the gradient the same as
    with the deferral off everywhere."""
    from mitsdf.trace import broad_phase
    per_shape(True)
    T = mi.ScalarTransform4f
    d = {"type": "scene", "integrator": {"type": "sdf_phong", "shadows": "hard"},
         "sun": {"type": "directional", "direction": [0.3, -1.0, 0.4]},
         "sensor": {"type": "perspective", "to_world": T().look_at([0, 3, -4], [0, 0, 0],
                                                                    [0, 1, 0]),
                    "film": {"type": "hdrfilm", "width": 24, "height": 24}},
         "floor": {"type": "sdf_plane", "offset": -0.3}}
    for i in range(6):
        d[f"s{i}"] = {"type": "sdf_sphere", "center": [0.5 * i - 1.25, 0.0, 0.0],
                      "radius": 0.25, "distort_alpha": 8.0, "distort_beta": 0.02}
    scene = mi.load_dict(d)
    params = mi.traverse(scene)
    calls = []
    deferred = broad_phase.BroadPhase._deferred
    monkeypatch.setattr(broad_phase.BroadPhase, "_deferred",
                        lambda *a, **k: calls.append(1) or deferred(*a, **k))
    mi.render(scene, spp=1)
    assert calls, "the primal render defers"

    def gradient(mode):
        dr.enable_grad(params["s2.radius"])
        params.update()
        image = mi.render(scene, params, spp=2, seed=1)
        if mode == "reverse":
            dr.backward(dr.sum(image, axis=None))
            g = float(dr.grad(params["s2.radius"])[0])
        else:
            dr.set_grad(params["s2.radius"], 1.0)
            g = float(dr.sum(dr.forward_to(image), axis=None).array[0])
        dr.disable_grad(params["s2.radius"])
        params.update()
        return g

    for mode in ("reverse", "forward"):
        calls.clear()
        with_deferral = gradient(mode)
        # the custom op's primal (mi.render's own) defers; render_backward / _forward do not
        assert len(calls) <= 1, (mode, len(calls))
        monkeypatch.setattr(broad_phase, "DEFER_PER_RAY", 0)
        # (to rounding: the adjoint's atomic sums are not ordered)
        assert abs(with_deferral) > 1, mode
        assert gradient(mode) == pytest.approx(with_deferral, rel=1e-5), mode
        monkeypatch.setattr(broad_phase, "DEFER_PER_RAY", 4)
