"""Closed-form ray intersections of the undistorted primitives, for ``closed_form`` tracing.

Each returns (t_in, t_out): where the line o + t d enters and leaves the solid (t_in <= t_out,
either may be negative or infinite), NaN for both where the line misses it. ``o`` and ``d``
are in the primitive's own frame (centred; ``d`` need not be unit), ``t`` is the caller's ray
parameter. ``shape_trace.trace`` turns the pair into a hit with the tracer's rules (a start
clearly inside reports the exit; within tolerance of the surface counts as outside).

The sphere and the ellipsoid solve their quadratic in float64, as Mitsuba's ``sphere`` does:
in float32 the discriminant loses every digit for a small sphere seen from afar.
"""

import drjit as dr
import mitsuba as mi

from mitsdf.shapes import bounds

NAN = float("nan")


def _unit_sphere(o, d):
    """|o + t d| = 1 in float64."""
    o, d = mi.Vector3d(o), mi.Vector3d(d)
    a = dr.squared_norm(d)
    b = dr.dot(o, d)
    c = dr.squared_norm(o) - 1.0
    disc = dr.fma(b, b, -a * c)
    hit = disc >= 0.0
    s = dr.sqrt(dr.select(hit, disc, 0.0))
    # The root away from the cancellation first, the other from the product of the roots.
    q = -(b + dr.copysign(s, b))
    t_far_or_near = q / a
    t_other = c / q
    t_in = dr.minimum(t_far_or_near, t_other)
    t_out = dr.maximum(t_far_or_near, t_other)
    # q = 0 (o at the centre and... b = s = 0): the roots are +-sqrt(-c / a).
    degenerate = q == 0.0
    r0 = dr.sqrt(dr.maximum(-c / a, 0.0))
    t_in, t_out = dr.select(degenerate, -r0, t_in), dr.select(degenerate, r0, t_out)
    return (mi.Float(dr.select(hit, t_in, NAN)), mi.Float(dr.select(hit, t_out, NAN)))


def sphere(o, d, params):
    r = params["radius"]
    return _unit_sphere(o / r, d / r)


def ellipsoid(o, d, params):
    r = params["radii"]
    return _unit_sphere(o / r, d / r)


def box(o, d, params):
    h = params["half_extents"]
    t_in, t_out = bounds.clip_box(o, d, -h, h)   # the slab test the bounds clip with
    hit = t_in <= t_out
    return dr.select(hit, t_in, NAN), dr.select(hit, t_out, NAN)


def plane(o, d, params):
    """The half-space n.q <= offset: entered where the ray goes against n."""
    n = params["normal"]
    nd = dr.dot(n, d)
    t = (params["offset"] - dr.dot(n, o)) / nd
    into = nd < 0.0
    inside = dr.dot(n, o) <= params["offset"]
    parallel = nd == 0.0
    t_in = dr.select(into, t, -dr.inf)
    t_out = dr.select(into, dr.inf, t)
    # Parallel: all inside or nothing.
    t_in = dr.select(parallel, dr.select(inside, -dr.inf, NAN), t_in)
    t_out = dr.select(parallel, dr.select(inside, dr.inf, NAN), t_out)
    return t_in, t_out


def _quadratic(a, b, c):
    """The roots t_in <= t_out of a t^2 + 2 b t + c = 0 in float64 (NaN: none; a = 0: the
    whole line where c <= 0, else none)."""
    disc = dr.fma(b, b, -a * c)
    s = dr.sqrt(dr.maximum(disc, 0.0))
    q = -(b + dr.copysign(s, b))
    r1, r2 = q / a, c / q
    t_in, t_out = dr.minimum(r1, r2), dr.maximum(r1, r2)
    flat = a == 0.0
    t_in = dr.select(flat, dr.select(c <= 0.0, -dr.inf, NAN), dr.select(disc >= 0.0, t_in, NAN))
    t_out = dr.select(flat, dr.select(c <= 0.0, dr.inf, NAN), dr.select(disc >= 0.0, t_out, NAN))
    return t_in, t_out


def _slab(o, d, lo, hi):
    """Where o + t d (scalars along one axis) lies in [lo, hi] (float64; NaN: never)."""
    ta, tb = (lo - o) / d, (hi - o) / d
    parallel = d == 0.0
    inside = (o >= lo) & (o <= hi)
    t_in = dr.select(parallel, dr.select(inside, -dr.inf, NAN), dr.minimum(ta, tb))
    t_out = dr.select(parallel, dr.select(inside, dr.inf, NAN), dr.maximum(ta, tb))
    return t_in, t_out


def _tube(o, d, axis, radius, length):
    """The finite tube {|(x - (x.axis) axis)| <= radius, 0 <= x.axis <= length} (float64)."""
    oa, da = dr.dot(o, axis), dr.dot(d, axis)
    op, dp = o - oa * axis, d - da * axis
    t0, t1 = _quadratic(dr.squared_norm(dp), dr.dot(op, dp), dr.squared_norm(op) - radius * radius)
    s0, s1 = _slab(oa, da, 0.0, length)
    t_in, t_out = dr.maximum(t0, s0), dr.minimum(t1, s1)
    hit = t_in <= t_out       # false where any is NaN
    return dr.select(hit, t_in, NAN), dr.select(hit, t_out, NAN)


def cylinder(o, d, params):
    """The capped cylinder along y: the infinite tube's interval within the slab |y| <= h."""
    r, h = mi.Float64(params["radius"]), mi.Float64(params["half_height"])
    o, d = mi.Vector3d(o) + mi.Vector3d(0.0, h, 0.0), mi.Vector3d(d)
    t_in, t_out = _tube(o, d, mi.Vector3d(0.0, 1.0, 0.0), r, 2.0 * h)
    return mi.Float(t_in), mi.Float(t_out)


def capsule(o, d, params):
    """A convex union of a tube and two balls: the line's interval is the union of theirs (the
    smallest entry and the largest exit among the pieces it meets)."""
    a, b, r = mi.Vector3d(params["a"]), mi.Vector3d(params["b"]), mi.Float64(params["radius"])
    o, d = mi.Vector3d(o), mi.Vector3d(d)
    length = dr.norm(b - a)
    axis = (b - a) / length
    pieces = [_tube(o - a, d, axis, r, length)]
    for c in (a, b):
        t0, t1 = _quadratic(dr.squared_norm(d), dr.dot(o - c, d), dr.squared_norm(o - c) - r * r)
        pieces.append((t0, t1))
    t_in, t_out = mi.Float64(dr.inf), mi.Float64(-dr.inf)
    for t0, t1 in pieces:
        ok = t0 <= t1
        t_in = dr.select(ok, dr.minimum(t_in, t0), t_in)
        t_out = dr.select(ok, dr.maximum(t_out, t1), t_out)
    hit = t_in <= t_out
    return mi.Float(dr.select(hit, t_in, NAN)), mi.Float(dr.select(hit, t_out, NAN))
