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

from mitsdf import bounds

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
