"""sdf_union, sdf_intersection, sdf_difference: composites of nested SDF shapes (CSG).

================ ======= ===========================================================
``smoothness``   float   k >= 0: Quilez's quadratic polynomial smooth blend of width k
                         (0: hard, no blend in the kernel)
(nested shapes)  shape   the children: any number >= 1 of mitsdf shapes (primitives,
                         ``register_sdf`` shapes, other composites), in document order
``bsdf``         nested  optional: one material for the whole composite
================ ======= ===========================================================

Plus the parameters every SDF shape takes (``center``, ``to_world``, the distortion, the remap
and the modifiers; see ``sdf_shape``), acting on the composite as a whole. Each child keeps its
own ``to_world``, ``center``, distortion, remap and modifiers, which place it in the
composite's frame (the composite's q, after its own modifiers and distortion).

- ``sdf_union``: smin(a, b) = min(a, b) - h^2 / (4 k), h = max(k - abs(a - b), 0);
- ``sdf_intersection``: -smin(-a, -b);
- ``sdf_difference``: the first child minus all the others, -smin(-a, b);

folded left over the children. A child's distance is converted into the composite's units by
its Lipschitz factor and its transform's smallest scale (``mitsdf.shapes.composite``), so the fold
is a safe 1-Lipschitz bound. Bounds: a union's box is the union of its children's, an
intersection's their overlap, a difference's its first child's, padded by k / 4. A composite
is one shape: its children are not rendered on their own, and it joins the broad phase as any
shape (composites of the same structure are one family). A union of 64 children or more is
traced as data (``mitsdf.shapes.composite_tree``): the kernel does not grow with the number of
children, per-cell lists and a hierarchy over their boxes skip those that cannot change the
value (exactly: the fold stays the left fold in document order, so list many children in a
spatially coherent order), and children sharing a BSDF (``<ref>``) call it once. Gradients
enabled on its children take effect at ``params.update()``.

Materials and uv: with a nested ``bsdf`` the composite has that material everywhere. Without,
each hit takes the BSDF of the child whose own surface is nearest the hit point (smallest
abs(distance)), a child without a ``bsdf`` being diffuse as any shape, a composite child
without one deciding by its own nearest child; uv, dp_du and dp_dv are that child's
parameterisation. This works for any Mitsuba BSDF, under ``sdf_path`` and ``sdf_phong``:
the composite's BSDF is then a selector (``NearestChildBSDF``) that evaluates the children at
the hit and calls the nearest one's BSDF.

``mi.traverse``: the composite's own keys (``smoothness``, ``center``, ``to_world``, ...)
and, below ``child0``, ``child1``, ... (document order), each child's keys:
``blob.child0.radius``, ``blob.child1.child0.half_extents``. All are differentiable (the
children's BSDFs' too). Refused at load: no children, a child that is not an SDF shape (e.g.
Mitsuba's ``sphere``), ``smoothness`` < 0 or NaN, an intersection whose children's boxes do not
overlap.

.. code-block:: xml

    <shape type="sdf_union">
        <float name="smoothness" value="0.3"/>
        <shape type="sdf_sphere">
            <float name="radius" value="0.6"/>
            <bsdf type="diffuse"/>
        </shape>
        <shape type="sdf_box">
            <point name="center" value="0.5, 0, 0"/>
            <vector name="half_extents" value="0.4, 0.4, 0.4"/>
        </shape>
    </shape>
"""

import weakref

import drjit as dr
import mitsuba as mi

from mitsdf.platform import kernel_data
from mitsdf.platform.props import fail
from mitsdf.plugins.sdf_shape import SDFShape
from mitsdf.shapes import composite_tree
from mitsdf.shapes.composite import CompositeCore
from mitsdf.shapes.model import Core, Param
from mitsdf.shapes.shape_record import is_sdf_shape
from mitsdf.trace.dispatch import _dispatch


class NearestChildBSDF(mi.BSDF):
    """The material of a composite without a BSDF of its own: each call evaluates the
    composite's children at the hit point (``record.material``) and calls the BSDF of the
    nearest child's material leaf. Made by the composite, not a plugin."""

    def __init__(self, props, leaves=()):
        super().__init__(props)
        self.leaves = list(leaves)
        self.owner = None
        flags = 0
        for b in self.leaves:
            flags |= int(b.flags())
        self.m_flags = flags
        self.m_components = [flags]
        # Leaves sharing one BSDF (a <ref>, many children of one colour) call it once: the
        # kernel traces each distinct BSDF, not each child's.
        ids = kernel_data.registry_ids(mi.BSDFPtr, self.leaves) if self.leaves else []
        first = {}
        for i, key in enumerate(ids):
            first.setdefault(key, i)
        self.distinct = [self.leaves[i] for i in first.values()]
        slot = {key: s for s, key in enumerate(first)}
        self.slots = None if len(self.distinct) == len(self.leaves) else [slot[k] for k in ids]

    def _leaf(self, si, active):
        record = self.owner().record
        v = record.values
        q = v["to_local"] @ mi.Point3f(dr.detach(si.p)) - v["center"]
        leaf = dr.select(active, record.material(mi.Vector3f(q), record.params), 0)
        if self.slots is None:
            return leaf
        return kernel_data.gather(mi.UInt32, self.slots, leaf, active)

    def _call(self, name, args, active):
        active = mi.Bool(active)
        targets = [getattr(b, name) for b in self.distinct]
        return _dispatch(targets, self._leaf(args[1] if name not in (
            "eval_diffuse_reflectance", "eval_null_transmission") else args[0], active),
            args, active)

    def sample(self, ctx, si, sample1, sample2, active=True):
        return self._call("sample", (ctx, si, sample1, sample2), active)

    def eval(self, ctx, si, wo, active=True):
        return self._call("eval", (ctx, si, wo), active)

    def pdf(self, ctx, si, wo, active=True):
        return self._call("pdf", (ctx, si, wo), active)

    def eval_pdf(self, ctx, si, wo, active=True):
        return self._call("eval_pdf", (ctx, si, wo), active)

    def eval_diffuse_reflectance(self, si, active=True):
        return self._call("eval_diffuse_reflectance", (si,), active)

    def eval_null_transmission(self, si, active=True):
        return self._call("eval_null_transmission", (si,), active)

    def traverse(self, cb):
        pass    # the leaves are traversed under the children's keys

    def to_string(self):
        return f"NearestChildBSDF[{len(self.leaves)} leaves, {len(self.distinct)} BSDFs]"


class SDFComposite(SDFShape):
    """The base of the three composite plugins; ``OPERATOR`` names the fold."""

    PARAMS = (Param("smoothness", "float", 0.0),)
    OPERATOR = None

    def __init__(self, props):
        plugin = props.plugin_name()
        self.plugin = plugin
        self.children, own_bsdf = [], False
        for name in props.keys():
            obj = props.get(name)
            if isinstance(obj, mi.Shape):
                if not is_sdf_shape(obj):
                    fail(plugin, name, f"(a nested shape) must be an SDF shape (got "
                         f"{obj.class_name()}): a composite's children are mitsdf shapes")
                self.children.append(obj)
                props.mark_queried(name)
            elif isinstance(obj, mi.BSDF):
                own_bsdf = True
        if not self.children:
            fail(plugin, "children", "are missing: a composite needs at least one nested "
                 "SDF shape")
        self.selector = None
        self._tree_uid = composite_tree.new_uid()
        if not own_bsdf:
            self.selector = NearestChildBSDF(mi.Properties(), [
                leaf for c in self.children for leaf in _leaves(c)])
            props["_mitsdf_nearest_child_bsdf"] = self.selector
        super().__init__(props)
        if self.selector is not None:
            self.selector.owner = weakref.ref(self)

    def validate(self, values):
        if not values["smoothness"] >= 0.0:
            fail(self.plugin, "smoothness", f"must be >= 0 (got {values['smoothness']})")

    def core(self, values, distortion, modifiers):
        k = values["smoothness"]
        smooth = k > 0.0 or dr.grad_enabled(self.params["smoothness"])
        records = [c.record for c in self.children]
        leaves = [len(_leaves(c)) for c in self.children]
        with_uv = any(r.uv is not None for r in records)
        tree = composite_tree.applies(self.OPERATOR, records)
        cc = (composite_tree.TreeCore(records, k, smooth, leaves, with_uv, self._tree_uid)
              if tree else CompositeCore(self.OPERATOR, records, k, smooth, leaves, with_uv))
        bounds = cc.bounds(sum(float(modifiers.values[n]) for n in ("round", "onion")
                               if modifiers.on[n]))
        if bounds is None:
            fail(self.plugin, "children", "do not overlap: the intersection of their boxes "
                 "is empty")
        return Core(key=(type(self),) + cc.key(), distance=cc.distance, spec=cc.spec(),
                    bounds=bounds, lipschitz=1.0, uv=cc.uv if cc.with_uv else None,
                    children=() if tree else records, stacked=cc.makers if tree else None,
                    material=cc.material if self.selector is not None else None)

    def _sources(self):
        out = dict(self.params)
        for i, c in enumerate(self.children):
            out.update({f"c{i}.{k}": v for k, v in c.record.sources.items()})
        return out

    def traverse(self, cb):
        super().traverse(cb)
        if self._carrier_view:
            return
        for i, c in enumerate(self.children):
            cb.put(f"child{i}", c, mi.ParamFlags.Differentiable)

    def parameters_changed(self, keys=[]):
        if not self._carrier_view and any(k.startswith("child") for k in keys):
            keys = list(keys) + ["smoothness"]     # a child changed: a new record
        return super().parameters_changed(keys)

    def to_string(self):
        return (f"{type(self).__name__}[{len(self.children)} children, "
                f"smoothness={self._applied['smoothness']}]")


def _leaves(shape):
    """The BSDFs of a child's material leaves: its own, or a composite child's leaves."""
    selector = getattr(shape, "selector", None)
    return selector.leaves if selector is not None else [shape.bsdf()]


class SDFUnion(SDFComposite):
    __doc__ = __doc__
    OPERATOR = "union"


class SDFIntersection(SDFComposite):
    __doc__ = __doc__
    OPERATOR = "intersection"


class SDFDifference(SDFComposite):
    __doc__ = __doc__
    OPERATOR = "difference"


mi.register_shape("sdf_union", SDFUnion)
mi.register_shape("sdf_intersection", SDFIntersection)
mi.register_shape("sdf_difference", SDFDifference)
