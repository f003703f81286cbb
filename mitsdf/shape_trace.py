"""The tracing entry points of one SDF shape, given its ``ShapeRecord``: the kernel-layer
halves of a shape's ``ray_intersect_preliminary`` and ``compute_surface_interaction`` (the hit
geometry: normal, uv), and the soft-shadow march.

Conventions: rays are world rays; each shape is traced in its centred local frame (where
floats keep the most precision) with the world ray parameter t, so hits of different shapes
compare directly.
"""

import drjit as dr
import mitsuba as mi

from mitsdf import bounds
from mitsdf.shadow import soft_shadow as march_soft_shadow
from mitsdf.tracer import TraceResult, sphere_trace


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
    o, d = local_ray(record, ray)
    if record.exact is not None:
        t = record.exact(o, d, record.params)
        hit = mi.Bool(active) & (t >= 0) & (t <= tmax) & dr.isfinite(t)
        zero = mi.UInt32(0)
        return TraceResult(dr.select(hit, t, dr.inf), hit, zero, mi.Bool(False))
    t0, t1 = clip(record.bound, o, d)
    return sphere_trace(record.local_distance, o, d, t0, dr.minimum(t1, tmax),
                        _step_scale(record, d, settings), settings, active)


def soft_shadow(record, ray, tmax, k, max_steps, settings, active=True):
    """Penumbra factor in [0, 1] (0: blocked) of the shape along a shadow ray, and steps."""
    o, d = local_ray(record, ray)
    t0, t1 = clip(record.shadow_bound, o, d)
    return march_soft_shadow(record.local_distance, o, d, t0, dr.minimum(t1, tmax),
                             _step_scale(record, d, settings), k, max_steps, settings, active)


def normal(record, ray, t, settings=None):
    """Unit world normal at o + t d, pointing out of the solid: the exact gradient by AD, or
    central differences when ``settings.normals == "fd"`` (measured in the benchmark)."""
    o, d = local_ray(record, ray)
    q = dr.detach(dr.fma(d, t, o))
    if settings is not None and settings.normals == "fd":
        h = settings.fd_step
        g = mi.Vector3f([record.local_distance(q + h * e) - record.local_distance(q - h * e)
                         for e in (mi.Vector3f(1, 0, 0), mi.Vector3f(0, 1, 0),
                                   mi.Vector3f(0, 0, 1))])
    else:
        with dr.resume_grad():
            dr.enable_grad(q)
            f = record.local_distance(q)
            dr.backward_from(f)
            g = dr.detach(dr.grad(q))
    return dr.normalize(mi.Vector3f(record.values["to_world"] @ mi.Normal3f(g)))


def surface_uv(record, p):
    """uv, dp_du and dp_dv (world) of the record's parameterisation at the world point p (a
    hit): evaluated at q = to_local(p) - center, the derivatives mapped with to_world. A
    record without a parameterisation (``record.uv`` None) gives uv = 0 and dp_du = dp_dv = 0.
    Detached, like ``normal``."""
    if record.uv is None:
        return mi.Point2f(0.0), mi.Vector3f(0.0), mi.Vector3f(0.0)
    v = record.values
    q = dr.detach(v["to_local"] @ mi.Point3f(p) - v["center"])
    uv, dp_du, dp_dv = record.uv(q, record.params)
    to_world = v["to_world"]
    return uv, to_world @ mi.Vector3f(dp_du), to_world @ mi.Vector3f(dp_dv)
