"""What the property-based tests (issue 19: tests/test_properties.py, the primitives;
tests/test_properties_composition.py, composites and modifiers) share: hypothesis's settings,
the strategies of the documented parameter ranges, the primitives' float64 fields, and the
properties checked on one scene against its float64 field (``check_field``)."""

import mitsuba as mi
import numpy as np
from hypothesis import HealthCheck, settings
from hypothesis import strategies as st

from mitsdf_studies import reference as ref
from mitsdf_studies.rays import mitsdf_hits

PROPERTY = settings(max_examples=20, deadline=None, derandomize=True, database=None,
                    suppress_health_check=[HealthCheck.too_slow, HealthCheck.data_too_large])
RAYS = 48
H = 2e-3          # the float64 march's sampling step (world units)
T_END = 10.0      # how far along each ray the float64 march looks
SHIFT = 5e-3      # the field's shift of the robustness rule: about 1e-3 t at t ~ 5


def floats(lo, hi):
    return st.floats(lo, hi, allow_nan=False, allow_infinity=False)


def vec(lo, hi):
    return st.lists(floats(lo, hi), min_size=3, max_size=3)


# The documented ranges, kept away from the degenerate ends that docs/extremes.md studies.
PRIMITIVES = {
    "sphere": st.fixed_dictionaries({"radius": floats(0.2, 1.2)}),
    "box": st.fixed_dictionaries({"half_extents": vec(0.1, 0.9)}),
    "torus": st.tuples(floats(0.3, 0.9), floats(0.1, 0.9)).map(
        lambda v: {"major_radius": v[0], "minor_radius": v[0] * v[1]}),
    "ellipsoid": st.fixed_dictionaries({"radii": vec(0.15, 1.0)}),
    "plane": st.tuples(vec(-1.0, 1.0), floats(-0.3, 0.3)).filter(
        lambda v: np.linalg.norm(v[0]) > 0.3).map(
        lambda v: {"normal": list(np.array(v[0]) / np.linalg.norm(v[0])), "offset": v[1]}),
}
AXES = st.sampled_from(["xyz", "y", "xz", "x", "yz"])
DISTORTION = st.one_of(st.none(), st.fixed_dictionaries(
    {"distort_alpha": floats(0.5, 8.0), "distort_beta": floats(0.01, 0.25), "distort_axes": AXES}))
REMAP = st.one_of(st.none(), st.tuples(floats(0.05, 0.3), floats(-0.2, 0.2), floats(0.1, 0.5),
                                       st.booleans()).map(
    lambda v: {"remap_gamma": v[0], "remap_delta": v[1],
               "remap_epsilon": v[1] + (v[2] if v[3] else -v[2])}))
TRANSFORM = st.one_of(st.none(), st.tuples(vec(-1, 1), floats(0, 180), floats(0.6, 1.6),
                                           vec(-0.3, 0.3)).filter(
    lambda v: np.linalg.norm(v[0]) > 0.2))


def field64(kind, params):
    """The primitive's field in float64, q (n, 3) in its frame."""
    if kind == "sphere":
        return lambda q: ref.sdf_sphere64(q, params["radius"])
    if kind == "box":
        return lambda q: ref.sdf_box64(q, np.array(params["half_extents"]))
    if kind == "torus":
        return lambda q: ref.sdf_torus64(q, params["major_radius"], params["minor_radius"])
    if kind == "ellipsoid":   # mitsdf's bound (primitives.ellipsoid), zero on the same surface
        r = np.array(params["radii"])
        return lambda q: np.maximum((np.linalg.norm(q / r, axis=1) - 1.0) * r.min(),
                                    ref.sdf_box64(q, r))
    n = np.array(params["normal"])
    return lambda q: q @ n - params["offset"]


def matrix(transform):
    """The 4x4 to_world of a drawn (axis, angle, scale, move); scale a float or a 3-list."""
    if transform is None:
        return np.eye(4)
    axis, angle, scale, move = transform
    m = mi.ScalarTransform4f().translate(move).rotate(axis, angle).scale(scale)
    return np.array(m.matrix, np.float64)


def check_field(scene, F, target, seed):
    """The properties of one scene against its float64 field ``F`` (world points (n, 3) ->
    values, negative inside), on ``RAYS`` random rays from 5 units around ``target`` (those
    that start outside); returns the numbers of robust rays and of rays:
    - no NaN in t or the normal, and every normal a unit vector;
    - every hit lies on the surface: |F| / |grad F| at the hit is within 1e-3 t of zero;
    - no normal faces along the ray (n . d < 0);
    - on robust rays (those that keep their crossing, or their miss, when F's surface moves
      by about 1e-3 t either way: F -+ SHIFT), hit and miss agree with the float64 march of
      F, and t is within 1e-3 relative."""
    rng = np.random.default_rng(seed)
    o, d = ref.rays_at(rng, RAYS, target, 1.2, 5.0)
    outside = F(o) > 1e-2
    o, d = o[outside], d[outside]
    t, n = mitsdf_hits(scene, o, d)
    hit = np.isfinite(t)
    assert not np.isnan(t).any() and not np.isnan(n[hit]).any()
    assert np.allclose(np.linalg.norm(n[hit], axis=1), 1.0, atol=1e-4)
    assert np.all(np.sum(n[hit] * d[hit], axis=1) < 0.0), "a normal faces along its ray"
    p = o[hit] + t[hit, None] * d[hit]
    grad = np.linalg.norm(ref.gradient64(F, p), axis=1)
    off = np.abs(F(p)) / np.maximum(grad, 1e-12)
    assert np.all(off <= 1e-3 * t[hit] + 1e-6), f"hit off the surface by {off.max():.2e}"
    # Robust rays keep their crossing when the surface moves by about 1e-3 t either way (the
    # field shifted by SHIFT): clear hits move by little, clear misses still miss. A sliver
    # shallower than that (a fold of a strong distortion) is a graze, which the tracer passes.
    march = lambda G: ref.march_first_root(G, o, d, 0.0, T_END, H)[0]  # noqa: E731
    t_ref, t_out, t_in = march(F), march(lambda q: F(q) - SHIFT), march(lambda q: F(q) + SHIFT)
    with np.errstate(invalid="ignore"):
        robust_hit = (np.isfinite(t_in) & (np.abs(t_out - t_ref) <= 1e-2 * t_ref)
                      & (np.abs(t_in - t_ref) <= 1e-2 * t_ref))
    clear = robust_hit | ~np.isfinite(t_out)
    near = hit & (t <= T_END)    # the float64 march looks as far as T_END (planes reach farther)
    assert np.array_equal(near[clear], robust_hit[clear]), "hit/miss disagrees"
    both = robust_hit & near
    if both.any():
        assert np.max(np.abs(t[both] - t_ref[both]) / t_ref[both]) <= 1e-3
    return clear.sum(), len(o)
