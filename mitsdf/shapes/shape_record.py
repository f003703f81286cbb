"""ShapeRecord: everything one SDF shape's kernels read, made by ``make_record``.

A record holds the primitive's distance function and its parameters, the shape's transform,
centre and distortion, its Lipschitz factor and its clipping bounds, and its surface
parameterisation: a primitive is a distance function plus its bounds, Lipschitz factor and
uv (``mitsdf.shapes.parameterisations``). The plugin layer (``mitsdf.plugins.sdf_shape``)
reads and validates properties and makes a new record on every edit; the kernel layer
(``mitsdf.trace.shape_trace``) traces records. All of a record's kernel values are opaque and made in
one fixed order (``mitsdf.platform.kernel_data``).

Gradients: the kernel values are detached (the march reads them). ``attached(record)`` gives
the record with each value re-attached, ``dr.replace_grad(opaque value, attached value)``, to
the traversable value it was made from (``sources``: the shape's ``mi.traverse`` values),
derived values (to_local, 1/L, the remap's scale and shift) recomputed from them with Dr.Jit
ops; it is made per query, as a derived value's graph edges are consumed by each AD
traversal. Only the hit's implicit-differentiation step (``shape_trace.attach_hit``) reads it.

Conventions: ``q`` is the centred local point, (inverse of to_world)(p) - center; bounds are
in that frame: ("box", lo, hi) or ("slab", unit normal, lo, hi).
"""

import contextlib
import math
import re
from dataclasses import dataclass, replace
from typing import Callable, Optional

import drjit as dr
import mitsuba as mi
import numpy as np

from mitsdf.platform.kernel_data import inverse, opaque_values
from mitsdf.shapes.domain import Distortion

BOUNDS_PAD = 1e-3  # relative padding of the bounding box
_CHILD_KEY = re.compile(r"c\d+\.")   # a composite's child's source (``c{i}.{name}``)


@dataclass(frozen=True)
class ShapeRecord:
    kind: str                       # the plugin name, e.g. "sdf_sphere"
    distance: Callable              # the field f(q, params): distortion, modifiers, children
    exact: Optional[Callable]       # exact(o, d, params) -> t, a closed form (undistorted only)
    params: dict                    # every kernel value the field reads, opaque
    distortion: Distortion
    values: dict                    # center, to_local, to_world, 1/L, bounds: opaque
    bound: tuple                    # where the surface lies
    shadow_bound: tuple             # where a soft shadow can be darker than 1
    uv: Optional[Callable] = None   # uv(q, params) -> (uv, dp_du, dp_dv), local; None: uv = 0
    host: Optional[dict] = None     # name -> (Dr.Jit type, NumPy value) of params and values
    sources: Optional[dict] = None  # name -> the traversable value (possibly attached)
    key: tuple = ()                 # what decides the kernel code (``shape_table.family_key``)
    spec: tuple = ()                # (name, Dr.Jit type, value) of params and values
    children: tuple = ()            # a composite's children's records (``mitsdf.shapes.composite``)
    material: Optional[Callable] = None  # material(q, params) -> leaf index (a composite's)
    # penumbra(o, d, t0, t1, params) -> min of the distance / t over [t0, t1], a closed form
    # (undistorted only, ``mitsdf.trace.penumbras``)
    penumbra: Optional[Callable] = None
    # stacked(makers) -> name -> (deps, fn): the makers of a composite's stacked children's
    # values (``mitsdf.shapes.composite_tree``), in place of its children's prefixed ones
    stacked: Optional[Callable] = None
    # A stacked composite's own sources and its children's that had gradients enabled when
    # the record was made: what ``has_gradients`` checks at each query
    own_sources: Optional[dict] = None
    grad_children: tuple = ()
    # gradient(q, params) -> the field's gradient at q, a closed form (undistorted only)
    gradient: Optional[Callable] = None

    def local_distance(self, q):
        """Distance bound at the centred local point q (divide by L for a safe step)."""
        return self.distance(q, self.params)


def make_record(kind, distance, exact, param_spec, bounds, center, matrix, distortion,
                uv=None, sources=None, lipschitz=1.0, key=(), children=(), material=None,
                penumbra=None, stacked=None, gradient=None):
    """The record of a shape, and its world bounding-box corners (the carrier's vertices).

    ``distance``: the field f(q, params) (``mitsdf.shapes.modifiers.compose``); ``param_spec``:
    (name, Dr.Jit type, value) of every value it reads (the primitive's parameters, the
    distortion's and the modifiers' values, a composite's children's), in a fixed order;
    ``bounds``: ("box", lo, hi), ("slab", unit normal, lo, hi) or ("all",) (unbounded) in q,
    distortion and modifiers included (``Modifiers.bounds``); ``matrix``: to_world as 4x4
    Python floats; ``distortion``: a ``Distortion``; ``uv``: the parameterisation uv(q,
    params) -> (uv, dp_du, dp_dv) in the local frame, or None (the shape has none: its hits
    get uv = 0). ``sources``: the traversable values the kernel values are made from, which
    ``attached`` re-attaches them to (a composite's include its children's, prefixed as its
    ``param_spec``); ``lipschitz``: the field's factor; ``key``: what decides its code.
    """
    m = np.array(matrix, dtype=np.float64)
    bound_spec, shadow_spec, corners = _bounds(bounds, center)
    spec = (list(param_spec)
            + [("center", mi.Point3f, center),
               ("to_world", mi.Transform4f, m.astype(np.float32)),
               ("to_local", mi.Transform4f, inverse(m).astype(np.float32)),
               ("inv_lipschitz", mi.Float, 1.0 / lipschitz)]
            + bound_spec + shadow_spec)
    values = opaque_values(spec)
    params = {name: values.pop(name) for name, _, _ in param_spec}
    bound, shadow = bounds_of(values)
    own, grad_children = None, ()
    if stacked is not None and sources:
        own = {n: v for n, v in sources.items() if not _CHILD_KEY.match(n)}
        grad_children = tuple(v for n, v in sources.items()
                              if _CHILD_KEY.match(n) and dr.grad_enabled(v))
    record = ShapeRecord(kind, distance, exact, params, distortion, values, bound, shadow, uv,
                         _host(spec), None if sources is None else dict(sources),
                         key + (bound[0],), tuple(spec), tuple(children), material, penumbra,
                         stacked, own, grad_children, gradient)
    world = [[sum(matrix[i][j] * p[j] for j in range(3)) + matrix[i][3] for i in range(3)]
             for p in corners]
    return record, world


def is_sdf_shape(shape):
    """Whether a Mitsuba shape is a mitsdf shape (it carries a ``ShapeRecord``)."""
    return isinstance(getattr(shape, "record", None), ShapeRecord)


def has_gradients(record):
    """Whether one of the record's sources has gradients enabled (False under
    ``dr.suspend_grad``).

    A composite traced as data (``record.stacked``) checks its own sources at each call and
    its children's when the record is made: at load and at each ``params.update()`` that
    touches a child (which makes a new record), Mitsuba's contract for edits, gradients
    enabled included. Checking 4096 children's 45,000 values (200,000 leaf arrays) took 60 ms
    per query (cProfile of one ``ray_intersect`` of 4096 metaballs, 2026-12-25)."""
    if record.own_sources is not None:
        watched = (*record.own_sources.values(), *record.grad_children)
        return bool(watched) and dr.grad_enabled(*watched)
    return bool(record.sources) and dr.grad_enabled(*record.sources.values())


def makers(record):
    """name -> (the sources it depends on, a function making it attached), for each kernel
    value ``attached`` can re-attach: the traversable values themselves, to_local (from
    to_world), the distortion's derived values and, prefixed, a composite's children's."""
    src = record.sources or {}
    make = {name: ((name,), lambda name=name: src[name]) for name in src}
    make["to_local"] = (("to_world",), lambda: src["to_world"].inverse())
    remap = ("remap_gamma", "remap_delta", "remap_epsilon")
    for name, fn in record.distortion.attached_values(src).items():
        make[name] = (remap if name.startswith("remap") else (name,), fn)
    if record.stacked is not None:
        make.update(record.stacked(makers))
    for i, child in enumerate(record.children):
        for name, (deps, fn) in makers(child).items():
            make[f"c{i}.{name}"] = (tuple(f"c{i}.{d}" for d in deps), fn)
    return make


def attached(record):
    """The record with its kernel values re-attached to ``record.sources`` (see the module
    docstring), or None where no source has gradients enabled (nor under
    ``dr.suspend_grad``): the primal path never makes one. Bounds stay detached (they only
    clip the detached march), and so do the Lipschitz factors (a child's conversion to its
    parent's units included: ``mitsdf.shapes.composite``). Within ``attached_once``, the
    one made there."""
    if not has_gradients(record):
        return None
    for made in reversed(_once):
        if id(record) in made:
            return made[id(record)][1]
    src = record.sources
    make = makers(record)

    def attach(values):
        out = {}
        for name, value in values.items():
            if name in make:
                deps, fn = make[name]
                if any(dr.grad_enabled(src[d]) for d in deps if d in src):
                    value = dr.replace_grad(value, type(value)(fn()))
            out[name] = value
        return out

    return replace(record, params=attach(record.params), values=attach(record.values))


_once = []     # attached_once's scopes: {id(record): (record, its attached record)}


@contextlib.contextmanager
def attached_once(records, mode, propagate=True):
    """Within it, ``attached(r)`` of each of ``records`` is one record made here, before the
    caller's loop: for derivative renders whose AD traversal runs inside a symbolic loop
    (``sdf_path``'s replay; ``mode`` its ``dr.ADMode``, nothing done for ``Primal``).

    Why: a value made inside the loop whose adjoint reads a gradient accumulated in the
    same traversal cannot be evaluated there ("remains dirty despite an attempt to evaluate
    it"): the stacked values of a wide union (``composite_tree``) are a concatenation, whose
    adjoint gathers what the children's gathers scatter-added (reverse mode), and whose
    derivative is gathered from (forward). Made outside, reverse mode's traversal is
    postponed to the loop's end where it reaches them (Dr.Jit's isolation of loops); forward
    mode may not cross their edges inside the loop (``ad_traverse`` refuses), so their
    derivatives are propagated here, first, and their edges cleared; or, ``propagate``
    False, by the caller (``warp.render_forward``: in its own traversal, then ``as_leaves``):
    a second traversal over edges a first one kept would count the derivative twice.
    Records made by an enclosing scope are that scope's. Yields the records made (or None)."""
    if mode == dr.ADMode.Primal or all(any(id(r) in m for m in _once) for r in records):
        yield None      # nothing to do, or made by an enclosing scope (warp.render_forward)
        return
    with dr.resume_grad():
        made = {id(r): (r, attached(r)) for r in records}
        if mode == dr.ADMode.Forward and propagate:
            values = attached_values(made)
            if values:
                dr.forward_to(*values, flags=dr.ADFlag.ClearEdges | dr.ADFlag.AllowNoGrad)
    _once.append(made)
    try:
        yield made
    finally:
        _once.pop()


def attached_values(made):
    """The values of ``attached_once``'s records that carry gradients."""
    return [v for _, a in made.values() if a is not None
            for v in (*a.params.values(), *a.values.values()) if dr.grad_enabled(v)]


def as_leaves(made):
    """``attached_once``'s records (``made``, in place) with each value that carries gradients
    replaced by a leaf holding its primal value and its forward derivative: for a caller that
    propagated the derivatives itself (``propagate`` False) in a traversal that keeps its
    edges, which a traversal inside a loop may not cross."""
    def leaf(v):
        if not dr.grad_enabled(v):
            return v
        out = type(v)(dr.detach(v))
        dr.enable_grad(out)
        dr.set_grad(out, dr.grad(v))
        return out

    with dr.resume_grad():
        for key, (r, a) in list(made.items()):
            if a is not None:
                made[key] = (r, replace(a, params={n: leaf(v) for n, v in a.params.items()},
                                        values={n: leaf(v) for n, v in a.values.items()}))


def widened(record, width):
    """The record with each attached value gathered to ``width`` lanes, once.

    A one-lane parameter read by wide lanes is broadcast, and reverse mode sums the wide
    gradient back with a reduction; Dr.Jit evaluates each reduction as a kernel of its own
    that recomputes everything the gradient depends on. With one such kernel per read (the
    distance at the hit and six more reads for the normal's derivative) and per parameter,
    a scene of two shapes compiled 18 kernels of ~5800 operations each (5 s of LLVM time).
    A gather instead has a scatter-add as its adjoint, a side effect that joins the others in
    one kernel."""
    idx = dr.zeros(mi.UInt32, width)

    def spread(v):
        return dr.gather(mi.Float, v, idx)

    def widen(value):
        # Only one-lane values are broadcast: an array of many values (sdf_grid's, a
        # composite's stacked children's) is read by gathers, whose adjoint is a scatter-add
        # already.
        if not dr.grad_enabled(value) or dr.width(value) != 1:
            return value
        if isinstance(value, mi.Transform4f):
            def mat(m):
                return mi.Matrix4f([[spread(m[i][j]) for j in range(4)] for i in range(4)])
            return mi.Transform4f(mat(value.matrix), mat(value.inverse_transpose))
        if isinstance(value, mi.Float):
            return spread(value)
        return type(value)(*[spread(c) for c in value])

    return replace(record, params={k: widen(v) for k, v in record.params.items()},
                   values={k: widen(v) for k, v in record.values.items()})


def _host(spec):
    """The kernel values as NumPy too, so that tables of many shapes are stacked without
    reading Dr.Jit arrays back (impossible inside a symbolic loop); a transform keeps its
    inverse transpose as well."""
    host = {}
    for name, kind, value in spec:
        if kind is mi.Transform4f:
            m = np.array(value, np.float64).reshape(4, 4)
            host[name] = (kind, np.stack([m, inverse(m).T]).astype(np.float32))
        else:
            host[name] = (kind, np.asarray(value, np.float32))
    return host


def bounds_of(values):
    """The clipping bound and the soft-shadow bound held in a record's ``values`` (also
    gathered ones: ``mitsdf.shapes.shape_table``)."""
    bound = _bound(values, "bound")
    return bound, (_bound(values, "shadow") if "shadow_lo" in values else bound)


def _bound(values, prefix):
    if f"{prefix}_lo" in values and f"{prefix}_normal" not in values:
        return ("box", values[f"{prefix}_lo"], values[f"{prefix}_hi"])
    return ("slab", values[f"{prefix}_normal"], values[f"{prefix}_lo"], values[f"{prefix}_hi"])


def _bounds(local_bounds, center):
    """Kernel specs of the clipping bound and the soft-shadow bound, and the box corners."""
    kind, *data = local_bounds
    c = list(center)
    if kind == "all":
        # Unbounded (a user's function without bounds, an infinite repetition on every
        # axis): a slab of infinite width, which the query and the broad phase trace for
        # every ray, as they do a distorted plane. The carrier marks the centre.
        bound = [("bound_normal", mi.Vector3f, [0.0, 1.0, 0.0]), ("bound_lo", mi.Float, -math.inf),
                 ("bound_hi", mi.Float, math.inf)]
        return bound, [], [c] * 8
    if kind == "box":
        lo, hi = data
        # Pad so that a ray enters the bounds clearly outside a surface that touches them.
        pad = BOUNDS_PAD * max(max(abs(v) for v in lo), max(abs(v) for v in hi))
        lo, hi = [v - pad for v in lo], [v + pad for v in hi]
        # Soft shadows see the shape from afar: outside a margin m its penumbra term
        # k h / t >= k m / t is 1 for t <= k m, so this box is exact out to that distance.
        m = 0.5 * math.sqrt(sum((b - a) ** 2 for a, b in zip(lo, hi)))
        bound = [("bound_lo", mi.Point3f, lo), ("bound_hi", mi.Point3f, hi)]
        shadow = [("shadow_lo", mi.Point3f, [v - m for v in lo]),
                  ("shadow_hi", mi.Point3f, [v + m for v in hi])]
        corners = [[(hi if (k >> i) & 1 else lo)[i] + c[i] for i in range(3)] for k in range(8)]
        return bound, shadow, corners
    n, lo, hi = data
    pad = BOUNDS_PAD * (abs(lo) + abs(hi)) + 1e-6
    lo, hi = lo - pad, hi + pad
    bound = [("bound_normal", mi.Vector3f, n), ("bound_lo", mi.Float, lo),
             ("bound_hi", mi.Float, hi)]
    # A plane casts no penumbra on rays that miss it: the shadow bound is the same slab.
    # An infinite plane has no finite box: the carrier marks its point nearest the centre.
    mid = 0.5 * (lo + hi)
    corners = [[ci + mid * ni for ci, ni in zip(c, n)]] * 8
    return bound, [], corners
