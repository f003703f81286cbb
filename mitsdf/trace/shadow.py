"""The one soft-shadow marcher: penumbra estimate along a shadow ray over one SDF shape.

Conventions as in ``mitsdf.trace.tracer``: local ray o + t d, ``distance`` the shape's bound in local
units, ``step_scale`` = 1 / (L |d|) converting it to a safe radius in t.

The classic estimate min(k h / t) over the step points bands, because h is only seen where the
march happens to land. The improved estimate (S. Aaltonen, GDC 2018, popularised by I. Quilez,
"soft shadows in raymarched SDFs") intersects the unbounding spheres of two consecutive steps
to estimate the closest approach *between* them, which makes the penumbra continuous in the
ray. A safe radius below the hit tolerance is an occluder: factor 0. The result is
smoothstep-shaped, in [0, 1], and tends to the hard shadow as k grows. Where the minimum has
a closed form (the undistorted sphere, ``mitsdf.trace.penumbras``), ``shape_trace`` takes it instead
of marching.
"""

import drjit as dr
import mitsuba as mi

from mitsdf.trace.tracer import hit_tolerance


def soft_shadow(distance, o, d, tmin, tmax, step_scale, k, max_steps, settings, active=True):
    origin_scale = dr.norm(o) / dr.norm(d)
    active = mi.Bool(active) & (tmin <= tmax)
    t = dr.select(active, dr.maximum(tmin, 0.0), 0.0)   # current ray parameter
    res = mi.Float(1.0)                                  # penumbra factor so far
    h_prev = mi.Float(1e20)                              # safe radius at the previous step
    steps = mi.UInt32(0)

    def cond(t, res, h_prev, steps, active):
        return active

    def body(t, res, h_prev, steps, active):
        h = distance(dr.fma(d, t, o)) * step_scale
        steps += 1
        # Closest approach between this step and the previous one: the point where the two
        # unbounding spheres meet lies y behind t at a distance x from the ray.
        y = dr.minimum(dr.square(h) / (2.0 * h_prev), h)
        x = dr.safe_sqrt(dr.square(h) - dr.square(y))
        res = dr.minimum(res, k * x / dr.maximum(t - y, 1e-30))
        blocked = h < hit_tolerance(t, origin_scale, settings)
        res = dr.select(blocked, 0.0, res)
        h_prev = h
        t += dr.maximum(h, 0.0)
        active &= ~blocked & (t <= tmax) & (steps < max_steps) & (res > 0.0)
        return t, res, h_prev, steps, active

    t, res, h_prev, steps, active = dr.while_loop(
        state=(t, res, h_prev, steps, active), cond=cond, body=body,
        labels=("t", "res", "h_prev", "steps", "active"), label="mitsdf.soft_shadow")
    return factor(res), steps


def factor(res):
    """The penumbra factor of the estimate min k h / t: clipped to [0, 1], smoothstep."""
    res = dr.clip(res, 0.0, 1.0)
    return res * res * (3.0 - 2.0 * res)
