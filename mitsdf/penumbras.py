"""Closed-form soft shadows of undistorted primitives, for ``closed_form`` tracing.

The soft-shadow march (``mitsdf.shadow``) estimates the penumbra term min over t of
k h(t) / t along the shadow ray, h the distance in t units, sampling it where its steps land.
Where the distance has a closed form along a line, the minimum has one too: each function
here returns min over t in [t0, t1] of f(o + t d) / t, f the primitive's distance in its own
frame (``o``, ``d`` as in ``mitsdf.intersections``; 0 < t0 <= t1, t1 may be infinite). The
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
limit sqrt(a)), one evaluation. Float64, as the intersection: from afar the terms cancel in
float32.
"""

import drjit as dr
import mitsuba as mi


def _ratio(a, b, c, r, t):
    """(|o + t d| - r) / t at a finite t > 0 (float64), without the cancellation of s - r."""
    e = dr.fma(t, dr.fma(a, t, 2.0 * b), c - r * r)     # s^2 - r^2
    return e / ((dr.sqrt(dr.maximum(e + r * r, 0.0)) + r) * t)


def sphere(o, d, t0, t1, params):
    o, d = mi.Vector3d(o), mi.Vector3d(d)
    t0, t1 = mi.Float64(t0), mi.Float64(t1)
    r = mi.Float64(params["radius"])
    a, b, c = dr.squared_norm(d), dr.dot(o, d), dr.squared_norm(o)
    e = c - r * r
    A = dr.fma(r * r, a, -b * b)
    half_b = -b * e
    s = r * dr.safe_sqrt(e * dr.maximum(dr.fma(a, c, -b * b), 0.0))
    # The root away from the cancellation, the other from the product of the roots (c e / A).
    q = -(half_b + dr.copysign(s, half_b))
    t_star = mi.Float64(dr.inf)
    for t in (q / A, -c * e / q):
        t_star = dr.select((t > 0.0) & (dr.fma(b, t, c) >= 0.0) & dr.isfinite(t), t, t_star)
    t = dr.clip(t_star, t0, t1)
    return mi.Float(dr.select(dr.isfinite(t), _ratio(a, b, c, r, t), dr.sqrt(a)))
