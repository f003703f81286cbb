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
and onion on its value (``mitsdf.modifiers``, which also derives twist's and bend's Lipschitz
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

import math

import drjit as dr
import mitsuba as mi
import numpy as np

from mitsdf import modifiers as mods_
from mitsdf.domain import Distortion
from mitsdf.modifiers import Modifiers, compose
from mitsdf.props import (ParameterError, check_finite, check_value, fail, read_float,
                          read_int, read_string, read_transform, read_vector, reject_unknown)
from mitsdf.query import sdf_interaction, shape_changed, track
from mitsdf.shape_record import make_record
from mitsdf.tracer import TracerSettings
from mitsdf import shape_trace

MODIFIERS = mods_.NAMES
COMMON = ("center", "to_world", "bsdf", "distort_alpha", "distort_beta", "distort_axes",
          "remap_gamma", "remap_delta", "remap_epsilon") + MODIFIERS
REMAP = ("remap_gamma", "remap_delta", "remap_epsilon")


class Param:
    """A primitive parameter: ``kind`` is "float", "vector" or "integer"; ``differentiable``:
    whether ``mi.traverse`` exposes it as differentiable (geometric parameters are).

    An integer (a loop count: a fractal's iterations) is not a kernel value but part of the
    kernel: the distance is traced with it as a Python int (an unrolled loop, which reverse-mode
    normals can differentiate, where a symbolic loop could not), so each value compiles its own
    kernel and is its own broad-phase family. It is not traversable (change it by reloading)."""

    def __init__(self, name, kind, default, positive=False, differentiable=True):
        self.name, self.kind, self.default, self.positive = name, kind, default, positive
        self.differentiable = differentiable
        self.type = {"float": mi.Float, "vector": mi.Vector3f, "integer": int}[kind]

    def read(self, props, plugin):
        if self.kind == "integer":
            return read_int(props, plugin, self.name, self.default, 1 if self.positive else 0)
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
    """Base class of the SDF shape plugins. A primitive is a class made by ``sdf_class`` (the
    built-in primitives' and ``mitsdf.register_sdf``'s alike), which sets the attributes below;
    a subclass may override ``local_bounds``, ``lipschitz_bound`` and ``validate``."""

    PARAMS = ()        # the primitive's parameters (tuple of Param)
    # distance(q, **params): the signed distance (exact, or a bound whose Lipschitz factor is
    # LIPSCHITZ) at the point q of the primitive's frame; integers come as Python ints.
    FUNCTION = None
    BOUNDS = None      # bounds(values) -> (lo, hi) in the primitive's frame; None: unbounded
    LIPSCHITZ = 1.0    # the distance's Lipschitz bound: a float or a callable of the values
    # Optional exact(o, d, **params) -> (t_in, t_out) of the undistorted primitive (see
    # mitsdf.intersections; NaN where the line misses), used where closed_form is on.
    EXACT = None
    # Optional penumbra(o, d, t0, t1, **params) -> min over [t0, t1] of the distance / t along
    # the line (mitsdf.penumbras): the undistorted primitive's soft shadow in closed form.
    PENUMBRA = None
    # Optional uv(q, **params) -> (uv, dp_du, dp_dv): the undistorted primitive's surface
    # parameterisation at q, derivatives in the primitive's frame (mitsdf.parameterisations).
    # Without one, hits get uv = 0.
    UV = None

    # ---- what the record is made of --------------------------------------------------------
    def local_bounds(self, values):
        """("box", lo, hi), ("slab", unit normal, offset) or ("all",): where the surface lies,
        in the primitive's frame, as Python floats."""
        bounds = type(self).BOUNDS
        if bounds is None:
            return ("all",)
        try:
            lo, hi = bounds(values)
            lo, hi = [float(v) for v in lo], [float(v) for v in hi]
            assert len(lo) == len(hi) == 3
        except Exception as e:
            fail(self.plugin, "bounds", f"could not be made: the bounds of the parameters "
                 f"{values} must be two 3-sequences lo, hi ({type(e).__name__}: {e})")
        if not all(math.isfinite(v) for v in lo + hi) or any(a > b for a, b in zip(lo, hi)):
            fail(self.plugin, "bounds", f"must be finite with lo <= hi (got lo={lo}, hi={hi})")
        return "box", lo, hi

    def lipschitz_bound(self, distortion, values):
        """The Lipschitz bound of the distance after the distortion (the step divides by it):
        the map's times the primitive's; a primitive may know a tighter one."""
        L = type(self).LIPSCHITZ
        L = float(L(values)) if callable(L) else float(L)
        if not (math.isfinite(L) and L > 0):
            fail(self.plugin, "lipschitz", f"must be finite and > 0 (got {L})")
        return distortion.lipschitz() * L

    def validate(self, values):
        """Checks between parameters (each is already finite, and > 0 where declared)."""

    @classmethod
    def kernels(cls, integers):
        """(distance, exact, uv, penumbra) in the form f(..., P) (P: the record's params, of
        which each reads its primitive's parameters only), with the integer parameters
        ``integers`` (a tuple of (name, value)) bound. Made once per class and integers."""
        cache = cls.__dict__.get("_kernels")
        if cache is None:
            cache = {}
            setattr(cls, "_kernels", cache)
        if integers not in cache:
            names = tuple(p.name for p in cls.PARAMS if p.kind != "integer")
            cache[integers] = tuple(_bind(fn, integers, names)
                                    for fn in (cls.FUNCTION, cls.EXACT, cls.UV, cls.PENUMBRA))
        return cache[integers]

    def core(self, values, distortion, modifiers):
        """What the shape's frame holds before its modifiers and distortion: (key,
        distance(q, P), kernel spec, box (lo, hi) or a ("slab"/"all", ...) bound, Lipschitz
        factor, exact, uv(q, P), children, material, penumbra). A composite has its own
        (``mitsdf.composite``)."""
        distance, exact, uv, penumbra = type(self).kernels(self.integers)
        spec = [(p.name, p.type, values[p.name]) for p in self.PARAMS if p.kind != "integer"]
        return Core(key=(type(self), self.integers), distance=distance, spec=spec,
                    bounds=self.local_bounds(values),
                    lipschitz=self.lipschitz_bound(distortion, values) / distortion.lipschitz(),
                    exact=exact, uv=uv, penumbra=penumbra)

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
        self.integers = tuple((p.name, values[p.name]) for p in self.PARAMS
                              if p.kind == "integer")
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
        values.update(self._read_modifiers(props))
        if remap is not None:
            values.update(zip(REMAP, remap))

        # The traversable parameters, edited in place by mi.traverse; the kernels read the
        # record made from them by _update.
        self.params = {p.name: p.type(values[p.name]) for p in self.PARAMS
                       if p.kind != "integer"}
        self.params["center"] = mi.Point3f(values["center"])
        self.params["to_world"] = read_transform(props, plugin)
        for k in ("distort_alpha", "distort_beta") + (REMAP if remap is not None else ()):
            self.params[k] = mi.Float(values[k])
        for k in MODIFIERS:
            if values[k] is not None:
                self.params[k] = (mi.Vector3f if k in mods_.VECTORS else mi.Float)(values[k])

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

    def _read_modifiers(self, props):
        """The modifiers' values (``mitsdf.modifiers``), checked; ``repeat_count`` None where
        absent (infinite)."""
        plugin, out = self.plugin, {}
        for name in MODIFIERS:
            if name == "repeat_count":
                out[name] = (read_vector(props, plugin, name, [0, 0, 0]) if name in props
                             else None)
            elif name in mods_.VECTORS:
                out[name] = read_vector(props, plugin, name, [0.0, 0.0, 0.0])
            else:
                out[name] = read_float(props, plugin, name, 0.0)
        self._check_modifiers(out)
        return out

    def _check_modifiers(self, v):
        plugin = self.plugin
        for name in ("repeat", "elongate"):
            if any(c < 0.0 for c in v[name]):
                what = "spacing" if name == "repeat" else "half-length"
                fail(plugin, name, f"must have every {what} >= 0 (got {v[name]})")
        for name in ("round", "onion"):
            if v[name] < 0.0:
                fail(plugin, name, f"must be >= 0 (got {v[name]})")
        n = v["repeat_count"]
        if n is not None:
            if any(c < 0.0 or c != math.floor(c) for c in n):
                fail(plugin, "repeat_count", f"must have non-negative integer components "
                     f"(got {n})")
            if not any(c > 0.0 for c in v["repeat"]):
                fail(plugin, "repeat_count", "needs a repeat spacing > 0 on some axis")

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
        values = dict(self.integers)
        for p in self.PARAMS:
            if p.kind == "integer":
                continue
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
        for k in MODIFIERS:
            values.setdefault(k, None)
            if values[k] is not None:
                check_finite(self.plugin, k, values[k] if isinstance(values[k], list)
                             else [values[k]])
        self._check_modifiers(values)
        # A distortion at beta = 0 whose alpha or beta has gradients stays in the kernels: its
        # derivative in beta is not 0 there; so does a modifier at its default.
        distortion = Distortion(values["distort_alpha"], values["distort_beta"], self.axes, remap,
                                distorted=dr.grad_enabled(self.params["distort_alpha"],
                                                          self.params["distort_beta"]))
        modifiers = Modifiers(values, grads=[k for k in MODIFIERS if k in self.params
                                             and dr.grad_enabled(self.params[k])])
        core = self.core(values, distortion, modifiers)
        # Repeat, twist and bend need a box-bounded core: on one without a box they are not
        # differentiable parameters either (a gradient enabled on one would switch it on).
        self._unbounded_core = core.bounds[0] != "box"
        bounds = self._bounds(core, distortion, modifiers)
        L = distortion.lipschitz() * core.lipschitz * modifiers.lipschitz
        if not (math.isfinite(L) and L > 0):
            fail(self.plugin, "lipschitz", f"must be finite and > 0 (got {L})")
        modifiers.total_lipschitz = L
        plain = distortion.identity and modifiers.identity
        uv = core.uv
        if uv is not None and modifiers.domain_on:
            prim_uv = core.uv
            uv = compose(core.distance, distortion, modifiers,
                         payload=lambda qm, qd, P: prim_uv(qm, P))
        material = core.material
        if material is not None and not plain:
            leaf = core.material
            material = compose(core.distance, distortion, modifiers,
                               payload=lambda qm, qd, P: (leaf(qd, P),))
            material = (lambda m: lambda q, P: m(q, P)[0])(material)
        key = (core.key, distortion.distorted, distortion.axes if not distortion.identity
               else "", distortion.remap is not None, modifiers.key(),
               core.exact is not None and plain)
        self.record, corners = make_record(
            self.plugin, compose(core.distance, distortion, modifiers),
            core.exact if plain else None,
            core.spec + distortion.kernel_spec() + modifiers.kernel_spec(), bounds,
            values["center"], matrix, distortion, uv, sources=self._sources(), lipschitz=L,
            key=key, children=core.children, material=material,
            penumbra=core.penumbra if plain else None, stacked=core.stacked)
        self._set_carrier([v for p in corners for v in p])
        self._applied = values

    def _sources(self):
        """The traversable values the record's kernel values are made from."""
        return self.params

    def _bounds(self, core, distortion, modifiers):
        """The record's bounds in q (``make_record``): the core's through the distortion and
        the modifiers. Repetition, twist and bend need a box-bounded core."""
        kind = core.bounds[0]
        if kind != "box":
            for name in ("repeat", "twist", "bend"):
                if name == "repeat" and modifiers.axes or name != "repeat" and modifiers.on[name]:
                    fail(self.plugin, name, "needs a bounded shape (this one has no bounding box)")
        if kind == "box":
            return modifiers.bounds(core.bounds[1:], distortion)
        if kind == "all" or modifiers.on["elongate"]:
            return ("all",)
        _, n, h = core.bounds
        n, lo, hi = distortion.preimage_slab(n, h, 0.0)
        pad = sum(modifiers.values[k] for k in ("round", "onion") if modifiers.on[k])
        return "slab", n, lo - pad, hi + pad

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
        if getattr(self, "_unbounded_core", False):
            fixed |= {"repeat", "twist", "bend"}
        # At their defaults, repeat (0: no copies) and onion (0: the solid itself) have no
        # derivative: a spacing or a shell thickness growing from 0 is not a smooth change.
        for name in ("repeat", "onion"):
            value = self._applied.get(name) if self._applied else None
            if value is None or not any(x != 0.0 for x in (value if isinstance(value, list)
                                                           else [value])):
                fixed.add(name)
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
                if name not in self.params:
                    continue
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


def _bind(fn, integers, names):
    """``fn(*args, **integers, **params)`` as the record's ``f(*args, P)``, reading the
    parameters ``names`` of P."""
    if fn is None:
        return None
    fixed = dict(integers)
    return lambda *args: fn(*args[:-1], **fixed, **{n: args[-1][n] for n in names})


class Core:
    """What a shape holds in its own frame (``SDFShape.core``)."""

    def __init__(self, key, distance, spec, bounds, lipschitz=1.0, exact=None, uv=None,
                 children=(), material=None, penumbra=None, stacked=None):
        self.key, self.distance, self.spec, self.bounds = key, distance, spec, bounds
        self.stacked = stacked
        self.lipschitz, self.exact, self.uv = lipschitz, exact, uv
        self.children, self.material, self.penumbra = children, material, penumbra


def by_name(fn):
    """A function of the record's form f(..., params) (``mitsdf.intersections``,
    ``mitsdf.penumbras``) as one of keyword parameters, f(..., **params)."""
    return lambda *args, **params: fn(*args, params)


def class_name(plugin):
    """"sdf_box" -> "SDFBox", "my_gear" -> "MyGear"."""
    parts = plugin.split("_")
    head = "SDF" if parts[0].lower() == "sdf" else parts[0].title()
    return head + "".join(p.title() for p in parts[1:])


def sdf_class(name, distance, params, bounds, lipschitz=1.0, uv=None, exact=None, doc=None,
              penumbra=None):
    """The plugin class (an ``SDFShape`` subclass) of the distance function ``distance(q,
    **params)``, for the plugin ``name``: how every mitsdf primitive is made, the built-in
    ones and ``mitsdf.register_sdf``'s. ``params``: a sequence of ``Param``; ``bounds``: a
    (lo, hi) pair, a callable of the parameter values (Python numbers) returning one, or None
    (unbounded); ``lipschitz``: a float or a callable of the values; ``uv``, ``exact``,
    ``penumbra``: as ``SDFShape.UV``, ``SDFShape.EXACT`` and ``SDFShape.PENUMBRA``; ``doc``:
    the plugin's reference. Registering it
    with Mitsuba is the caller's."""
    if bounds is not None and not callable(bounds):
        pair = bounds
        bounds = lambda values: pair  # noqa: E731  (a constant box)
    attrs = {"PARAMS": tuple(params), "FUNCTION": staticmethod(distance),
             "BOUNDS": None if bounds is None else staticmethod(bounds),
             "LIPSCHITZ": staticmethod(lipschitz) if callable(lipschitz) else float(lipschitz),
             "UV": None if uv is None else staticmethod(uv),
             "EXACT": None if exact is None else staticmethod(exact),
             "PENUMBRA": None if penumbra is None else staticmethod(penumbra),
             "__doc__": doc if doc is not None else distance.__doc__,
             "__module__": getattr(distance, "__module__", __name__)}
    return type(class_name(name), (SDFShape,), attrs)


def _det3(a):
    return (a[0][0] * (a[1][1] * a[2][2] - a[1][2] * a[2][1])
            - a[0][1] * (a[1][0] * a[2][2] - a[1][2] * a[2][0])
            + a[0][2] * (a[1][0] * a[2][1] - a[1][1] * a[2][0]))
