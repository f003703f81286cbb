"""SDFShape: the base of every mitsdf shape plugin (not a plugin itself).

Mitsuba 3.9.1 cannot subclass ``mi.Shape`` from Python, so an SDF shape is a ``mi.Mesh``
*carrier*: eight vertices at its world bounding-box corners and one degenerate face, which give
a correct ``scene.bbox()`` and are never hit. The class reads and validates its properties,
exposes them to ``mi.traverse``, builds the carrier and, on every edit, a new
``mitsdf.shapes.shape_record.ShapeRecord`` (what its kernels read); the reading, the checks
and the record's assembly are the library's shape model (``mitsdf.shapes.model``). Its
``ray_intersect_preliminary`` and ``compute_surface_interaction`` have the meaning of a real
``mi.Shape``'s; they call the kernel layer (``mitsdf.trace.shape_trace``), as
``mitsdf.ray_intersect`` does for a whole scene.

Parameters common to every SDF shape (the primitive's own are in its plugin's docstring):

=================== ========= ======================================================
``center``          point     centre of the primitive in its object frame (0 0 0)
``to_world``        transform object-to-world (identity); any invertible affine map
``bsdf``            nested    surface material (diffuse)
``distort_alpha``   float     frequency alpha of the seed's sin/cos distortion (0)
``distort_beta``    float     amplitude beta (0: distortion off)
``distort_axes``    string    the axes the distortion is added to, a non-empty subset of
                              "xyz" ("xyz")
``remap_gamma``     float     the seed's remap, applied after the distortion on the same
``remap_delta``     float     axes; off unless all three are given
``remap_epsilon``   float
``repeat``          vector    lattice spacing s per axis, each >= 0 (0 0 0: off; 0 on an
                              axis: not repeated there)
``repeat_count``    vector    copies n per axis, non-negative integers: the copies at s c,
                              abs(c_i) <= n_i (absent: infinite)
``elongate``        vector    h, each >= 0: q -> q - clamp(q, -h, h) (0 0 0)
``twist``           float     rad per unit of local y: (x, z) rotated by twist * y (0)
``bend``            float     rad per unit of local x: (x, y) rotated by bend * x (0)
``round``           float     r >= 0: the value d - r (0)
``onion``           float     t >= 0: the value abs(d) - t, a shell (0)
=================== ========= ======================================================

The modifiers act on q = (inverse of to_world)(p) - center in the order of the table
(repeat, elongate, twist, bend), then the distortion and remap, then the distance; round
and onion on its value (``mitsdf.shapes.modifiers``, which also derives twist's and bend's Lipschitz
factors). A modifier at its default adds nothing to the kernel. Repetition is exact also
where a copy is wider than its cell (neighbour cells are evaluated); an infinite repetition
is unbounded on its axes (a slab where an axis is not repeated, traced for every ray as the
plane is); a limited one is bounded by the lattice's box. Repeat, twist and bend need a
box-bounded shape (refused on a plane or an unbounded ``register_sdf`` shape). round and onion
pad the bounds by r + t, which holds where the distance outside the shape's box is at least
the distance to that box (every built-in primitive; a ``register_sdf`` bound that is not
must not be rounded).

.. code-block:: xml

    <shape type="sdf_box">
        <vector name="half_extents" value="0.3, 1, 0.3"/>
        <float name="twist" value="1.5"/>
        <float name="round" value="0.05"/>
        <vector name="repeat" value="2, 0, 2"/>
        <vector name="repeat_count" value="3, 0, 3"/>
    </shape>

``mi.traverse`` exposes every geometric parameter (the primitive's, ``center``, ``to_world``,
``distort_alpha``, ``distort_beta``, the remap's, the modifiers' but ``repeat_count``, which
is traversed where given, not differentiable) as differentiable (and discontinuous, as
Mitsuba flags its shapes' ``to_world``); ``distort_axes`` is not traversed and the plane's
``uv_scale`` is not differentiable. With gradients enabled on one of them (after
``params.update()``), hits carry exact interior derivatives (``mitsdf.trace.shape_trace.attach_hit``):
t, p, n, the frame and uv. Like Mitsuba's own shapes, ``mi.ad.Adam(params=mi.traverse(...))``
refuses a ``to_world`` (a transform is not an array): register the parameters to optimise one
by one. Refused at load, with a
message naming the plugin and the part: a nested ``area`` emitter (an SDF shape cannot be
sampled as a light), ``flip_normals``, and interior or exterior media (no mitsdf integrator
renders them). An SDF shape inside a ``shapegroup`` is not supported either: Mitsuba 3.9.1
gives Python no access to a group's shapes, so its instances would render nothing.
``mitsdf render`` refuses such a file; ``mitsdf.ray_intersect`` warns about such a scene.
"""

import drjit as dr
import mitsuba as mi

from mitsdf.platform.props import ParameterError, reject_unknown
from mitsdf.shapes import model
from mitsdf.shapes.model import COMMON, Core, Param, by_name, sdf_class  # noqa: F401
from mitsdf.trace import shape_trace
from mitsdf.trace.query import sdf_interaction, shape_changed, track
from mitsdf.trace.tracer import TracerSettings


class SDFShape(mi.Mesh):
    """Base class of the SDF shape plugins. A primitive is a class made by ``sdf_class`` (the
    built-in primitives' and ``mitsdf.register_sdf``'s alike), which sets the attributes below;
    a subclass may override ``local_bounds``, ``lipschitz_bound``, ``validate`` and ``core``
    (a composite's, a grid's), ``_values`` and ``_sources``."""

    PARAMS = ()        # the primitive's parameters (tuple of Param)
    # distance(q, **params): the signed distance (exact, or a bound whose Lipschitz factor is
    # LIPSCHITZ) at the point q of the primitive's frame; integers come as Python ints.
    FUNCTION = None
    BOUNDS = None      # bounds(values) -> (lo, hi) in the primitive's frame; None: unbounded
    LIPSCHITZ = 1.0    # the distance's Lipschitz bound: a float or a callable of the values
    # Optional exact(o, d, **params) -> (t_in, t_out) of the undistorted primitive (see
    # mitsdf.trace.intersections; NaN where the line misses), used where closed_form is on.
    EXACT = None
    # Optional penumbra(o, d, t0, t1, **params) -> min over [t0, t1] of the distance / t along
    # the line (mitsdf.trace.penumbras): the undistorted primitive's soft shadow in closed form.
    PENUMBRA = None
    # Optional gradient(q, **params) -> the distance's gradient at q in the primitive's frame,
    # in closed form (``mitsdf.shapes.primitives``): the undistorted primitive's normals
    # without tracing an AD graph. Without one, reverse-mode AD of the distance.
    GRADIENT = None
    # Optional uv(q, **params) -> (uv, dp_du, dp_dv): the undistorted primitive's surface
    # parameterisation at q, derivatives in the primitive's frame
    # (mitsdf.shapes.parameterisations). Without one, hits get uv = 0.
    UV = None

    # ---- what the record is made of (mitsdf.shapes.model) ----------------------------------
    def local_bounds(self, values):
        return model.local_bounds(type(self), self.plugin, values)

    def lipschitz_bound(self, distortion, values):
        return model.lipschitz_bound(type(self), self.plugin, distortion, values)

    def validate(self, values):
        """Checks between parameters (each is already finite, and > 0 where declared)."""

    @classmethod
    def kernels(cls, integers):
        return model.kernels(cls, integers)

    def core(self, values, distortion, modifiers):
        return model.primitive_core(self, values, distortion, modifiers)

    def _values(self):
        return model.current_values(self)

    def _sources(self):
        """The traversable values the record's kernel values are made from."""
        return self.params

    # ---- construction ---------------------------------------------------------------------
    def __init__(self, props):
        model.read(self, props)
        super().__init__(self.plugin, 8, 1, props)
        model.refuse_nested(self)
        # The XML loader merges meshes that share a BSDF into one plain mesh, which would
        # drop the carrier; a mesh attribute exempts it from merging.
        self.add_attribute("face_mitsdf_carrier", 1, [1.0])
        reject_unknown(props, self.plugin, [p.name for p in self.PARAMS] + list(COMMON))
        self._carrier_view = False
        self._applied = None
        self._update()
        track(self)

    def _update(self):
        values, corners = model.assemble(self)
        self._set_carrier(corners)
        self._applied = values

    def _set_carrier(self, positions):
        self._carrier_view = True
        try:
            params = mi.traverse(self)
            params["vertex_positions"] = mi.Float(positions)
            params["faces"] = mi.UInt32([0, 0, 0])
            params.update()
        finally:
            self._carrier_view = False

    # ---- mi.traverse -----------------------------------------------------------------------
    def traverse(self, cb):
        if self._carrier_view:
            return super().traverse(cb)
        fixed = model.fixed_parameters(self)
        for name, value in self.params.items():
            cb.put(name, value, mi.ParamFlags.NonDifferentiable if name in fixed
                   else mi.ParamFlags.Discontinuous)
        cb.put("bsdf", self.bsdf(), mi.ParamFlags.Differentiable)

    def parameters_changed(self, keys=[]):
        if self._carrier_view:
            return super().parameters_changed(keys)
        if keys and not any(k in self.params for k in keys):
            return      # only the nested BSDF changed: the geometry stays as it is
        try:
            self._update()
            shape_changed(self)
        except ParameterError:
            model.restore(self)    # a refused edit leaves every parameter as it was
            raise

    # ---- the interface of a Mitsuba shape --------------------------------------------------
    def ray_intersect_preliminary(self, ray, prim_index=0, active=True, settings=None):
        """The nearest hit as a ``mi.PreliminaryIntersection3f`` (t detached; no side
        effects), with Mitsuba's signature (one primitive: ``prim_index`` is 0).
        ``settings``: ``mitsdf.TracerSettings`` (default: the defaults)."""
        settings = TracerSettings.make(settings)
        res = shape_trace.trace(self.record, ray, settings, ray.maxt, active)
        pi = dr.zeros(mi.PreliminaryIntersection3f)
        pi.t = res.t
        pi.valid = res.hit
        pi.shape = dr.select(res.hit, mi.ShapePtr(self), mi.ShapePtr(None))
        return pi

    def compute_surface_interaction(self, ray, pi, ray_flags=mi.RayFlags.All, active=True,
                                    settings=None):
        """The ``mi.SurfaceInteraction3f`` of a preliminary hit of this shape (attached as
        ``mitsdf.ray_intersect``'s: ``ray_flags`` FollowShape and DetachShape as Mitsuba's)."""
        return sdf_interaction(self, ray, pi.t, pi.is_valid() & active, settings, ray_flags)

    def to_string(self):
        return model.describe(self)


model.set_base(SDFShape)
