"""The scene query: Mitsuba's scene methods over SDF and native shapes alike.

``ray_intersect_preliminary``, ``ray_intersect`` and ``ray_test`` mean what ``mi.Scene``'s
methods of the same names mean, with the scene's SDF shapes included; ``soft_shadow`` is the
penumbra counterpart of ``ray_test``. Every mitsdf integrator goes through these; none keeps
intersection code of its own.

SDF shapes are recognised by the ``ShapeRecord`` they carry (``shape.record``), so this module
needs nothing from the plugin layer. Native preliminary hits are turned into interactions only
on the lanes a native shape won: a carrier lane given to ``compute_surface_interaction`` would
come back as garbage.

Gradients: marches are detached; where AD is wanted (a shape parameter or the ray with
gradients enabled, outside ``dr.suspend_grad``) each SDF hit is re-attached by implicit
differentiation (``shape_trace.attach_hit``), else nothing of it reaches the kernels.
Intersections with SDF parameters or the ray attached trace each shape on its own, never
through the broad phase (its gathered arrays are detached); ``ray_test`` and ``soft_shadow``
are detached (their rays too) and keep it.
"""

import weakref

import drjit as dr
import mitsuba as mi

from mitsdf.platform import kernel_data
from mitsdf.shapes.shape_record import attached, has_gradients, is_sdf_shape
from mitsdf.shapes.shape_table import ShapeTable
from mitsdf.trace import dispatch, shape_trace
from mitsdf.trace.broad_phase import BroadPhase
from mitsdf.trace.tracer import TracerSettings, only_where


_every_sdf_shape = weakref.WeakSet()   # every SDF shape made in this process
_warned = set()                        # id() of the scenes warned about instanced SDF shapes


def track(shape):
    """Called by each SDF shape when it is made (see ``_warn_if_instanced``)."""
    _every_sdf_shape.add(shape)


def sdf_shapes(scene):
    """The scene's mitsdf shapes, in a stable order (``scene.shapes()`` is not file order)."""
    shapes = [s for s in scene.shapes() if is_sdf_shape(s)]
    _warn_if_instanced(scene, shapes)
    return sorted(shapes, key=lambda s: s.id())


def _warn_if_instanced(scene, shapes):
    """SDF shapes inside a shapegroup render nothing: Mitsuba 3.9.1 gives Python no access to
    a group's shapes, so they cannot be refused at load (``mitsdf render`` refuses such files).
    A scene with instances, while SDF shapes exist outside every scene's top level, is warned
    about once."""
    if id(scene) in _warned or not any(s.class_name() == "Instance" for s in scene.shapes()):
        return
    if len(_every_sdf_shape) > len(shapes):
        _warned.add(id(scene))
        mi.Log(mi.LogLevel.Warn, "mitsdf: this scene holds instances, and SDF shapes exist that "
               "are in no scene: SDF shapes inside a shapegroup are not supported and render "
               "nothing (place each instance as its own SDF shape with a to_world)")


def _has_native(scene, shapes):
    return len(scene.shapes()) > len(shapes)


# From this many box-bounded SDF shapes on, a scene is traced through the broad phase (one
# compiled path per family of shapes, Mitsuba's BVH over their boxes); below it each shape
# has its own march, which costs a few shapes nothing extra (docs/bench: "Many shapes").
BROAD_PHASE_MIN = 8
_broad_phases = []     # (weak refs to shapes, BroadPhase) of the scenes traced last, newest first
_CACHED = 4


def broad_phase(shapes):
    """The scene's ``BroadPhase``, or None where its shapes are few. An edit of a shape is
    followed in place (the same arrays and proxy scene: nothing compiles again). The cache
    holds weak references: it keeps no deleted scene's shapes alive."""
    if dr.flag(dr.JitFlag.FreezingScope):
        # A frozen render (dr.freeze) reads only what its inputs reach, and this cache is not
        # one: it traces each shape instead (a kernel that grows with N, replayed). Nor is
        # the cache pruned: objects freed while a frozen function records abort Dr.Jit.
        return None
    # A deleted scene's broad phase goes at once: its proxy scene's shapes (each with a BSDF
    # that Mitsuba's calls of BSDFs dispatch over) would slow every render in the process.
    _broad_phases[:] = [(refs, bp) for refs, bp in _broad_phases
                        if all(r() is not None for r in refs)]
    if sum(s.record.bound[0] == "box" for s in shapes) < BROAD_PHASE_MIN:
        return None
    for i, (refs, bp) in enumerate(_broad_phases):
        if len(refs) == len(shapes) and all(r() is s for r, s in zip(refs, shapes)):
            _broad_phases.pop(i)
            if bp.refresh():
                _broad_phases.insert(0, (refs, bp))
                return bp
            break
    bp = BroadPhase(ShapeTable(shapes))
    _broad_phases.insert(0, ([weakref.ref(s) for s in shapes], bp))
    del _broad_phases[_CACHED:]
    return bp


def shape_changed(shape):
    """Called by an SDF shape after an edit: the broad phases holding it follow the edit now,
    outside any render's trace, so that the next render's kernel is the one it was."""
    for refs, bp in list(_broad_phases):
        if any(r() is shape for r in refs) and not bp.refresh():
            _broad_phases.remove((refs, bp))


def _any_attached(shapes):
    """Whether a parameter of one of ``shapes`` has gradients enabled."""
    return any(has_gradients(s.record) for s in shapes)


def _attachments(shapes, ray, ray_flags):
    """Per shape, the record its hits are attached with (``shape_record.attached``, or the
    record itself where only the ray carries gradients; None: nothing to attach), or None
    where no AD is wanted at all."""
    ray_ad = dr.grad_enabled(ray.o, ray.d)
    detach_shape = (int(ray_flags) & int(mi.RayFlags.DetachShape)) != 0
    out = []
    for s in shapes:
        a = None if detach_shape else attached(s.record)
        out.append(a if a is not None else (s.record if ray_ad else None))
    return out if any(a is not None for a in out) else None


def _attach(shapes, records, ray, t, winner, geometry, ray_flags):
    """The attached t, p and geometry of the SDF hits (``shape_trace.attach_hit`` on the lanes
    each shape won), their primal values those of the detached hit."""
    follow = (int(ray_flags) & int(mi.RayFlags.FollowShape)) != 0
    t_out, p_out = mi.Float(t), dr.fma(ray.d, t, ray.o)
    geometry = list(geometry)
    for k, (shape, arecord) in enumerate(zip(shapes, records)):
        if arecord is None:
            continue
        mine = winner == k
        tk, pk, gk = shape_trace.attach_hit(shape.record, arecord, ray, dr.select(mine, t, 0.0),
                                            geometry, follow)
        t_out = dr.select(mine, tk, t_out)
        p_out = dr.select(mine, pk, p_out)
        geometry = [dr.select(mine, a, b) for a, b in zip(gk, geometry)]
    return t_out, p_out, tuple(geometry)


def _nearest(scene, ray, active, settings, per_shape=None, shapes=None):
    """Native preliminary hit, nearest t over all shapes, index of the nearest SDF shape
    (``len(shapes)``: none), the sphere-tracing steps spent per ray, the scene's SDF shapes
    and its broad phase (None: few shapes, or ``per_shape``, or else a parameter with
    gradients enabled: see the module docstring). ``shapes``: ``sdf_shapes(scene)`` where the
    caller has them already."""
    shapes = sdf_shapes(scene) if shapes is None else shapes
    if per_shape is None:
        per_shape = _any_attached(shapes)
    if _has_native(scene, shapes):
        pi = scene.ray_intersect_preliminary(ray, active=active)
    else:   # no native shape to ask: no native intersection call
        pi = dr.zeros(mi.PreliminaryIntersection3f)
        pi.t = dr.inf
    t_best = dr.minimum(dr.select(pi.is_valid(), pi.t, dr.inf), ray.maxt)
    bp = None if per_shape else broad_phase(shapes)
    winner = _count(shapes, bp)     # "no SDF shape"
    steps = mi.UInt32(0)
    if bp is not None:
        t_best, winner, steps = bp.nearest(ray, settings, t_best, winner, steps, active)
        return pi, t_best, winner, steps, shapes, bp
    for k, shape in enumerate(shapes):
        # Each shape's march is clipped to the nearest hit so far: occluded shapes cost less.
        res = shape_trace.trace(shape.record, ray, settings, t_best, active)
        closer = res.hit & (res.t < t_best)
        t_best = dr.select(closer, res.t, t_best)
        winner = dr.select(closer, k, winner)
        steps += res.steps
    return pi, t_best, winner, steps, shapes, bp


def _count(shapes, bp):
    """The shape count (the winner index "none"), opaque where shapes are many: there the
    count must not enter the kernel."""
    return mi.UInt32(len(shapes)) if bp is None else dr.opaque(mi.UInt32, len(shapes))


def _pointers(shapes, index, active):
    # Gathered from an array rather than written as literals: a pointer literal would make
    # every load of the same scene compile a kernel of its own.
    return kernel_data.gather(mi.ShapePtr, shapes, index, active)


def ray_intersect_preliminary(scene, ray, active=True, settings=None, **tracer_settings):
    """Like ``scene.ray_intersect_preliminary``: a ``mi.PreliminaryIntersection3f`` (t detached,
    ``shape`` the nearest shape). Pass it to ``compute_surface_interaction`` of this module."""
    ray, active = kernel_data.host_aligned(ray), kernel_data.host_aligned(active)
    settings = TracerSettings.make(settings, **tracer_settings)
    ray = shape_trace.detached(ray)
    # Nothing here is attached: the broad phase serves whatever has gradients enabled.
    pi, t, winner, _, shapes, bp = _nearest(scene, ray, mi.Bool(active), settings,
                                            per_shape=False)
    if shapes:
        sdf = winner < _count(shapes, bp)
        pi.t = dr.select(sdf, t, pi.t)
        pi.valid |= sdf
        pi.shape = dr.select(sdf, _pointers(shapes, winner, sdf), pi.shape)
        pi.prim_index = dr.select(sdf, 0, pi.prim_index)
        pi.instance = dr.select(sdf, mi.ShapePtr(None), pi.instance)
    return pi


def ray_intersect(scene, ray, ray_flags=mi.RayFlags.All, active=True, settings=None,
                  **tracer_settings):
    """Like ``scene.ray_intersect``: a ``mi.SurfaceInteraction3f`` for the nearest hit.

    SDF hits fill ``t``, ``p``, ``n`` (= ``sh_frame.n``, unit, out of the solid), ``sh_frame``
    (s along dp_du), ``uv``, ``dp_du``, ``dp_dv`` (the primitive's parameterisation, see
    ``mitsdf.shapes.parameterisations``), ``wi``, ``shape``, ``time`` and ``wavelengths``.
    ``tracer_settings`` are the fields of ``TracerSettings`` (``max_steps``, ``epsilon``,
    ``relaxation``, ...).
    """
    si, _ = intersect_with_stats(scene, ray, active, settings, ray_flags, **tracer_settings)
    return si


def intersect_with_stats(scene, ray, active=True, settings=None, ray_flags=mi.RayFlags.All,
                         **tracer_settings):
    """``ray_intersect`` plus the sphere-tracing steps spent per ray (summed over shapes)."""
    ray, active = kernel_data.host_aligned(ray), kernel_data.host_aligned(active)
    settings = TracerSettings.make(settings, **tracer_settings)
    active = mi.Bool(active)
    shapes = sdf_shapes(scene)
    records = _attachments(shapes, ray, ray_flags)
    ray_in, ray = ray, shape_trace.detached(ray)
    pi, t, winner, steps, shapes, bp = _nearest(scene, ray, active, settings,
                                                per_shape=records is not None, shapes=shapes)
    sdf = winner < _count(shapes, bp)
    if _has_native(scene, shapes):
        native = active & ~sdf & pi.is_valid()
        # Over the scene's own native shapes (Mitsuba's call traces every shape alive).
        si = dispatch.SceneCalls(scene).surface_interaction(pi, ray_in, ray_flags, native)
    else:
        si = dr.zeros(mi.SurfaceInteraction3f)
        si.t = dr.inf
    if not shapes:
        return si, steps
    geometry = _no_geometry()
    # Only the lanes a shape (or family) won pay for its gradient and uv (tracer.only_where).
    if bp is not None:
        geometry = bp.geometry(winner, sdf, lambda mine, rec, g: only_where(
            mine, lambda *g: _geometry(rec, ray, t, settings), *g), geometry)
    for k, shape in enumerate(shapes if bp is None else ()):
        geometry = only_where(winner == k, lambda *g: _geometry(shape.record, ray, t, settings),
                              *geometry)
    p = None
    if records is not None:
        t, p, geometry = _attach(shapes, records, ray_in, t, winner, geometry, ray_flags)
    _fill(si, ray_in, t, geometry, _pointers(shapes, winner, sdf), sdf, p)
    si.wi = dr.select(si.is_valid(), si.to_local(-ray_in.d), -ray_in.d)
    return si, steps


def sdf_interaction(shape, ray, t, active, settings=None, ray_flags=mi.RayFlags.All):
    """The interaction of one SDF shape hit at ``t`` (where ``active``), attached as
    ``ray_intersect``'s."""
    settings = TracerSettings.make(settings)
    active = mi.Bool(active)
    records = _attachments([shape], ray, ray_flags)
    ray_in, ray = ray, shape_trace.detached(ray)
    t = dr.detach(t)
    geometry = only_where(active, lambda *g: _geometry(shape.record, ray, t, settings),
                          *_no_geometry())
    p = None
    if records is not None:
        winner = dr.select(active, mi.UInt32(0), mi.UInt32(1))
        t, p, geometry = _attach([shape], records, ray_in, t, winner, geometry, ray_flags)
    si = dr.zeros(mi.SurfaceInteraction3f)
    si.t = dr.inf
    _fill(si, ray_in, t, geometry, mi.ShapePtr(shape), active, p)
    si.wi = dr.select(active, si.to_local(-ray_in.d), -ray_in.d)
    return si


def _no_geometry():
    return mi.Vector3f(0.0), mi.Point2f(0.0), mi.Vector3f(0.0), mi.Vector3f(0.0)


def _geometry(record, ray, t, settings):
    """Normal, uv, dp_du and dp_dv (world) of a hit of ``record`` at ``t``; a shape without a
    parameterisation gets uv = 0 and the axes of ``mi.Frame3f(n)`` as dp_du, dp_dv."""
    n = shape_trace.normal(record, ray, t, settings)
    if record.uv is None:
        frame = mi.Frame3f(n)
        return n, mi.Point2f(0.0), frame.s, frame.t
    uv, dp_du, dp_dv = shape_trace.surface_uv(record, dr.fma(ray.d, t, ray.o))
    return n, uv, dp_du, dp_dv


def _fill(si, ray, t, geometry, ptr, sdf, p=None):
    """Write an SDF hit's fields into ``si`` on the lanes ``sdf``. ``geometry``: the normal,
    uv, dp_du and dp_dv of ``_geometry``; ``p``: the point (default o + t d).

    The shading frame is built as Mitsuba's shapes build theirs: n, and s the part of dp_du
    orthogonal to n, normalised (so anisotropic BSDFs orient as on native shapes); where
    dp_du has no such part (a sphere's pole) s is that of ``mi.Frame3f(n)``."""
    n, uv, dp_du, dp_dv = geometry
    frame = mi.Frame3f(n)
    s = dr.fma(-n, dr.dot(n, dp_du), dp_du)
    s2 = dr.squared_norm(s)
    oriented = (s2 > 1e-12 * dr.squared_norm(dp_du)) & (s2 > 0.0)
    frame.s = dr.select(oriented, s * dr.rsqrt(dr.select(oriented, s2, 1.0)), frame.s)
    frame.t = dr.select(oriented, dr.cross(n, frame.s), frame.t)
    si.t = dr.select(sdf, t, si.t)
    si.p = dr.select(sdf, dr.fma(ray.d, t, ray.o) if p is None else p, si.p)
    si.n = dr.select(sdf, n, si.n)
    for name in ("s", "t", "n"):
        setattr(si.sh_frame, name, dr.select(sdf, getattr(frame, name), getattr(si.sh_frame, name)))
    si.dp_du = dr.select(sdf, dp_du, si.dp_du)
    si.dp_dv = dr.select(sdf, dp_dv, si.dp_dv)
    si.uv = dr.select(sdf, uv, si.uv)
    si.shape = dr.select(sdf, ptr, si.shape)
    si.prim_index = dr.select(sdf, 0, si.prim_index)
    si.time = ray.time
    si.wavelengths = ray.wavelengths


def _shadow_query(scene, ray, active, settings, tracer_settings):
    """What ``ray_test`` and ``soft_shadow`` start from: the ray (aligned, detached), the
    lanes, the settings, the SDF shapes, and whether a native shape blocks the ray."""
    ray, active = kernel_data.host_aligned(ray), kernel_data.host_aligned(active)
    settings = TracerSettings.make(settings, **tracer_settings)
    active = mi.Bool(active)
    ray = shape_trace.detached(ray)
    shapes = sdf_shapes(scene)
    blocked = scene.ray_test(ray, active) if _has_native(scene, shapes) else mi.Bool(False)
    return ray, active, settings, shapes, blocked


def defers_shadow_marches(scene, settings=None, soft=False):
    """Whether ``ray_test`` (``soft``: ``soft_shadow``) on this scene evaluates its walk in a
    kernel of its own and then marches the shapes it met (``broad_phase.BroadPhase.deferred``):
    a caller holding state for after the test evaluates that state first, or the test's
    kernels recompute it."""
    bp = broad_phase(sdf_shapes(scene))
    return bp is not None and bool(bp.deferred(TracerSettings.make(settings), soft))


def ray_test(scene, ray, active=True, settings=None, **tracer_settings):
    """Like ``scene.ray_test``: whether anything blocks ``ray`` within (0, ray.maxt)."""
    ray, active, settings, shapes, blocked = _shadow_query(scene, ray, active, settings,
                                                           tracer_settings)
    bp = broad_phase(shapes)
    if bp is not None:
        return bp.blocked(ray, settings, blocked, active)
    for shape in shapes:
        # Only the packets holding a lane to test pay for it (``tracer.only_where``): a native
        # shape's ray test skips the others in Embree too.
        on = active & ~blocked
        blocked, = only_where(on, lambda b, shape=shape, on=on: (
            shape_trace.trace(shape.record, ray, settings, ray.maxt, on).hit,), blocked)
    return blocked


def soft_shadow(scene, ray, k, max_steps, active=True, settings=None, **tracer_settings):
    """Penumbra factor in [0, 1] along a shadow ray: 0 where a native shape blocks it (native
    shapes cast hard shadows), else the darkest of the SDF shapes' soft shadows."""
    ray, active, settings, shapes, blocked = _shadow_query(scene, ray, active, settings,
                                                           tracer_settings)
    factor = dr.select(blocked, 0.0, 1.0)
    bp = broad_phase(shapes)
    if bp is not None:
        return bp.soft_shadow(ray, k, max_steps, settings, factor, active)
    for shape in shapes:
        # Only the packets holding a lit lane pay for the penumbra (``tracer.only_where``):
        # a select computed it on the background's lanes too (x1.07 the analytic sphere's
        # frame, whose ray test Embree skips there, against x1.00; 512^2, interleaved).
        on = active & (factor > 0)
        factor, = only_where(on, lambda f, shape=shape, on=on: (dr.minimum(
            f, shape_trace.soft_shadow(shape.record, ray, ray.maxt, k, max_steps, settings,
                                       on)[0]),), factor)
    return factor
