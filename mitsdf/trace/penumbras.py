"""Closed-form soft shadows of undistorted primitives, for ``closed_form`` tracing.

The soft-shadow march (``mitsdf.trace.shadow``) estimates the penumbra term min over t of
k h(t) / t along the shadow ray, h the distance in t units, sampling it where its steps land.
Where the distance has a closed form along a line, the minimum has one too: each function
here returns min over t in [t0, t1] of f(o + t d) / t, f the primitive's distance in its own
frame (``o``, ``d`` as in ``mitsdf.trace.intersections``; 0 < t0 <= t1, t1 may be infinite). The
caller turns it into the march's factor (times k and the step scale, clipped, smoothstep), so
switching ``closed_form`` off changes the penumbra only by the march's sampling error.

Sphere, f = |q| - r with q = o + t d: with a = |d|^2, b = o.d, c = |o|^2, s(t) = |q(t)|,
d/dt [(s - r) / t] = 0  <=>  t (a t + b) / s = s - r  <=>  r s = b t + c, whose square is the
quadratic (r^2 a - b^2) t^2 + 2 b (r^2 - c) t + c (r^2 - c) = 0; its roots with b t + c >= 0
are the stationary points. Their discriminant is r^2 (c - r^2)(a c - b^2) >= 0 from outside
(c > r^2; a c >= b^2 by Cauchy-Schwarz). From outside at most one root t* > 0 keeps
b t + c >= 0 (none of 2e6 random rays had two), and since (s - r) / t falls from +inf at 0, it
is the minimum: the term falls to t* and rises after, towards sqrt(a); without t* it only
falls. So its minimum over [t0, t1] is at t* clamped to [t0, t1] (t1 -> inf without t*: the
limit sqrt(a)), one evaluation.

Float32, in forms that do not cancel: e = c - r^2 as (|o| - r)(|o| + r), a c - b^2 as
|o x d|^2, r^2 a - b^2 as |o x d|^2 - a e, the roots as in ``mitsdf.trace.intersections``, and
(s - r) / t as (|q|^2 - r^2) / ((|q| + r) t) with q the point itself. The factor needs the
minimum to about 1e-4 of the shadow's scale, not the hit's 1e-7 (float64 there).
"""

import drjit as dr
import mitsuba as mi


def _ratio(o, d, r, t):
    """(|o + t d| - r) / t at a finite t > 0."""
    q = dr.fma(d, t, o)
    s2 = dr.squared_norm(q)
    return (s2 - r * r) / ((dr.sqrt(s2) + r) * t)


def sphere(o, d, t0, t1, params):
    r = params["radius"]
    a, b, c = dr.squared_norm(d), dr.dot(o, d), dr.squared_norm(o)
    norm_o = dr.sqrt(c)
    e = (norm_o - r) * (norm_o + r)
    m = dr.squared_norm(dr.cross(o, d))
    A = dr.fma(-a, e, m)
    half_b = -b * e
    s = r * dr.safe_sqrt(e * m)
    # The root away from the cancellation, the other from the product of the roots (-c e / A).
    q = -(half_b + dr.copysign(s, half_b))
    t_star = mi.Float(dr.inf)
    for t in (q / A, -c * e / q):
        t_star = dr.select((t > 0.0) & (dr.fma(b, t, c) >= 0.0) & dr.isfinite(t), t, t_star)
    t = dr.clip(t_star, t0, t1)
    return dr.select(dr.isfinite(t), _ratio(o, d, r, t), dr.sqrt(a))
