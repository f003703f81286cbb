"""The model of an SDF shape: its parameters, how they are read and checked, what the shape
holds in its own frame (``Core``), and the record assembled from them on every edit; and
``sdf_class``, the factory of every primitive's plugin class (the built-in ones and
``mitsdf.register_sdf``'s).

The Mitsuba-facing class (``mitsdf.plugins.sdf_shape.SDFShape``, a ``mi.Mesh`` carrier) calls
these functions with itself as ``shape``, so that its subclasses' hooks (``validate``,
``local_bounds``, ``lipschitz_bound``, ``core``, ``_values``, ``_sources``) take part; and it
makes itself the base of the classes ``sdf_class`` makes (``set_base``), on each variant: this
layer never imports the plugins.

Order of a shape's map (the plugin's docstring is the parameter reference): q = (inverse of
to_world)(p) - center, the modifiers (repeat, elongate, twist, bend), the distortion and
remap, the distance, then round and onion on its value.
"""

import math

import drjit as dr
import mitsuba as mi
import numpy as np

from mitsdf.platform.props import (check_finite, check_invertible, check_value, fail,
                                   read_float, read_int, read_string, read_transform,
                                   read_vector)
from mitsdf.shapes import modifiers as mods_
from mitsdf.shapes.domain import Distortion
from mitsdf.shapes.modifiers import Modifiers, compose
from mitsdf.shapes.shape_record import make_record

MODIFIERS = mods_.NAMES
COMMON = ("center", "to_world", "bsdf", "distort_alpha", "distort_beta", "distort_axes",
          "remap_gamma", "remap_delta", "remap_epsilon") + MODIFIERS
REMAP = ("remap_gamma", "remap_delta", "remap_epsilon")
_base = [None]      # the active variant's SDFShape (set_base)


def set_base(cls):
    """Make ``cls`` the base of the classes ``sdf_class`` makes (the plugin layer's SDFShape,
    made again for each variant)."""
    _base[0] = cls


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


def scalars(value):
    """A Python float or list of floats from a traversable value (one lane)."""
    if isinstance(value, mi.Float):
        return float(value[0])
    if isinstance(value, mi.Transform4f):
        return [[float(value.matrix[i][j][0]) for j in range(4)] for i in range(4)]
    return [float(value.x[0]), float(value.y[0]), float(value.z[0])]


# ---- what the record is made of ------------------------------------------------------------

def local_bounds(cls, plugin, values):
    """("box", lo, hi), ("slab", unit normal, offset) or ("all",): where the surface of the
    primitive ``cls`` lies, in its frame, as Python floats."""
    bounds = cls.BOUNDS
    if bounds is None:
        return ("all",)
    try:
        lo, hi = bounds(values)
        lo, hi = [float(v) for v in lo], [float(v) for v in hi]
        assert len(lo) == len(hi) == 3
    except Exception as e:
        fail(plugin, "bounds", f"could not be made: the bounds of the parameters "
             f"{values} must be two 3-sequences lo, hi ({type(e).__name__}: {e})")
    if not all(math.isfinite(v) for v in lo + hi) or any(a > b for a, b in zip(lo, hi)):
        fail(plugin, "bounds", f"must be finite with lo <= hi (got lo={lo}, hi={hi})")
    return "box", lo, hi


def lipschitz_bound(cls, plugin, distortion, values):
    """The Lipschitz bound of the distance after the distortion (the step divides by it):
    the map's times the primitive's."""
    L = cls.LIPSCHITZ
    L = float(L(values)) if callable(L) else float(L)
    if not (math.isfinite(L) and L > 0):
        fail(plugin, "lipschitz", f"must be finite and > 0 (got {L})")
    return distortion.lipschitz() * L


def kernels(cls, integers):
    """(distance, exact, uv, penumbra, gradient) of the primitive ``cls`` in the form
    f(..., P) (P: the record's params, of which each reads its primitive's parameters only),
    with the integer parameters ``integers`` (a tuple of (name, value)) bound. Made once per
    class and integers."""
    cache = cls.__dict__.get("_kernels")
    if cache is None:
        cache = {}
        setattr(cls, "_kernels", cache)
    if integers not in cache:
        names = tuple(p.name for p in cls.PARAMS if p.kind != "integer")
        cache[integers] = tuple(_bind(fn, integers, names)
                                for fn in (cls.FUNCTION, cls.EXACT, cls.UV, cls.PENUMBRA,
                                           cls.GRADIENT))
    return cache[integers]


def primitive_core(shape, values, distortion, modifiers):
    """A primitive's ``Core``: its kernels, parameters, bounds and Lipschitz factor."""
    distance, exact, uv, penumbra, gradient = type(shape).kernels(shape.integers)
    spec = [(p.name, p.type, values[p.name]) for p in shape.PARAMS if p.kind != "integer"]
    return Core(key=(type(shape), shape.integers), distance=distance, spec=spec,
                bounds=shape.local_bounds(values),
                lipschitz=shape.lipschitz_bound(distortion, values) / distortion.lipschitz(),
                exact=exact, uv=uv, penumbra=penumbra, gradient=gradient)


# ---- construction -----------------------------------------------------------------------------

def read(shape, props):
    """Read and check the shape's properties into ``shape.params`` (the traversable values,
    edited in place by ``mi.traverse``), ``shape.integers`` and ``shape.axes``."""
    plugin = shape.plugin = props.plugin_name()
    # Mesh properties the carrier would take and an SDF cannot honour.
    for name, why in (("flip_normals", "the normal always points out of the solid"),
                      ("face_normals", "normals are the distance's gradient"),
                      ("silhouette_sampling_weight", "SDF shapes have no silhouette "
                       "sampling (sdf_path's warp differentiates silhouettes)")):
        if name in props:
            fail(plugin, name, f"is not supported by SDF shapes ({why})")
    values = {p.name: p.read(props, plugin) for p in shape.PARAMS}
    shape.integers = tuple((p.name, values[p.name]) for p in shape.PARAMS
                           if p.kind == "integer")
    shape.validate(values)
    values["center"] = read_vector(props, plugin, "center", [0, 0, 0])
    alpha = read_float(props, plugin, "distort_alpha", 0.0)
    beta = read_float(props, plugin, "distort_beta", 0.0)
    shape.axes = read_string(props, plugin, "distort_axes", "xyz")
    given = [k for k in REMAP if k in props]
    if given and len(given) != 3:
        missing = [k for k in REMAP if k not in given]
        fail(plugin, missing[0], f"is missing: the remap needs all of {', '.join(REMAP)}")
    remap = tuple(read_float(props, plugin, k, 0.0) for k in REMAP) if given else None
    check_domain(plugin, alpha, beta, shape.axes, remap)
    values.update(distort_alpha=alpha, distort_beta=beta)
    values.update(read_modifiers(plugin, props))
    if remap is not None:
        values.update(zip(REMAP, remap))

    shape.params = {p.name: p.type(values[p.name]) for p in shape.PARAMS
                    if p.kind != "integer"}
    shape.params["center"] = mi.Point3f(values["center"])
    shape.params["to_world"] = read_transform(props, plugin)
    for k in ("distort_alpha", "distort_beta") + (REMAP if remap is not None else ()):
        shape.params[k] = mi.Float(values[k])
    for k in MODIFIERS:
        if values[k] is not None:
            shape.params[k] = (mi.Vector3f if k in mods_.VECTORS else mi.Float)(values[k])


def refuse_nested(shape):
    """Refuse what a Mitsuba shape may nest and an SDF shape cannot serve."""
    if shape.sensor() is not None:
        fail(shape.plugin, "sensor", "(a nested sensor) is not supported: an SDF shape "
             "cannot be sampled as a sensor surface")
    if shape.emitter() is not None:
        fail(shape.plugin, "emitter", "(a nested area emitter) is not supported: an SDF "
             "shape cannot be sampled as a light; use a native shape for the light")
    if shape.interior_medium() is not None or shape.exterior_medium() is not None:
        fail(shape.plugin, "interior/exterior medium", "is not supported: no mitsdf "
             "integrator renders participating media")


def read_modifiers(plugin, props):
    """The modifiers' values (``mitsdf.shapes.modifiers``), checked; ``repeat_count`` None
    where absent (infinite)."""
    out = {}
    for name in MODIFIERS:
        if name == "repeat_count":
            out[name] = (read_vector(props, plugin, name, [0, 0, 0]) if name in props
                         else None)
        elif name in mods_.VECTORS:
            out[name] = read_vector(props, plugin, name, [0.0, 0.0, 0.0])
        else:
            out[name] = read_float(props, plugin, name, 0.0)
    check_modifiers(plugin, out)
    return out


def check_modifiers(plugin, v):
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


def check_domain(plugin, alpha, beta, axes, remap):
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


# ---- derived state, recomputed on every edit ---------------------------------------------------

def current_values(shape):
    """The traversable parameters as Python floats, checked one by one."""
    values = dict(shape.integers)
    for p in shape.PARAMS:
        if p.kind == "integer":
            continue
        values[p.name] = check_value(shape.plugin, p.name, scalars(shape.params[p.name]),
                                     p.positive)
    for name, value in shape.params.items():
        if name not in values:
            values[name] = scalars(value)
    return values


def assemble(shape):
    """Check the shape's current values and make its record (``shape.record``, what its
    kernels read); returns (the values, the world corners of its carrier)."""
    plugin = shape.plugin
    values = shape._values()
    shape.validate(values)
    check_finite(plugin, "center", values["center"])
    matrix = values["to_world"]
    check_finite(plugin, "to_world", [v for row in matrix for v in row])
    check_invertible(plugin, "to_world", matrix)
    remap = tuple(values[k] for k in REMAP) if "remap_gamma" in values else None
    check_domain(plugin, values["distort_alpha"], values["distort_beta"], shape.axes, remap)
    for k in MODIFIERS:
        values.setdefault(k, None)
        if values[k] is not None:
            check_finite(plugin, k, values[k] if isinstance(values[k], list) else [values[k]])
    check_modifiers(plugin, values)
    # A distortion at beta = 0 whose alpha or beta has gradients stays in the kernels: its
    # derivative in beta is not 0 there; so does a modifier at its default.
    distortion = Distortion(values["distort_alpha"], values["distort_beta"], shape.axes, remap,
                            distorted=dr.grad_enabled(shape.params["distort_alpha"],
                                                      shape.params["distort_beta"]))
    modifiers = Modifiers(values, grads=[k for k in MODIFIERS if k in shape.params
                                         and dr.grad_enabled(shape.params[k])])
    core = shape.core(values, distortion, modifiers)
    # Repeat, twist and bend need a box-bounded core: on one without a box they are not
    # differentiable parameters either (a gradient enabled on one would switch it on).
    shape._unbounded_core = core.bounds[0] != "box"
    bounds = record_bounds(plugin, core, distortion, modifiers)
    L = distortion.lipschitz() * core.lipschitz * modifiers.lipschitz
    if not (math.isfinite(L) and L > 0):
        fail(plugin, "lipschitz", f"must be finite and > 0 (got {L})")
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
    shape.record, corners = make_record(
        plugin, compose(core.distance, distortion, modifiers),
        core.exact if plain else None,
        core.spec + distortion.kernel_spec() + modifiers.kernel_spec(), bounds,
        values["center"], matrix, distortion, uv, sources=shape._sources(), lipschitz=L,
        key=key, children=core.children, material=material,
        penumbra=core.penumbra if plain else None, stacked=core.stacked,
        gradient=core.gradient if plain else None)
    return values, [v for p in corners for v in p]


def record_bounds(plugin, core, distortion, modifiers):
    """The record's bounds in q (``make_record``): the core's through the distortion and
    the modifiers. Repetition, twist and bend need a box-bounded core."""
    kind = core.bounds[0]
    if kind != "box":
        for name in ("repeat", "twist", "bend"):
            if name == "repeat" and modifiers.axes or name != "repeat" and modifiers.on[name]:
                fail(plugin, name, "needs a bounded shape (this one has no bounding box)")
    if kind == "box":
        return modifiers.bounds(core.bounds[1:], distortion)
    if kind == "all" or modifiers.on["elongate"]:
        return ("all",)
    _, n, h = core.bounds
    n, lo, hi = distortion.preimage_slab(n, h, 0.0)
    pad = sum(modifiers.values[k] for k in ("round", "onion") if modifiers.on[k])
    return "slab", n, lo - pad, hi + pad


def fixed_parameters(shape):
    """The names ``mi.traverse`` exposes as not differentiable."""
    fixed = {p.name for p in shape.PARAMS if not p.differentiable}
    if getattr(shape, "_unbounded_core", False):
        fixed |= {"repeat", "twist", "bend"}
    # At their defaults, repeat (0: no copies) and onion (0: the solid itself) have no
    # derivative: a spacing or a shell thickness growing from 0 is not a smooth change.
    applied = shape._applied
    for name in ("repeat", "onion"):
        value = applied.get(name) if applied else None
        if value is None or not any(x != 0.0 for x in (value if isinstance(value, list)
                                                       else [value])):
            fixed.add(name)
    return fixed


def restore(shape):
    """Set every parameter back to its last accepted value (after a refused edit)."""
    for name, value in shape._applied.items():
        if name not in shape.params:
            continue
        current = shape.params[name]
        mi.set_property(current, type(current)(np.array(value, dtype=np.float32)
                                               if isinstance(value, list) else value))


def describe(shape):
    """The primitive's ``to_string``."""
    values = shape._applied
    vals = ", ".join(f"{p.name}={values[p.name]}" for p in shape.PARAMS)
    d = shape.record.distortion
    extra = f", distort(alpha={d.alpha}, beta={d.beta}, axes={d.axes!r})" if d.distorted else ""
    if d.remap is not None:
        extra += f", remap(gamma, delta, epsilon={d.remap})"
    return f"{type(shape).__name__}[{vals}, center={values['center']}{extra}]"


def _bind(fn, integers, names):
    """``fn(*args, **integers, **params)`` as the record's ``f(*args, P)``, reading the
    parameters ``names`` of P."""
    if fn is None:
        return None
    fixed = dict(integers)
    return lambda *args: fn(*args[:-1], **fixed, **{n: args[-1][n] for n in names})


class Core:
    """What a shape holds in its own frame (``primitive_core``, a composite's or a grid's)."""

    def __init__(self, key, distance, spec, bounds, lipschitz=1.0, exact=None, uv=None,
                 children=(), material=None, penumbra=None, stacked=None, gradient=None):
        self.key, self.distance, self.spec, self.bounds = key, distance, spec, bounds
        self.stacked, self.gradient = stacked, gradient
        self.lipschitz, self.exact, self.uv = lipschitz, exact, uv
        self.children, self.material, self.penumbra = children, material, penumbra


def by_name(fn):
    """A function of the record's form f(..., params) (``mitsdf.trace.intersections``,
    ``mitsdf.trace.penumbras``) as one of keyword parameters, f(..., **params)."""
    return lambda *args, **params: fn(*args, params)


def class_name(plugin):
    """"sdf_box" -> "SDFBox", "my_gear" -> "MyGear"."""
    parts = plugin.split("_")
    head = "SDF" if parts[0].lower() == "sdf" else parts[0].title()
    return head + "".join(p.title() for p in parts[1:])


def sdf_class(name, distance, params, bounds, lipschitz=1.0, uv=None, exact=None, doc=None,
              penumbra=None, gradient=None):
    """The plugin class (a subclass of the active variant's ``SDFShape``, ``set_base``) of
    the distance function ``distance(q, **params)``, for the plugin ``name``: how every mitsdf
    primitive is made, the built-in ones and ``mitsdf.register_sdf``'s. ``params``: a sequence
    of ``Param``; ``bounds``: a (lo, hi) pair, a callable of the parameter values (Python
    numbers) returning one, or None (unbounded); ``lipschitz``: a float or a callable of the
    values; ``uv``, ``exact``, ``penumbra``, ``gradient``: as ``SDFShape.UV``,
    ``SDFShape.EXACT``, ``SDFShape.PENUMBRA`` and ``SDFShape.GRADIENT``; ``doc``: the
    plugin's reference. Registering it with Mitsuba is the
    caller's."""
    if bounds is not None and not callable(bounds):
        pair = bounds
        bounds = lambda values: pair  # noqa: E731  (a constant box)
    attrs = {"PARAMS": tuple(params), "FUNCTION": staticmethod(distance),
             "BOUNDS": None if bounds is None else staticmethod(bounds),
             "LIPSCHITZ": staticmethod(lipschitz) if callable(lipschitz) else float(lipschitz),
             "UV": None if uv is None else staticmethod(uv),
             "EXACT": None if exact is None else staticmethod(exact),
             "PENUMBRA": None if penumbra is None else staticmethod(penumbra),
             "GRADIENT": None if gradient is None else staticmethod(gradient),
             "__doc__": doc if doc is not None else distance.__doc__,
             "__module__": getattr(distance, "__module__", __name__)}
    if _base[0] is None:
        raise RuntimeError("mitsdf: sdf_class before the plugins are registered "
                           "(mitsdf.register())")
    return type(class_name(name), (_base[0],), attrs)
