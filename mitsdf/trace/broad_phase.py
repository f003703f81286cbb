"""The broad phase: a bounding-volume hierarchy over the shapes' boxes, walked in Dr.Jit, so a
ray marches only the shapes whose bounds it meets, nearest subtree first.

Why a walk of our own, and this one. The walk visits every leaf whose box the ray segment
[0, t_max] overlaps, by testing each node's box and skipping the subtrees it misses: whether
a shape is marched depends only on its own box, never on which face of which box was found
first. (The previous walk asked Mitsuba's BVH over cube proxies for the next face and marched
a shape at its entry face; coplanar faces of equal, overlapping boxes hid one another, and
2% of rays into rows and lattices of overlapping spheres were wrong.) Overlapping, nested,
coincident and touching boxes, and rays starting inside several of them, are all the same
case here. A visited shape is traced by the same function as when every shape is traced on
its own (``shape_trace.trace``, clipped to its exact oriented bounds), so the broad phase
finds what the per-shape path finds.

The tree. Each shape's box (its clipping box, or its soft-shadow box) carried to the world by
``to_world`` is enclosed in an axis-aligned box, rounded outwards to float32 and padded by
``PAD`` (relative) so that float32 rounding of the node test never drops a shape whose exact
box the ray meets. The tree is built by median splits on the longest axis (NumPy, at load and
after edits), one shape per leaf, and stored *threaded*: nodes in depth-first order, each with
the index of the node after its subtree (``skip``), so that the walk needs no stack: at node
i, a box that is met leads to i + 1, one that is missed to skip[i]. Depth-first order fixes
which child comes first; eight layouts, one per octant of ray directions, put the child on the
ray's near side first, so that nearer shapes are marched first and shrink t_max early.

The arrays are NumPy and become Dr.Jit arrays at each walk (see ``mitsdf.shapes.shape_table`` on the
inputs' order); their sizes depend only on the number of shapes, so an edit compiles nothing.

Shapes bounded by slabs (distorted planes) have no box: the query traces them for every ray.

Hard and soft shadows outside symbolic code (``sdf_phong``'s, ``mitsdf.ray_test``'s and
``soft_shadow``'s; not inside ``sdf_path``'s loop, nor while a frozen function records) walk once
with the closed-form shapes tested in place and the marched shapes' visits written to a list,
then march the list packed, one pair per lane (``BroadPhase._deferred``: the same pairs, the
same traces). Measured
(256^2, ``sdf_phong`` hard shadows, 11 interleaved runs): 256 distorted spheres on a floor 38.3
against 70.7 ms, 64 of them 33.6 against 36.0; 64 spheres of which every fourth distorted
(``mitsdf_studies.speed_gaps``) 22.8 against 24.3 (25 runs), the analytic peer 14.5.
"""

import drjit as dr
import mitsuba as mi
import numpy as np

from mitsdf.platform.scopes import Scope
from mitsdf.shapes import bounds
from mitsdf.shapes.hierarchy import NO_SHAPE, node_boxes, split, threaded, threaded_walk
from mitsdf.trace import shape_trace



def world_box(record, lo_key, hi_key):
    """The world axis-aligned box (lo, hi), float64, around a record's oriented local box."""
    lo, hi, c = (record.host[k][1].astype(np.float64) for k in (lo_key, hi_key, "center"))
    m = record.host["to_world"][1][0].astype(np.float64)
    corners = np.array([[(hi if (k >> i) & 1 else lo)[i] for i in range(3)] for k in range(8)])
    world = (corners + c) @ m[:3, :3].T + m[:3, 3]
    return world.min(axis=0), world.max(axis=0)


# Visits of marched shapes that the shadow rays' walk may defer to a packed list, per ray on
# average (``BroadPhase._deferred``; 0: none, every march in the walk).
DEFER_PER_RAY = 4
# Within ``walks_in_place()`` no shadow test defers (``BroadPhase.deferred`` is empty): for
# derivative renders. The deferral evaluates what the test needs when it runs, and a
# derivative render's passes are lazy: RBIntegrator's primal pass, whose outputs ``sdf_phong``
# does not use, was evaluated for its shadow test alone (measured: a reverse-mode render of 64
# spheres, hard shadows, 128^2, 100-102 ms against 83 in place, the same gradient).
walks_in_place = Scope()


class Hierarchy:
    """The threaded tree over ``boxes`` ((lo, hi) per shape, float64, world), whose leaves
    hold ``indices`` (the shapes' global indices): eight layouts of 2n - 1 nodes each."""

    def __init__(self, boxes, indices):
        self.indices = np.asarray(indices, np.uint32)
        self.build(boxes)

    def build(self, boxes):
        lo32, hi32 = node_boxes(boxes)
        tree = split(lo32.astype(np.float64), hi32.astype(np.float64), np.arange(len(lo32)))
        layouts = {k: [] for k in ("lo", "hi", "shape", "skip")}
        self.size = 2 * len(lo32) - 1
        for octant in range(8):
            signs = [-1 if (octant >> a) & 1 else 1 for a in range(3)]
            out = threaded(tree, lo32, hi32, signs)
            base = octant * self.size
            layouts["lo"] += out["lo"]
            layouts["hi"] += out["hi"]
            layouts["skip"] += [base + s for s in out["skip"]]
            layouts["shape"] += [s if s == NO_SHAPE else int(self.indices[s])
                                 for s in out["shape"]]
        self.lo = np.array(layouts["lo"], np.float32)
        self.hi = np.array(layouts["hi"], np.float32)
        self.shape = np.array(layouts["shape"], np.uint32)
        self.skip = np.array(layouts["skip"], np.uint32)

    def walk(self, ray, t_max, visit, state, active):
        """Call ``visit(k, state, lanes)`` for each shape k (global index, per lane) whose box
        the ray meets within [0, t_max(state)], near subtrees first; ``visit`` returns the new
        state, and ``t_max`` may shrink as it does (a negative t_max ends the walk)."""
        octant = (mi.UInt32(dr.select(ray.d.x < 0, 1, 0)) | dr.select(ray.d.y < 0, 2, 0)
                  | dr.select(ray.d.z < 0, 4, 0))
        node = octant * self.size

        def met(node, b_lo, b_hi, state):
            t0, t1 = bounds.clip_box(ray.o, ray.d, b_lo, b_hi)
            return (t0 <= t1) & (t1 >= 0.0) & (t0 <= t_max(state))

        arrays = (mi.Point3f(*(mi.Float(self.lo[:, a]) for a in range(3))),
                  mi.Point3f(*(mi.Float(self.hi[:, a]) for a in range(3))),
                  mi.UInt32(self.shape), mi.UInt32(self.skip))
        return threaded_walk(arrays, node, node + self.size, met, visit, state, active,
                             lambda state: t_max(state) >= 0.0, "mitsdf.trace.broad_phase")


class BroadPhase:
    """Many shapes: ``table``'s families traced through bounding-volume hierarchies
    (``Hierarchy``) over their clipping boxes and, from the first soft shadow on, over their
    soft-shadow boxes."""

    def __init__(self, table):
        self.table = table
        self.slabs = [i for i, r in enumerate(table.records) if r.bound[0] == "slab"]
        self.boxed = [f for f, fam in enumerate(table.families) if fam.record.bound[0] == "box"]
        self._members = [i for i, r in enumerate(table.records) if r.bound[0] == "box"]
        self.tree = Hierarchy(self._boxes("bound"), self._members)
        self._shadow_tree = None

    def _boxes(self, prefix):
        return [world_box(self.table.records[i], f"{prefix}_lo", f"{prefix}_hi")
                for i in self._members]

    @property
    def shadow_tree(self):
        if self._shadow_tree is None:   # made on the first soft shadow only
            self._shadow_tree = Hierarchy(self._boxes("shadow"), self._members)
        return self._shadow_tree

    def refresh(self):
        """Follow edits of the shapes' records: new values in the same arrays' places, the
        trees rebuilt (of the same sizes). Returns False where an edit changed a shape's
        family (a new ``BroadPhase`` is needed)."""
        changed = self.table.refresh()
        if changed is None:
            return False
        if changed:
            self.tree.build(self._boxes("bound"))
            if self._shadow_tree is not None:
                self._shadow_tree.build(self._boxes("shadow"))
        return True

    def _records(self, k, lanes, families=None):
        """(lanes of the family, its record gathered at k) per family (default: the boxed)."""
        family_of, local_of = self.table.indices()
        fam = dr.gather(mi.UInt32, family_of, k, lanes)
        loc = dr.gather(mi.UInt32, local_of, k, lanes)
        for f in self.boxed if families is None else families:
            mine = lanes & (fam == f)
            yield mine, self.table.families[f].gather(loc, mine)

    def nearest(self, ray, settings, t_best, winner, steps, active):
        """The nearest hit over the table's shapes before ``t_best``: (t, winner, steps),
        ``winner`` a global index (unchanged where no shape is nearer)."""
        def march(k, rec, state, mine):
            t_best, winner, steps = state
            res = shape_trace.trace(rec, ray, settings, t_best, mine)
            closer = res.hit & (res.t < t_best)
            return (dr.select(closer, res.t, t_best), dr.select(closer, k, winner),
                    steps + res.steps)

        state = (t_best, winner, steps)
        for i in self.slabs:
            state = march(i, self.table.records[i], state, active)
        return self._walk(self.tree, ray, lambda s: s[0], march, state, active)

    def blocked(self, ray, settings, blocked, active):
        """Whether a shape of the table blocks ``ray`` within (0, ray.maxt). Outside symbolic
        code, the marched families' visits are deferred (``_deferred``)."""
        def march(k, rec, state, mine, ray=ray):
            blocked, = state
            return (blocked | shape_trace.trace(rec, ray, settings, ray.maxt,
                                                mine & ~blocked).hit,)

        state = (blocked,)
        for i in self.slabs:
            state = march(i, self.table.records[i], state, active)
        marched = self.deferred(settings)
        if marched:
            return self._deferred(self.tree, ray, march, state[0], active, marched,
                                  lambda b: dr.select(b, -1.0, ray.maxt), lambda b: ~b,
                                  lambda b, r, hit: dr.scatter(b, True, r, hit))
        return self._walk(self.tree, ray, lambda s: dr.select(s[0], -1.0, ray.maxt), march,
                          state, active)[0]

    def deferred(self, settings, soft=False):
        """The families whose visits ``blocked`` (``soft``: ``soft_shadow``) defers
        (``_deferred``): the marched ones, outside symbolic code and frozen functions (which
        cannot evaluate in between) and derivative renders (``walks_in_place``); empty: none."""
        if (DEFER_PER_RAY <= 0 or walks_in_place or dr.flag(dr.JitFlag.SymbolicScope)
                or dr.flag(dr.JitFlag.FreezingScope)):
            return []
        return [f for f in self.boxed if not self._closed(f, settings, soft)]

    def _closed(self, f, settings, soft=False):
        """Whether family f's shadow test is a closed form (``shape_trace.trace``, or its
        ``soft_shadow``'s penumbra)."""
        record = self.table.families[f].record
        return (record.penumbra if soft else record.exact) is not None and settings.closed_form

    def _deferred(self, tree, ray, march, value, active, marched, t_max, going, merge):
        """The walk of ``tree`` with the visits of the ``marched`` families written to a list of
        (ray, shape) pairs, marched afterwards in a kernel of their own, the pairs packed:
        ``blocked``'s and ``soft_shadow``'s, whose ``value`` (blocked; the penumbra factor) a
        shape's ``march(k, record, (value,), lanes)`` updates, in any order (an or, a min).
        ``t_max(value)`` and ``going(value)`` as in their walks; ``merge(value, r, new)``
        writes a pair's result into its ray r.

        Why: a march inside the walk runs, for its packet of lanes, as long as its longest
        lane; the shadow rays that meet a marched shape are few and scattered (64 spheres on
        a floor, every fourth distorted, 256^2: 10,619 marches of 8.3 steps among 65,536
        rays, beside 87,670 closed-form visits), so the packets marched mostly idle lanes.
        The result is the same: each pair is traced by the same ``march``, and the value does
        not depend on the order of the shapes. A pair is dropped where its ray's value is done
        (``going``); where the list is full (``DEFER_PER_RAY`` pairs per ray on average), the
        rays that lost a pair are walked again as before."""
        m = max(dr.width(ray.o), dr.width(ray.d), dr.width(ray.maxt), dr.width(ray.time),
                dr.width(ray.wavelengths), dr.width(active), dr.width(value))
        cap = max(1, int(DEFER_PER_RAY * m))
        count = dr.zeros(mi.UInt32, 1)
        pair_ray, pair_shape = dr.zeros(mi.UInt32, cap), dr.zeros(mi.UInt32, cap)
        lane = dr.arange(mi.UInt32, m)
        cap_v = dr.opaque(mi.UInt32, cap)    # not a literal: one kernel for any film size
        closed = [f for f in self.boxed if f not in marched]
        family_of, _ = self.table.indices()

        def visit(k, state, lanes):
            value, lost = state
            fam = dr.gather(mi.UInt32, family_of, k, lanes)
            want = dr.zeros(mi.Bool, 1)
            for f in marched:
                want |= fam == f
            want &= lanes & going(value)
            slot = dr.scatter_inc(count, mi.UInt32(0), want)
            kept = want & (slot < cap_v)
            dr.scatter(pair_ray, lane, slot, kept)
            dr.scatter(pair_shape, k, slot, kept)
            for mine, rec in self._records(k, lanes, closed):
                value, = march(k, rec, (value,), mine)
            return value, lost | (want & ~kept)

        value, lost = tree.walk(ray, lambda s: t_max(s[0]), visit,
                                (type(value)(value), dr.zeros(mi.Bool, m)), active)
        value = value | dr.zeros(mi.Bool, m) if isinstance(value, mi.Bool) else \
            value + dr.zeros(mi.Float, m)
        # The rays too, in the same kernel: gathered below, an unevaluated one would be
        # evaluated on its own, component by component, each recomputing what it depends on.
        dr.eval(value, lost, count, pair_ray, pair_shape, ray.o, ray.d, ray.maxt, ray.time)
        total = int(count[0])
        n = min(total, cap)
        if n:
            j = dr.arange(mi.UInt32, n)
            r = dr.gather(mi.UInt32, pair_ray, j)
            k = dr.gather(mi.UInt32, pair_shape, j)
            on = going(dr.gather(type(value), value, r))

            def at(v):
                return v if dr.width(v) == 1 else dr.gather(type(v), v, r)

            ray_r = mi.Ray3f(at(ray.o), at(ray.d), at(mi.Float(ray.maxt)),
                             at(mi.Float(ray.time)), at(ray.wavelengths))
            new = dr.zeros(mi.Bool, n) if isinstance(value, mi.Bool) else dr.full(mi.Float, 1.0, n)
            for mine, rec in self._records(k, on, marched):
                new, = march(k, rec, (new,), mine, ray_r)
            merge(value, r, new)
        if total > cap:
            value = self._walk(tree, ray, lambda s: t_max(s[0]), march, (value,),
                               active & lost & going(value))[0]
        return value

    def soft_shadow(self, ray, k_sharp, max_steps, settings, factor, active):
        """The darkest penumbra factor of the table's shapes along ``ray`` (0: blocked).
        Outside symbolic code, the marched families' visits are deferred (``_deferred``)."""
        def march(k, rec, state, mine, ray=ray):
            factor, = state
            f, _ = shape_trace.soft_shadow(rec, ray, ray.maxt, k_sharp, max_steps, settings,
                                           mine & (factor > 0))
            return (dr.minimum(factor, f),)

        state = (factor,)
        for i in self.slabs:
            state = march(i, self.table.records[i], state, active)
        marched = self.deferred(settings, soft=True)
        if marched:
            return self._deferred(
                self.shadow_tree, ray, march, state[0], active, marched,
                lambda f: dr.select(f > 0, ray.maxt, -1.0), lambda f: f > 0,
                lambda f, r, new: dr.scatter_reduce(dr.ReduceOp.Min, f, new, r))
        return self._walk(self.shadow_tree, ray, lambda s: dr.select(s[0] > 0, ray.maxt, -1.0),
                          march, state, active)[0]

    def _walk(self, tree, ray, t_max, march, state, active):
        """``tree.walk`` with ``march(k, record, state, lanes)`` called per family on the
        lanes whose visited shape k belongs to it."""
        def visit(k, state, lanes):
            for mine, rec in self._records(k, lanes):
                state = march(k, rec, state, mine)
            return state
        return tree.walk(ray, t_max, visit, state, active)

    def geometry(self, winner, hit, fill, geometry):
        """``geometry`` (normal, uv, dp_du, dp_dv) where ``hit``, computed by
        ``fill(record, geometry)`` per family on the lanes its shapes won."""
        for mine, rec in self._records(winner, hit, range(len(self.table.families))):
            geometry = fill(mine, rec, geometry)
        return geometry
