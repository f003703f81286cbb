"""Your own distance function as a mitsdf shape: ``register_sdf`` and ``estimate_lipschitz``.

.. code-block:: python

    import drjit as dr, mitsuba as mi
    mi.set_variant("llvm_ad_rgb")
    import mitsdf
    from mitsdf.shapes.primitives import safe_norm    # dr.norm's gradient is NaN at 0

    def rounded_box(q, half_extents, rounding):      # q: mi.Vector3f, local frame; Dr.Jit only
        d = dr.abs(q) - half_extents + rounding
        return safe_norm(dr.maximum(d, 0.0)) + dr.minimum(dr.max(d), 0.0) - rounding

    mitsdf.register_sdf("rounded_box", rounded_box,
                        params={"half_extents": [0.5, 0.4, 0.3], "rounding": 0.1},
                        bounds=lambda v: ([-x for x in v["half_extents"]], v["half_extents"]))
    scene = mi.load_dict({"type": "scene", "s": {"type": "rounded_box", "rounding": 0.05}})

The class it returns is made by the same factory as the built-in primitives
(``mitsdf.shapes.model.sdf_class``): the same kernels trace it, it takes every common SDF
parameter (``center``, ``to_world``, ``bsdf``, the distortion and remap), works under
``sdf_path`` and ``sdf_phong`` (``warp`` included, where it is box-bounded) and in the broad
phase (one family per function), and its parameters are ``mi.traverse`` keys.

Parameters (``params``: name -> default), passed to the function as keywords:

- a float: an ``mi.Float``; XML ``<float>``; traversed, differentiable;
- a 3-sequence: an ``mi.Vector3f``; XML ``<vector>``, ``<point>`` (or one ``<float>`` for all
  three); traversed, differentiable;
- an int: a Python ``int`` (a loop count: a fractal's iterations); XML ``<integer>``; not
  traversed. The loop it drives is unrolled, so each value compiles its own kernel and is its
  own broad-phase family. Write ``1.0``, not ``1``, for a float parameter.

``bounds``: a (lo, hi) pair of 3-sequences in the local frame, a callable of the parameter
values (Python numbers) returning one, or None: unbounded, traced for every ray as a plane is
(and not differentiated at silhouettes by ``warp``, which needs a box). ``lipschitz``: the
function's Lipschitz bound, a float or a callable of the values (1); the tracer divides its
steps by it (times the distortion's). ``uv(q, **params) -> (uv, dp_du, dp_dv)`` and ``exact(o,
d, **params) -> (t_in, t_out)`` (NaN where the line misses) are optional, as the built-in
primitives have them (``mitsdf.shapes.parameterisations``, ``mitsdf.trace.intersections``).

Refused at registration, with an ``SDFDefinitionError`` naming the plugin and the function, and
nothing registered: a name taken by a Mitsuba plugin, a mitsdf plugin or an earlier
``register_sdf`` (unless ``replace=True`` and the name is a ``register_sdf`` one); a parameter
named like a common SDF parameter or not a Python identifier; a default that is not a finite
float, int or 3-sequence; bounds that are not finite or have lo > hi; a function that raises,
returns anything but one ``mi.Float`` per lane, or gives a non-finite value or gradient at
``CHECK_POINTS`` points of its bounds (of the cube of half-size ``UNBOUNDED_CHECK`` if it has
none: a NaN gradient is refused even strictly inside the solid, where ``warp`` takes gradients
too, the message saying where it lies, that a norm at 0 commonly causes it and that
``safe_norm`` is what to use); and a declared ``lipschitz`` exceeded by more than ``TOLERANCE`` by the largest |grad f|
measured there (``estimate_lipschitz``), unless ``check_lipschitz=False``: for a distance
*estimator* (a fractal's), which is no bound near its surface, so that no factor both passes
the check and steps at a useful speed; its factor is then the user's to measure, as the
holes it leaves against a run with far smaller steps (``sdf_mandelbulb``'s are in
``docs/bench/user_sdf.md``). These checks use the default values; a loaded shape's
bounds and Lipschitz bound are checked again (finite, lo <= hi, > 0) at load and at every edit.

A registration holds for the variant it was made on and, through ``mitsdf.register()``
(which a switch of variant needs anyway), for every variant switched to afterwards. A Python
plugin registered by other code than mitsdf cannot be seen by the name check (Mitsuba 3.9.1
does not list them).
"""

import keyword
import math

import drjit as dr
import mitsuba as mi
import numpy as np

from mitsdf.platform import kernel_data, registry
from mitsdf.shapes import model

# The common SDF parameters (mitsdf.shapes.model's COMMON) and what the carrier mesh traverses.
RESERVED = ("center", "to_world", "bsdf", "distort_alpha", "distort_beta", "distort_axes",
            "remap_gamma", "remap_delta", "remap_epsilon", "flip_normals", "face_normals",
            "silhouette_sampling_weight", "vertex_positions", "vertex_normals",
            "vertex_texcoords", "faces", "id", "type",
            "repeat", "repeat_count", "elongate", "twist", "bend", "round", "onion")
CHECK_POINTS = 4096     # points at which a function is checked at registration
UNBOUNDED_CHECK = 2.0   # half-size of the cube an unbounded function is checked in
TOLERANCE = 0.01        # how far the measured |grad f| may exceed the declared Lipschitz bound
# A refused NaN gradient is said to lie strictly inside the solid where every point found
# with one is this deep (distance below -INSIDE_DEPTH times the bounds' half diagonal).
INSIDE_DEPTH = 0.02
NAN_HINT = ("a common cause is dr.norm (GLSL's length) of a vector that is 0 there, as at a "
            "sphere's centre or inside a box's max(d, 0): its derivative v / |v| divides by 0 "
            "(dr.sqrt at 0 likewise); use mitsdf.shapes.primitives.safe_norm (from mitsdf.shapes.primitives "
            "import safe_norm), |v| with a finite gradient at 0")

_DEFINITIONS = {}       # name -> the arguments of sdf_class, made again for each variant


class SDFDefinitionError(ValueError):
    """A refused ``register_sdf``: ``name`` (the plugin), ``function`` and ``why``."""

    def __init__(self, name, fn, why):
        self.name, self.function, self.why = name, fn, why
        super().__init__(f"register_sdf({name!r}, {_fn_name(fn)}): {why}")


def _fn_name(fn):
    return getattr(fn, "__qualname__", None) or getattr(fn, "__name__", None) or repr(fn)


def register_sdf(name, fn, params=None, bounds=None, lipschitz=1.0, uv=None, exact=None,
                 doc=None, replace=False, check_lipschitz=True):
    """Register the distance function ``fn(q, **params)`` as the shape plugin ``name`` for
    the active variant (and the variants ``mitsdf.register`` switches to); return its class.
    See the module docstring for the arguments and what is refused."""
    registry.register()                     # the plugins (and sdf_class) of the active variant
    params = {} if params is None else dict(params)
    _check_definition(name, fn, params, bounds, lipschitz, uv, exact, replace)
    values = _python_values(params)
    box = _box(name, fn, bounds, values)
    L = _declared_lipschitz(name, fn, lipschitz, values)
    measured = _measure(name, fn, params, box, refine=3 if check_lipschitz else 0)
    if check_lipschitz and measured > L * (1.0 + TOLERANCE):
        raise SDFDefinitionError(
            name, fn, f"the declared lipschitz {L:g} is too small: |grad f| reaches "
            f"{measured:.4g} in the bounds (measured by AD at {CHECK_POINTS} points and "
            f"refined near the largest); declare at least {measured * (1 + TOLERANCE):.4g}")
    definition = dict(name=name, fn=fn, params=params, bounds=bounds, lipschitz=lipschitz,
                      uv=uv, exact=exact, doc=doc)
    cls = _make(definition)
    mi.register_shape(name, cls)
    _DEFINITIONS[name] = definition
    return cls


def registered():
    """The names registered through ``register_sdf`` (the shipped examples included)."""
    return list(_DEFINITIONS)


def reregister():
    """Make and register every ``register_sdf`` class again, for the active variant (called
    by ``mitsdf.register`` after a switch of variant: a class subclasses one variant's
    ``mi.Mesh``)."""
    for definition in _DEFINITIONS.values():
        mi.register_shape(definition["name"], _make(definition))


def estimate_lipschitz(fn, params=None, bounds=None, points=CHECK_POINTS, refine=3, seed=0):
    """The largest |grad fn| found in ``bounds`` (as ``register_sdf``'s: a pair, a callable of
    the values, or None for the cube of half-size ``UNBOUNDED_CHECK``) with the parameter
    values ``params`` (name -> value, as ``register_sdf``'s): reverse-mode AD at ``points``
    random points, then ``refine`` rounds of as many points around the largest found so far,
    each round in a ball ten times smaller. A lower estimate of the true bound (it is a
    sample), to be given with a margin."""
    params = {} if params is None else dict(params)
    name = getattr(fn, "__name__", "fn")
    box = _box(name, fn, bounds, _python_values(params))
    return _measure(name, fn, params, box, points, refine, seed)


# ---- the checks -----------------------------------------------------------------------------

def _check_definition(name, fn, params, bounds, lipschitz, uv, exact, replace):
    if not isinstance(name, str) or not name.isidentifier():
        raise SDFDefinitionError(name, fn, "the name must be an identifier-like string")
    if not callable(fn):
        raise SDFDefinitionError(name, fn, "the distance function is not callable")
    taken = _taken_by(name)
    if taken is not None and not (replace and taken == "register_sdf"):
        raise SDFDefinitionError(name, fn, f"the name is already taken by {taken}")
    for key, value in params.items():
        if not isinstance(key, str) or not key.isidentifier() or keyword.iskeyword(key) \
                or key.startswith("_"):
            raise SDFDefinitionError(name, fn, f"parameter {key!r} is not a valid name")
        if key in RESERVED:
            raise SDFDefinitionError(name, fn, f"parameter {key!r} is named like a common SDF "
                                     f"parameter (reserved: {', '.join(RESERVED)})")
        if _kind(value) is None:
            raise SDFDefinitionError(name, fn, f"parameter {key!r}: the default must be a finite "
                                     f"float, an int or a 3-sequence of floats (got {value!r})")
    for what, f in (("uv", uv), ("exact", exact)):
        if f is not None and not callable(f):
            raise SDFDefinitionError(name, fn, f"{what} must be callable or None")
    if not (callable(lipschitz) or isinstance(lipschitz, (int, float))) \
            or isinstance(lipschitz, bool):
        raise SDFDefinitionError(name, fn, "lipschitz must be a float or a callable")


def _taken_by(name):
    if name in _DEFINITIONS:
        return "register_sdf"
    if name in registry.plugin_names():
        return "a mitsdf plugin"
    if mi.PluginManager.instance().plugin_type(name) != mi.ObjectType.Unknown:
        return "a Mitsuba plugin"
    return None


def _kind(value):
    if isinstance(value, bool):
        return None
    if isinstance(value, int):
        return "integer"
    if isinstance(value, float):
        return "float" if math.isfinite(value) else None
    try:
        comps = [float(v) for v in value]
    except Exception:
        return None
    ok = len(comps) == 3 and all(math.isfinite(c) for c in comps) \
        and not any(isinstance(v, bool) for v in value)
    return "vector" if ok else None


def _python_values(params):
    return {k: (int(v) if _kind(v) == "integer" else float(v) if _kind(v) == "float"
                else [float(c) for c in v]) for k, v in params.items()}


def _jit_values(params):
    """The parameter values as the function receives them in a kernel."""
    out = {}
    for k, v in params.items():
        kind = _kind(v)
        out[k] = int(v) if kind == "integer" else mi.Float(float(v)) if kind == "float" \
            else mi.Vector3f([float(c) for c in v])
    return out


def _box(name, fn, bounds, values):
    """The (lo, hi) box the function is checked in, as NumPy float64."""
    if bounds is None:
        return np.full(3, -UNBOUNDED_CHECK), np.full(3, UNBOUNDED_CHECK)
    try:
        lo, hi = bounds(values) if callable(bounds) else bounds
        lo, hi = np.array(lo, np.float64).reshape(3), np.array(hi, np.float64).reshape(3)
    except Exception as e:
        raise SDFDefinitionError(name, fn, "bounds must be a (lo, hi) pair of 3-sequences or a "
                                 f"callable of the values returning one "
                                 f"({type(e).__name__}: {e})") from None
    if not (np.all(np.isfinite(lo)) and np.all(np.isfinite(hi))):
        raise SDFDefinitionError(name, fn, f"bounds must be finite (got lo={lo.tolist()}, "
                                 f"hi={hi.tolist()})")
    if np.any(lo > hi):
        raise SDFDefinitionError(name, fn, f"bounds must have lo <= hi (got lo={lo.tolist()}, "
                                 f"hi={hi.tolist()})")
    return lo, hi


def _declared_lipschitz(name, fn, lipschitz, values):
    try:
        L = float(lipschitz(values)) if callable(lipschitz) else float(lipschitz)
    except Exception as e:
        raise SDFDefinitionError(name, fn, f"lipschitz({values}) raised {type(e).__name__}: "
                                 f"{e}") from None
    if not (math.isfinite(L) and L > 0):
        raise SDFDefinitionError(name, fn, f"lipschitz must be finite and > 0 (got {L})")
    return L


def _evaluate(name, fn, params, pts):
    """fn at the points ``pts`` (N, 3) with its gradients: (f, grad) as NumPy, after the
    checks of what it returns (a non-finite value is refused here, a non-finite gradient by
    ``_nan_gradients``)."""
    q = kernel_data.from_numpy(mi.Vector3f, *pts.T)
    with dr.resume_grad():
        dr.enable_grad(q)
        try:
            f = fn(q, **_jit_values(params))
        except Exception as e:
            raise SDFDefinitionError(name, fn, f"the function raised {type(e).__name__}: {e}") \
                from None
        if not isinstance(f, mi.Float):
            raise SDFDefinitionError(name, fn, "the function must return one mi.Float per lane "
                                     f"(got {type(f).__name__})")
        if dr.width(f) != len(pts):
            raise SDFDefinitionError(name, fn, "the function must return one mi.Float per lane "
                                     f"(got {dr.width(f)} values for {len(pts)} points)")
        dr.backward_from(f)
        g = dr.grad(q)
    f = np.array(dr.detach(f), np.float64)
    g = np.stack([np.array(g[i], np.float64) for i in range(3)], 1)
    bad = ~np.isfinite(f)
    if bad.any():
        at = pts[np.argmax(bad)].tolist()
        raise SDFDefinitionError(name, fn, f"the function's value is not finite (NaN or "
                                 f"inf) at {int(bad.sum())} of {len(pts)} points in its "
                                 f"bounds, e.g. at q = {at}")
    return f, g


def _nan_gradients(name, fn, params, box, pts, f, g, rng, rounds=4):
    """Refuse a gradient that is not finite at some of the points ``pts``, saying where it
    is (the range of the distance there: strictly inside the solid or at its surface), what
    commonly causes it and what to use.

    Why a NaN gradient strictly inside the solid is refused too: mitsdf takes gradients at
    hits (normals, the implicit-differentiation step of ``shape_trace.attach_hit``) and in
    the tracer's final bracket, but ``warp``'s quadrature points also lie inside solids.
    Measured (issue 26) on the README's rounded box written with dr.norm, its gradient NaN
    in the inner box (distance -0.3 to -0.1), 32^2 at 4 spp: sdf_phong and sdf_path images
    and sdf_path's reverse derivative d/d rounding equal safe_norm's (onion 0, 0.05, 0.15),
    but with ``warp`` the derivative is NaN (safe_norm's: 0.18) at every onion.

    The search for the shallowest: ``rounds`` rounds of as many points as ``pts`` around the
    shallowest non-finite points found so far, each in a ball half as large."""
    lo, hi = box
    bad = ~np.all(np.isfinite(g), 1)
    if not bad.any():
        return
    total, count = len(pts), int(bad.sum())
    radius = 0.05 * max(float(np.max(hi - lo)), 1e-6)
    bad_pts, bad_f = pts[bad], f[bad]
    for _ in range(rounds):
        top = bad_pts[np.argsort(bad_f)[-max(1, len(bad_pts) // 16):]]
        near = np.clip(top[rng.integers(0, len(top), total)]
                       + radius * rng.normal(size=(total, 3)), lo, hi)
        fn_, gn = _evaluate(name, fn, params, near)
        b = ~np.all(np.isfinite(gn), 1)
        bad_pts, bad_f = np.concatenate([bad_pts, near[b]]), np.concatenate([bad_f, fn_[b]])
        radius *= 0.5
    shallowest = float(bad_f.max())
    at = bad_pts[np.argmax(bad_f)].tolist()
    half_diagonal = 0.5 * float(np.linalg.norm(hi - lo))
    place = ("strictly inside the solid, where warp's quadrature points take gradients "
             "(its derivatives would be NaN)" if shallowest < -INSIDE_DEPTH * half_diagonal
             else "on or near the surface, where normals and hits' derivatives are taken")
    raise SDFDefinitionError(
        name, fn, f"the function's gradient is not finite (NaN or inf) at {count} of {total} "
        f"points in its bounds; where it is, the distance is from {float(bad_f.min()):.3g} to "
        f"{shallowest:.3g} (e.g. {shallowest:.3g} at q = {at}): {place}; {NAN_HINT}")


def _measure(name, fn, params, box, points=CHECK_POINTS, refine=3, seed=0):
    """The largest |grad fn| at ``points`` random points of ``box`` and ``refine`` rounds of
    points around the largest (see ``estimate_lipschitz``)."""
    lo, hi = box
    rng = np.random.default_rng(seed)
    pts = lo + (hi - lo) * rng.uniform(size=(points, 3))
    f, g = _evaluate(name, fn, params, pts)
    _nan_gradients(name, fn, params, box, pts, f, g, rng)
    norms = np.linalg.norm(g, axis=1)
    radius = 0.1 * max(float(np.max(hi - lo)), 1e-6)
    for _ in range(refine):
        top = pts[np.argsort(norms)[-max(1, points // 64):]]
        near = top[rng.integers(0, len(top), points)] + radius * rng.normal(size=(points, 3))
        near = np.clip(near, lo, hi)
        fr, g = _evaluate(name, fn, params, near)
        _nan_gradients(name, fn, params, box, near, fr, g, rng)
        pts, norms = np.concatenate([pts, near]), np.concatenate([norms, np.linalg.norm(g, axis=1)])
        radius *= 0.1
    return float(norms.max())


# ---- the class --------------------------------------------------------------------------------

def _make(definition):
    """The plugin class of a definition, for the active variant."""
    params = [model.Param(k, _kind(v), _python_values({k: v})[k])
              for k, v in definition["params"].items()]
    return model.sdf_class(definition["name"], definition["fn"], params, definition["bounds"],
                           definition["lipschitz"], definition["uv"], definition["exact"],
                           definition["doc"] or _doc(definition))


def _doc(definition):
    """A parameter reference for a function registered without ``doc``."""
    fn = definition["fn"]
    lines = [f"{definition['name']}: the distance function {_fn_name(fn)}, registered through "
             "mitsdf.register_sdf.", ""]
    if fn.__doc__:
        lines += [fn.__doc__.strip(), ""]
    for k, v in definition["params"].items():
        lines.append(f"``{k}``  {_kind(v)}  (default {v})")
    lines += ["", "Plus the common SDF parameters (see ``sdf_shape``)."]
    return "\n".join(lines)
