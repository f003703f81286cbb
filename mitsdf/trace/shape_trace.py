"""The tracing entry points of one SDF shape, given its ``ShapeRecord``: the kernel-layer
halves of a shape's ``ray_intersect_preliminary`` and ``compute_surface_interaction`` (the hit
geometry: normal, uv), and the soft-shadow march.

Gradients: the march is detached (it reads the record's detached values and a detached copy
of the ray). Where AD is wanted, ``attach_hit`` attaches a hit by implicit differentiation.

Conventions: rays are world rays; each shape is traced in its centred local frame (where
floats keep the most precision) with the world ray parameter t, so hits of different shapes
compare directly.
"""

import drjit as dr
import mitsuba as mi

from mitsdf.shapes import bounds
from mitsdf.shapes.shape_record import widened
from mitsdf.trace.shadow import factor as penumbra_factor, soft_shadow as march_soft_shadow
from mitsdf.trace.tracer import TraceResult, hit_tolerance, sphere_trace


# Relative step of the attached normal's central differences (see ``attach_hit``).
NORMAL_FD = 1e-3


def detached(ray):
    """``ray`` itself, or a detached copy where its origin, direction or maxt carry
    gradients: the symbolic marches must not see an attached variable."""
    if not dr.grad_enabled(ray.o, ray.d, ray.maxt):
        return ray
    return mi.Ray3f(dr.detach(ray.o), dr.detach(ray.d), dr.detach(ray.maxt), ray.time,
                    ray.wavelengths)


def local_ray(record, ray):
    """Origin and direction in the centred local frame (d is not unit where to_world scales)."""
    v = record.values
    return v["to_local"] @ ray.o - v["center"], v["to_local"] @ ray.d


def clip(bound, o, d):
    if bound[0] == "box":
        return bounds.clip_box(o, d, bound[1], bound[2])
    return bounds.clip_slab(o, d, *bound[1:])


def _step_scale(record, d, settings):
    return record.values["inv_lipschitz"] / (dr.norm(d) * settings.lipschitz_scale)


def trace(record, ray, settings, tmax, active=True):
    """Nearest hit of ``ray`` in (0, tmax]: a ``TraceResult``, t in world units. Detached:
    nothing here records an AD graph."""
    ray = detached(ray)
    o, d = local_ray(record, ray)
    if record.exact is not None and settings.closed_form:
        return _closed_form(record, o, d, settings, tmax, active)
    t0, t1 = clip(record.bound, o, d)
    if record.bound[0] == "slab":
        # From the solid's side of a slab (a plane's, which hugs the surface) the march starts
        # at the origin: at the slab's entry it would begin within tolerance of the surface,
        # which counts as outside, and miss the exit.
        _, n, lo, _ = record.bound
        t0 = dr.select(dr.dot(n, o) < lo, 0.0, t0)
    return sphere_trace(record.local_distance, o, d, t0, dr.minimum(t1, tmax),
                        _step_scale(record, d, settings), settings, active)


def _closed_form(record, o, d, settings, tmax, active):
    """The hit of an undistorted primitive from its closed form (``record.exact``: where the
    line enters and leaves the solid), by the tracer's rules: a ray starting clearly inside
    (deeper than the hit tolerance) is hit where it leaves; a start within tolerance of the
    surface counts as outside, hit at its start if the ray goes through the solid, not if it
    leaves the surface."""
    t_in, t_out = record.exact(o, d, record.params)
    scale = dr.rcp(dr.norm(d))
    tol = hit_tolerance(mi.Float(0.0), dr.norm(o) * scale, settings)
    inside = record.local_distance(o) * scale < -tol
    t = dr.select(inside, t_out, dr.select(t_in >= 0.0, t_in,
                                           dr.select(t_out > tol, 0.0, dr.inf)))
    hit = mi.Bool(active) & (t <= tmax) & dr.isfinite(t)
    return TraceResult(dr.select(hit, t, dr.inf), hit, mi.UInt32(0), mi.Bool(False))


def soft_shadow(record, ray, tmax, k, max_steps, settings, active=True):
    """Penumbra factor in [0, 1] (0: blocked) of the shape along a shadow ray, and steps
    (detached)."""
    ray = detached(ray)
    o, d = local_ray(record, ray)
    t0, t1 = clip(record.shadow_bound, o, d)
    t1 = dr.minimum(t1, tmax)
    scale = _step_scale(record, d, settings)
    if record.penumbra is not None and settings.closed_form:
        return _closed_form_penumbra(record, o, d, t0, t1, scale, k, settings, active)
    return march_soft_shadow(record.local_distance, o, d, t0, t1, scale, k, max_steps,
                             settings, active)


def _closed_form_penumbra(record, o, d, t0, t1, scale, k, settings, active):
    """The march's factor from the exact minimum of h / t over the same interval
    (``mitsdf.trace.penumbras``), with the march's rule at its start: an origin within the hit
    tolerance of the surface (or inside) is blocked."""
    origin_scale = dr.norm(o) / dr.norm(d)
    blocked = record.local_distance(o) * scale < hit_tolerance(mi.Float(0.0), origin_scale,
                                                               settings)
    active = mi.Bool(active) & (t0 <= t1) & (t1 > 0.0)
    # t0 = 0 would divide by zero: h / t is +inf there for an origin outside.
    t0 = dr.maximum(t0, dr.maximum(t1, 1.0) * 1e-30)
    res = penumbra_factor(k * scale * record.penumbra(o, d, t0, t1, record.params))
    return dr.select(active, dr.select(blocked, 0.0, res), 1.0), mi.UInt32(0)


AXES = ((1, 0, 0), (0, 1, 0), (0, 0, 1))


def local_gradient(record, q, settings=None):
    """The gradient of the record's distance at the local point q, detached: the record's
    closed form where it has one (an undistorted primitive's ``GRADIENT``), else by
    reverse-mode AD on a detached copy of q (the record's values are detached too, so no
    gradient leaks into a parameter); or central differences when ``settings.normals ==
    "fd"``."""
    q = dr.detach(q)
    if record.gradient is not None and (settings is None or settings.normals == "ad"):
        # The undistorted primitive's own (exact, as AD's): no AD graph to trace per frame.
        return dr.detach(record.gradient(q, record.params))
    if settings is not None and settings.normals == "fd":
        h = settings.fd_step
        return mi.Vector3f([record.local_distance(q + h * mi.Vector3f(e))
                            - record.local_distance(q - h * mi.Vector3f(e)) for e in AXES])
    with dr.resume_grad():
        dr.enable_grad(q)
        f = record.local_distance(q)
        dr.backward_from(f)
        return dr.detach(dr.grad(q))


def normal(record, ray, t, settings=None):
    """Unit world normal at o + t d, pointing out of the solid: the exact gradient by AD, or
    central differences when ``settings.normals == "fd"`` (measured in the benchmark).
    Detached."""
    o, d = local_ray(record, ray)
    g = local_gradient(record, dr.fma(d, t, o), settings)
    return dr.normalize(mi.Vector3f(record.values["to_world"] @ mi.Normal3f(g)))


def attach_hit(record, arecord, ray, t, geometry, follow_shape=False):
    """A hit at the detached ``t`` re-attached by implicit differentiation: attached ``t``,
    ``p`` and geometry (normal, uv, dp_du, dp_dv, as ``mitsdf.trace.query._geometry``), whose primal
    values are exactly the detached ones (``geometry``, t and o + t d) and whose derivatives
    follow the ray (origin, direction) and the parameters held attached in ``arecord``
    (``shape_record.attached``; ``record`` itself for ray derivatives alone).

    With f the shape's full distance (distortion and remap included) in the centred local
    frame and q(t) = to_local(o + t d) - center, both attached:
    t = t_hat - f(q(t_hat)) / detach(df/dt), df/dt = dot(grad f, to_local d) the true slope
    (not the unit normal's: under a remap |grad f| is far from 1). The normal is
    to_world(grad f) at the attached point q(t), normalised, grad f's derivatives those of
    central differences of the attached f (step ``NORMAL_FD`` times the point's size; Dr.Jit
    has no second-order AD for the Hessian), its primal value the exact (AD) gradient; uv and dp_du, dp_dv are the
    parameterisation at the attached point. ``follow_shape`` (``mi.RayFlags.FollowShape``):
    p and the normal move with the shape's frame (to_world, center) as fixed points of it,
    t = |p - o| / |d|, uv static, as Mitsuba's shapes do."""
    n0, uv0, du0, dv0 = geometry
    t_hat = dr.detach(t)
    arecord = widened(arecord, dr.width(t_hat))
    v = arecord.values
    o, d = local_ray(arecord, ray)
    g0 = local_gradient(record, dr.fma(dr.detach(d), t_hat, dr.detach(o)))
    if follow_shape:
        q0 = dr.detach(dr.fma(d, t_hat, o))
        p = v["to_world"] @ mi.Point3f(q0 + v["center"])
        n = dr.normalize(mi.Vector3f(v["to_world"] @ mi.Normal3f(g0)))
        ta = dr.sqrt(dr.squared_norm(p - ray.o) / dr.squared_norm(ray.d))
        p = dr.replace_grad(dr.fma(dr.detach(ray.d), t_hat, dr.detach(ray.o)), p)
        if record.uv is None:
            frame = mi.Frame3f(dr.replace_grad(n0, n))
            return dr.replace_grad(t_hat, ta), p, (frame.n, uv0, frame.s, frame.t)
        _, du, dv = record.uv(q0, record.params)
        return (dr.replace_grad(t_hat, ta), p,
                (dr.replace_grad(n0, n), uv0,
                 dr.replace_grad(du0, v["to_world"] @ mi.Vector3f(du)),
                 dr.replace_grad(dv0, v["to_world"] @ mi.Vector3f(dv))))
    slope = dr.dot(g0, dr.detach(d))
    f = arecord.local_distance(dr.fma(d, t_hat, o))
    ta = dr.replace_grad(t_hat, t_hat - f / slope)
    q = dr.fma(d, ta, o)
    h = NORMAL_FD * dr.maximum(dr.max(dr.abs(dr.detach(q))), 1e-6)
    g = mi.Vector3f([arecord.local_distance(q + h * mi.Vector3f(e))
                     - arecord.local_distance(q - h * mi.Vector3f(e)) for e in AXES]) / (2.0 * h)
    # Only the differences' derivatives are used: the primal is the exact gradient g0, so
    # normalising divides by the exact length (the differences' rounding, ~1e-7 / h, stays
    # out of the derivative's tangential part).
    g = g0 + (g - dr.detach(g))
    n = dr.replace_grad(n0, dr.normalize(mi.Vector3f(v["to_world"] @ mi.Normal3f(g))))
    p = dr.fma(ray.d, ta, ray.o)
    if arecord.uv is None:
        frame = mi.Frame3f(n)
        return ta, p, (n, uv0, frame.s, frame.t)
    uv, dp_du, dp_dv = arecord.uv(q, arecord.params)
    return ta, p, (n, dr.replace_grad(uv0, mi.Point2f(uv)),
                   dr.replace_grad(du0, v["to_world"] @ mi.Vector3f(dp_du)),
                   dr.replace_grad(dv0, v["to_world"] @ mi.Vector3f(dp_dv)))


def surface_uv(record, p):
    """uv, dp_du and dp_dv (world) of the record's parameterisation at the world point p (a
    hit): evaluated at q = to_local(p) - center, the derivatives mapped with to_world (a
    record without one, ``record.uv`` None, is the caller's case: ``query._geometry``).
    Detached, like ``normal``."""
    v = record.values
    q = dr.detach(v["to_local"] @ mi.Point3f(p) - v["center"])
    uv, dp_du, dp_dv = record.uv(q, record.params)
    to_world = v["to_world"]
    return uv, to_world @ mi.Vector3f(dp_du), to_world @ mi.Vector3f(dp_dv)
