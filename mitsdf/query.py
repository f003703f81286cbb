"""The scene query: the nearest hit over the SDF shapes and Mitsuba's native shapes."""

import drjit as dr
import mitsuba as mi

from mitsdf.tracer import TracerSettings, only_where


def sdf_shapes(scene):
    """The scene's mitsdf shapes, in a stable order (``scene.shapes()`` is not file order)."""
    from mitsdf.plugins.sdf_shape import SDFShape
    shapes = [s for s in scene.shapes() if isinstance(s, SDFShape)]
    return sorted(shapes, key=lambda s: s.id())


def ray_intersect(scene, ray, active=True, settings=None, **tracer_settings):
    """Like ``scene.ray_intersect``: a ``mi.SurfaceInteraction3f`` for the nearest hit.

    SDF hits fill ``t``, ``p``, ``n`` (= ``sh_frame.n``, unit, out of the solid), ``sh_frame``,
    ``wi``, ``shape``, ``time`` and ``wavelengths``; their ``uv`` is zero. ``tracer_settings``
    are the fields of ``TracerSettings`` (``max_steps``, ``epsilon``, ``relaxation``, ...).
    """
    si, _ = intersect_with_stats(scene, ray, active, settings, **tracer_settings)
    return si


def intersect_with_stats(scene, ray, active=True, settings=None, **tracer_settings):
    """``ray_intersect`` plus the sphere-tracing steps spent per ray (summed over shapes)."""
    settings = TracerSettings.make(settings, **tracer_settings)
    active = mi.Bool(active)
    si = scene.ray_intersect(ray, active)   # native shapes; the carriers are never hit
    t_best = dr.select(si.is_valid(), si.t, dr.inf)
    t_best = dr.minimum(t_best, ray.maxt)
    shapes = sdf_shapes(scene)
    winner = mi.UInt32(len(shapes))         # index of the nearest SDF shape, or none
    steps = mi.UInt32(0)
    for k, shape in enumerate(shapes):
        # Clip each shape's march to the nearest hit so far: occluded shapes cost less.
        res = shape.trace(ray, settings, t_best, active)
        closer = res.hit & (res.t < t_best)
        t_best = dr.select(closer, res.t, t_best)
        winner = dr.select(closer, k, winner)
        steps += res.steps
    if not shapes:
        return si, steps

    sdf_hit = winner < len(shapes)
    n = mi.Vector3f(0.0)
    ptr = mi.ShapePtr(None)
    for k, shape in enumerate(shapes):
        mine = winner == k
        # Only the lanes this shape won pay for its gradient (see tracer.only_where).
        n, = only_where(mine, lambda n: (shape.normal(ray, t_best, settings),), n)
        ptr = dr.select(mine, mi.ShapePtr(shape), ptr)

    frame = mi.Frame3f(n)
    si.t = dr.select(sdf_hit, t_best, si.t)
    si.p = dr.select(sdf_hit, dr.fma(ray.d, t_best, ray.o), si.p)
    si.n = dr.select(sdf_hit, n, si.n)
    for name in ("s", "t", "n"):
        setattr(si.sh_frame, name, dr.select(sdf_hit, getattr(frame, name), getattr(si.sh_frame, name)))
    si.dp_du = dr.select(sdf_hit, frame.s, si.dp_du)
    si.dp_dv = dr.select(sdf_hit, frame.t, si.dp_dv)
    si.uv = dr.select(sdf_hit, mi.Point2f(0.0), si.uv)
    si.shape = dr.select(sdf_hit, ptr, si.shape)
    si.prim_index = dr.select(sdf_hit, 0, si.prim_index)
    si.time = ray.time
    si.wavelengths = ray.wavelengths
    si.wi = dr.select(si.is_valid(), si.to_local(-ray.d), -ray.d)
    return si, steps
