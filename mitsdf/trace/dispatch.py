"""The BSDF, emitter and surface interaction of a hit, looked up among the scene's own only.

``si.bsdf()``, ``si.emitter(scene)``, ``pi.compute_surface_interaction`` and the methods of the
``mi.BSDFPtr`` that ``si.bsdf()`` returns are Dr.Jit symbolic calls: each render traces the
called method of every BSDF, and of every shape, alive in the process, other scenes' included. Measured at 8x8 beside a
loaded 256-sphere scene: a one-sphere ``sdf_phong`` frame went from 1.4 to 5.5 ms, an
``sdf_path`` frame from 3.3 to 25 ms. ``SceneCalls(scene)`` answers from tables of the scene's
shapes instead, indexed per lane by the registry id of the lane's shape:

- ``bsdf(si)``: a ``SceneBSDF`` up to ``SWITCH_MAX`` BSDFs, else ``si.bsdf()``. Up to
  ``INLINE_MAX`` its methods call each BSDF on the lanes of its shapes and select (one BSDF:
  plain calls, no table): the cheapest to trace, but each lane evaluates them all, which made
  ``sdf_path`` frames of 5 or 6 BSDFs 5-8% slower. Above, a ``dr.switch`` over them: one
  BSDF per lane, as Mitsuba's calls, but it traces each about 5x slower than they do (8.3
  against 1.7 ms for 257 BSDFs), so a scene of very many BSDFs is left to Mitsuba's calls and
  still pays for the other scenes' BSDFs.
- ``emitter(si)`` and ``direction_sample(si, ref)``: ``si.emitter(scene)`` and
  ``mi.DirectionSample3f(scene, si, ref)``, the emitter gathered from a table.
- ``surface_interaction(pi, ray, ...)``: ``pi.compute_surface_interaction`` for hits of the
  scene's native shapes, dispatched as ``bsdf`` (a 1-sphere frame on a native floor took 1.2
  ms alone and 33.5 ms beside the 256-sphere scene, 8x8; now 1.9). Shapes of one class
  share one compiled body, as in Mitsuba's call (``_anonymous``): ``sdf_path`` on the Cornell
  box, each scene alone in a process, went from x1.15 ``path`` to x0.98-1.03 (x0.96-1.01
  with Mitsuba's call), the same image bit for bit.

Scenes with instances (or no shapes) get Mitsuba's own calls: a shapegroup's shapes, which its
hits name, are out of Python's reach in Mitsuba 3.9.1. The tables are data, not literals (the
environment emitter's pointer is a literal, as in Mitsuba's own code): a reloaded scene of the
same kinds compiles nothing. Lanes with no shape, or a shape of no table, get zeros (null), as
misses get from Mitsuba's calls. Calls of the emitters themselves (``ds.emitter.eval``,
``scene.sample_emitter_direction``, ...) are Mitsuba's, over every emitter alive.
"""

import drjit as dr
import mitsuba as mi

from mitsdf.platform import kernel_data
from mitsdf.shapes.shape_record import is_sdf_shape

# Up to INLINE_MAX BSDFs inlined, up to SWITCH_MAX a dr.switch, more Mitsuba's calls.
INLINE_MAX = 3
SWITCH_MAX = 16

# The BSDF methods mitsdf's integrators call, with the number of arguments before ``active``.
_ARGUMENTS = {"eval": 3, "pdf": 3, "eval_pdf": 3, "sample": 4, "eval_diffuse_reflectance": 1,
              "eval_null_transmission": 1}


class SceneCalls:
    """Lookups of ``scene``'s BSDFs, emitters and native surface interactions (see the module
    docstring). Made per render or per query: it reads registry ids back (one read-back of an
    array made on the host, which symbolic loops accept)."""

    def __init__(self, scene):
        shapes = scene.shapes()
        self._scene = scene
        self._environment = scene.environment()
        # No shapes: nothing to tabulate, every lane a miss (Mitsuba's calls of no instance).
        self._mitsuba_calls = not shapes or any(s.class_name() == "Instance" for s in shapes)
        if self._mitsuba_calls:
            return
        ids = kernel_data.registry_ids(mi.ShapePtr, shapes)
        owned = [s.bsdf() for s in shapes]
        keys = kernel_data.registry_ids(mi.BSDFPtr, owned)
        slot_of, self._bsdfs = {}, []
        for b, key in zip(owned, keys):
            if key not in slot_of:
                slot_of[key] = len(self._bsdfs)
                self._bsdfs.append(b)
        slots, emitter_slots, emitters = [0] * (max(ids) + 1), [0] * (max(ids) + 1), []
        native_slots, self._natives = [0] * (max(ids) + 1), []
        for s, sid, key in zip(shapes, ids, keys):
            slots[sid] = slot_of[key] + 1   # 0: not the scene's
            if s.emitter() is not None:
                emitters.append(s.emitter())
                emitter_slots[sid] = len(emitters)   # 0: none
            if not is_sdf_shape(s):
                self._natives.append(s)
                native_slots[sid] = len(self._natives)   # 0: an SDF shape
        self._slots = slots if 1 < len(self._bsdfs) <= SWITCH_MAX else None
        self._emitter_slots, self._emitters = emitter_slots, emitters
        self._native_slots = native_slots

    def bsdf(self, si):
        """``si.bsdf()``."""
        if self._mitsuba_calls or len(self._bsdfs) > SWITCH_MAX:
            return si.bsdf()
        return SceneBSDF(self._bsdfs, self._slots, si.shape)

    def emitter(self, si, active=True):
        """``si.emitter(scene, active)``: the hit shape's emitter, else the environment."""
        if self._mitsuba_calls:
            return si.emitter(self._scene, active)
        active = mi.Bool(active)
        em = dr.zeros(mi.EmitterPtr, dr.width(si))
        if self._emitters:
            slot = _lookup(self._emitter_slots, si.shape, active & si.is_valid())
            em = kernel_data.gather(mi.EmitterPtr, self._emitters, slot - 1, active & (slot > 0))
        if self._environment is not None:
            env = dr.select(active, mi.EmitterPtr(self._environment), dr.zeros(mi.EmitterPtr))
            em = dr.select(si.is_valid(), em, env)
        return em

    def surface_interaction(self, pi, ray, ray_flags=mi.RayFlags.All, active=True):
        """``pi.compute_surface_interaction(ray, ray_flags, active)`` for hits of the scene's
        native shapes: each shape's own ``compute_surface_interaction`` on its lanes, then
        what Mitsuba's ``finalize_surface_interaction`` does."""
        if self._mitsuba_calls or not self._natives or len(self._natives) > SWITCH_MAX:
            return pi.compute_surface_interaction(ray, ray_flags, active)
        active = mi.Bool(active) & pi.is_valid()
        slot = _lookup(self._native_slots, pi.shape, active)
        active &= slot > 0
        si = _dispatch([_anonymous(s.compute_surface_interaction) for s in self._natives],
                       slot - 1, (ray, pi, ray_flags), active)
        si.t = dr.select(active, si.t, dr.inf)
        si.shape = dr.select(active, pi.shape, dr.zeros(mi.ShapePtr))
        si.instance = dr.select(active, si.instance, dr.zeros(mi.ShapePtr))
        si.time, si.wavelengths = ray.time, ray.wavelengths
        if mi.has_flag(ray_flags, mi.RayFlags.ShadingFrame):
            n, dp_du = si.sh_frame.n, si.dp_du
            s = dr.normalize(dr.fma(n, -dr.dot(n, dp_du), dp_du))
            si.sh_frame.s = dr.select(dr.all(dp_du == 0.0), mi.coordinate_system(n)[0], s)
            si.sh_frame.t = dr.cross(n, si.sh_frame.s)
        si.wi = dr.select(active, si.to_local(-ray.d), -ray.d)
        si.duv_dx = si.duv_dy = dr.zeros(mi.Point2f)
        return si

    def direction_sample(self, si, ref):
        """``mi.DirectionSample3f(scene, si, ref)``."""
        rel = si.p - ref.p
        dist = dr.norm(rel)
        return mi.DirectionSample3f(p=si.p, n=si.sh_frame.n, uv=si.uv, time=si.time,
                                    pdf=mi.Float(0.0), delta=mi.Bool(False),
                                    d=dr.select(si.is_valid(), rel / dist, -si.wi), dist=dist,
                                    emitter=self.emitter(si))


class SceneBSDF:
    """A lane-wise BSDF over the scene's BSDFs, with ``mi.BSDFPtr``'s methods and meaning:
    ``slots[registry id of the lane's shape] - 1`` is the index of the lane's BSDF (``slots``
    None: one BSDF, no table)."""

    def __init__(self, bsdfs, slots, shape):
        self._bsdfs = bsdfs
        self._valid = shape != None   # noqa: E711 (a vectorised test)
        self._slot = None
        if slots is not None:
            entry = _lookup(slots, shape, self._valid)
            self._valid &= entry > 0
            self._slot = entry - 1

    def flags(self):
        if self._slot is None:
            return dr.select(self._valid, mi.UInt32(int(self._bsdfs[0].flags())), 0)
        return kernel_data.gather(mi.UInt32, [int(b.flags()) for b in self._bsdfs], self._slot,
                                  self._valid)

    def __getattr__(self, name):
        if name not in _ARGUMENTS:
            raise AttributeError(f"mitsdf.trace.dispatch.SceneBSDF has no method {name!r}")
        n = _ARGUMENTS[name]
        targets = [getattr(b, name) for b in self._bsdfs]

        def call(*args, active=True):
            if len(args) > n:
                args, active = args[:n], args[n]
            return _dispatch(targets, self._slot, args, self._valid & mi.Bool(active))
        return call


def _lookup(table, shape, active):
    """``table[registry id of shape]``; 0 beyond the table's end (a shape made after its scene,
    which mitsdf's integrators never pass) and where not ``active``."""
    sid = dr.reinterpret_array(mi.UInt32, shape)
    return kernel_data.gather(mi.UInt32, table, sid, active & (sid < len(table)))


def _dispatch(targets, index, args, on):
    """``targets[index](*args, mine)`` per lane where ``on`` (zeros elsewhere): inlined up to
    ``INLINE_MAX`` targets (``index`` None: one target), else a ``dr.switch``."""
    if len(targets) > INLINE_MAX:
        return dr.switch(index, targets, *args, on, label="mitsdf.trace.dispatch")
    out = None
    for i, target in enumerate(targets):
        mine = on if index is None else on & (index == i)
        value = target(*args, mine)
        out = value if out is None else dr.select(mine, value, out)
    return dr.select(on, out, _zeros_like(out))


def _anonymous(method):
    """``method`` (a shape's ``compute_surface_interaction``) with the shape pointer it returns
    left null, so that the shapes of one class trace the same code (the caller sets the
    pointer from the preliminary intersection's).

    Why: each shape returns its own pointer, a literal that differs from shape to shape, so
    that ``dr.switch`` compiled every shape's code apart (Dr.Jit merges only identical
    bodies) where Mitsuba's call compiles a class once. Measured on the Cornell box
    (``sdf_path``, 3 rectangles and a mesh): four bodies of 249 LLVM lines, against one of
    248 and one of 130 with Mitsuba's call."""
    def call(ray, pi, ray_flags, active):
        si = method(ray, pi, ray_flags, active)
        si.shape = dr.zeros(mi.ShapePtr, dr.width(si.t))
        return si
    return call


def _zeros_like(value):
    if isinstance(value, tuple):
        return tuple(_zeros_like(v) for v in value)
    return dr.zeros(type(value), dr.width(value))
