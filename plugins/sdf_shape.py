"""SDFShape: the base of every mitsdf shape plugin (not a plugin itself).

Mitsuba 3.9.1 cannot subclass ``mi.Shape`` from Python, so an SDF shape is a ``mi.Mesh``
*carrier*: eight vertices at its world bounding-box corners and one degenerate face, which give
a correct ``scene.bbox()`` and are never hit. The class reads and validates its properties,
exposes them to ``mi.traverse``, builds the carrier and, on every edit, a new
``mitsdf.shape_record.ShapeRecord`` (what its kernels read). Its ``ray_intersect_preliminary``
and ``compute_surface_interaction`` have the meaning of a real ``mi.Shape``'s; they call the
kernel layer (``mitsdf.shape_trace``), as ``mitsdf.ray_intersect`` does for a whole scene.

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
=================== ========= ======================================================

The distortion and remap act on q = (inverse of to_world)(p) - center.

``mi.traverse`` exposes every geometric parameter (the primitive's, ``center``, ``to_world``,
``distort_alpha``, ``distort_beta``, the remap's) as differentiable (and discontinuous, as
Mitsuba flags its shapes' ``to_world``); ``distort_axes`` is not traversed and the plane's
``uv_scale`` is not differentiable. With gradients enabled on one of them (after
``params.update()``), hits carry exact interior derivatives (``mitsdf.shape_trace.attach_hit``):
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
import numpy as np

from mitsdf.domain import Distortion
from mitsdf.props import (ParameterError, check_finite, check_value, fail, read_float,
                          read_string, read_transform, read_vector, reject_unknown)
from mitsdf.query import sdf_interaction, shape_changed, track
from mitsdf.shape_record import make_record
from mitsdf.tracer import TracerSettings
from mitsdf import shape_trace

COMMON = ("center", "to_world", "bsdf", "distort_alpha", "distort_beta", "distort_axes",
          "remap_gamma", "remap_delta", "remap_epsilon")
REMAP = ("remap_gamma", "remap_delta", "remap_epsilon")


class Param:
    """A primitive parameter: ``kind`` is "float" or "vector"; ``differentiable``: whether
    ``mi.traverse`` exposes it as differentiable (geometric parameters are)."""

    def __init__(self, name, kind, default, positive=False, differentiable=True):
        self.name, self.kind, self.default, self.positive = name, kind, default, positive
        self.differentiable = differentiable
        self.type = mi.Float if kind == "float" else mi.Vector3f

    def read(self, props, plugin):
        reader = read_float if self.kind == "float" else read_vector
        return reader(props, plugin, self.name, self.default, self.positive)


def _scalars(value):
    """A Python float or list of floats from a traversable value (one lane)."""
    if isinstance(value, mi.Float):
        return float(value[0])
    if isinstance(value, mi.Transform4f):
        return [[float(value.matrix[i][j][0]) for j in range(4)] for i in range(4)]
    return [float(value.x[0]), float(value.y[0]), float(value.z[0])]


class SDFShape(mi.Mesh):
    """Base class of the SDF shape plugins: a primitive subclass sets ``PARAMS`` and provides
    ``distance``, ``local_bounds`` and optionally ``uv``, ``exact_intersection`` and
    ``validate``."""

    PARAMS = ()   # the primitive's parameters (tuple of Param)

    # ---- what a primitive provides ---------------------------------------------------------
    @staticmethod
    def distance(q, params):
        """Signed distance (exact or bound, 1-Lipschitz) in the primitive's frame."""
        raise NotImplementedError

    def local_bounds(self, values):
        """("box", lo, hi) or ("slab", unit normal, offset): where the surface lies, in the
        primitive's frame, as Python floats."""
        raise NotImplementedError

    # Optional exact(o, d, params) -> (t_in, t_out) of the undistorted primitive (see
    # mitsdf.intersections), used where the tracer setting closed_form is on.
    exact_intersection = None

    def lipschitz_bound(self, distortion, values):
        """The Lipschitz bound of the distance after the distortion (the step divides by it);
        a primitive may know a tighter one than the map's own."""
        return distortion.lipschitz()

    # Optional uv(q, params) -> (uv, dp_du, dp_dv): the undistorted primitive's surface
    # parameterisation at q, derivatives in the primitive's frame (mitsdf.parameterisations).
    # Without one, hits get uv = 0.
    uv = None

    def validate(self, values):
        """Checks between parameters (each is already finite, and > 0 where declared)."""

    # ---- construction ---------------------------------------------------------------------
    def __init__(self, props):
        plugin = props.plugin_name()
        self.plugin = plugin
        # Mesh properties the carrier would take and an SDF cannot honour.
        for name, why in (("flip_normals", "the normal always points out of the solid"),
                          ("face_normals", "normals are the distance's gradient"),
                          ("silhouette_sampling_weight", "SDF shapes have no silhouette "
                           "sampling (sdf_path's warp differentiates silhouettes)")):
            if name in props:
                fail(plugin, name, f"is not supported by SDF shapes ({why})")
        values = {p.name: p.read(props, plugin) for p in self.PARAMS}
        self.validate(values)
        values["center"] = read_vector(props, plugin, "center", [0, 0, 0])
        alpha = read_float(props, plugin, "distort_alpha", 0.0)
        beta = read_float(props, plugin, "distort_beta", 0.0)
        self.axes = read_string(props, plugin, "distort_axes", "xyz")
        given = [k for k in REMAP if k in props]
        if given and len(given) != 3:
            missing = [k for k in REMAP if k not in given]
            fail(plugin, missing[0], f"is missing: the remap needs all of {', '.join(REMAP)}")
        remap = tuple(read_float(props, plugin, k, 0.0) for k in REMAP) if given else None
        self._check_domain(alpha, beta, self.axes, remap)
        values.update(distort_alpha=alpha, distort_beta=beta)
        if remap is not None:
            values.update(zip(REMAP, remap))

        # The traversable parameters, edited in place by mi.traverse; the kernels read the
        # record made from them by _update.
        self.params = {p.name: p.type(values[p.name]) for p in self.PARAMS}
        self.params["center"] = mi.Point3f(values["center"])
        self.params["to_world"] = read_transform(props, plugin)
        for k in ("distort_alpha", "distort_beta") + (REMAP if remap is not None else ()):
            self.params[k] = mi.Float(values[k])

        super().__init__(plugin, 8, 1, props)
        self._refuse_unsupported()
        # The XML loader merges meshes that share a BSDF into one plain mesh, which would
        # drop the carrier; a mesh attribute exempts it from merging.
        self.add_attribute("face_mitsdf_carrier", 1, [1.0])
        reject_unknown(props, plugin, [p.name for p in self.PARAMS] + list(COMMON))
        self._carrier_view = False
        self._applied = None
        self._update()
        track(self)

    def _refuse_unsupported(self):
        if self.sensor() is not None:
            fail(self.plugin, "sensor", "(a nested sensor) is not supported: an SDF shape "
                 "cannot be sampled as a sensor surface")
        if self.emitter() is not None:
            fail(self.plugin, "emitter", "(a nested area emitter) is not supported: an SDF "
                 "shape cannot be sampled as a light; use a native shape for the light")
        if self.interior_medium() is not None or self.exterior_medium() is not None:
            fail(self.plugin, "interior/exterior medium", "is not supported: no mitsdf "
                 "integrator renders participating media")

    def _check_domain(self, alpha, beta, axes, remap):
        plugin = self.plugin
        check_finite(plugin, "distort_alpha", [alpha])
        check_finite(plugin, "distort_beta", [beta])
        for k, v in zip(REMAP, remap or ()):
            check_finite(plugin, k, [v])
        if not axes or any(a not in "xyz" for a in axes) or len(set(axes)) != len(axes):
            fail(plugin, "distort_axes", f"must be a non-empty subset of \"xyz\" (got {axes!r})")
        if remap is not None:
            gamma, delta, epsilon = remap
            if not gamma > 0:
                fail(plugin, "remap_gamma", f"must be > 0 (got {gamma})")
            if epsilon == delta:
                fail(plugin, "remap_epsilon", f"must differ from remap_delta (both {delta})")

    # ---- derived state, recomputed on every edit ------------------------------------------
    def _values(self):
        """The traversable parameters as Python floats, checked one by one."""
        values = {}
        for p in self.PARAMS:
            values[p.name] = check_value(self.plugin, p.name, _scalars(self.params[p.name]),
                                         p.positive)
        for name, value in self.params.items():
            if name not in values:
                values[name] = _scalars(value)
        return values

    def _update(self):
        values = self._values()
        self.validate(values)
        check_finite(self.plugin, "center", values["center"])
        matrix = values["to_world"]
        check_finite(self.plugin, "to_world", [v for row in matrix for v in row])
        if not abs(_det3([row[:3] for row in matrix])) > 1e-30:
            fail(self.plugin, "to_world", "must be invertible")
        remap = tuple(values[k] for k in REMAP) if "remap_gamma" in values else None
        self._check_domain(values["distort_alpha"], values["distort_beta"], self.axes, remap)
        # A distortion at beta = 0 whose alpha or beta has gradients stays in the kernels: its
        # derivative in beta is not 0 there.
        distortion = Distortion(values["distort_alpha"], values["distort_beta"], self.axes, remap,
                                distorted=dr.grad_enabled(self.params["distort_alpha"],
                                                          self.params["distort_beta"]))
        spec = [(p.name, p.type, values[p.name]) for p in self.PARAMS]
        self.record, corners = make_record(
            self.plugin, type(self).distance, type(self).exact_intersection, spec,
            self.local_bounds(values), values["center"], matrix, distortion, type(self).uv,
            sources=self.params, lipschitz=self.lipschitz_bound(distortion, values))
        self._set_carrier([v for p in corners for v in p])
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
        fixed = {p.name for p in self.PARAMS if not p.differentiable}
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
            # A refused edit leaves every parameter as it was before it.
            for name, value in self._applied.items():
                current = self.params[name]
                mi.set_property(current, type(current)(np.array(value, dtype=np.float32)
                                                       if isinstance(value, list) else value))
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
        values = self._applied
        vals = ", ".join(f"{p.name}={values[p.name]}" for p in self.PARAMS)
        d = self.record.distortion
        extra = f", distort(alpha={d.alpha}, beta={d.beta}, axes={d.axes!r})" if d.distorted else ""
        if d.remap is not None:
            extra += f", remap(gamma, delta, epsilon={d.remap})"
        return f"{type(self).__name__}[{vals}, center={values['center']}{extra}]"


def _det3(a):
    return (a[0][0] * (a[1][1] * a[2][2] - a[1][2] * a[2][1])
            - a[0][1] * (a[1][0] * a[2][2] - a[1][2] * a[2][0])
            + a[0][2] * (a[1][0] * a[2][1] - a[1][1] * a[2][0]))
