"""A union of many children as data: children of one kind share one compiled path, their values
gathered by index, and a hierarchy over their boxes skips the children that cannot change the
value (``mitsdf.shapes.composite`` keeps the unrolled fold for a handful of children).

**Which composites.** Unions (hard and smooth) of at least ``WIDE_MIN`` children, every child
bounded by a box and without array parameters (an ``sdf_grid`` child keeps the unrolled
fold). Intersections: a child can change an intersection where its value is *larger* than the
others', and a box bounds a child's value from below only, so nothing can be skipped: they
keep the unrolled fold. Differences: their fold acc_j = -smin(-acc_{j-1}, v_j) is, in u = -acc,
the smooth union u_j = smin(u_{j-1}, v_j) of the subtracted children started at u_1 = -v_1, so
the same argument holds; it is not built, and they keep the unrolled fold too.

**Groups.** Children with the same record key and parameter names (same plugin, structure,
modifiers) are one group: each of their kernel values is one Float array (``g{g}.{name}``,
the flattened values of its members in document order, a transform as its matrix and its
inverse transpose), gathered at the child's index within the group. The kernel traces each
group's distance once, so its size and compile time do not depend on the number of children.

**The lower bound.** A child's value v_i = f_i s_i / L_i (``mitsdf.shapes.composite``) outside the
image of its box at a parent distance D is at least lambda_i D, lambda_i = s_i / (L_i
sigma_max_i) (the premise of ``composite._child_box``: outside its own box a child's field is
at least the local distance to that box). So for a node of the hierarchy, whose box holds its
children's boxes, every child below it has v_i >= lambda D(x, node box) where D > 0, lambda
the smallest of theirs (rounded down). Inside a box (D = 0) nothing is known.

**Exactness of the smooth fold.** The fold is a left fold in document order, acc_j =
smin(acc_{j-1}, v_j), and smin(a, b) = a exactly when b - a >= k (h = max(k - |a - b|, 0) is 0,
also in float32: rounding is monotone, so fl(b - a) >= k when b - a >= k). So child j can be
skipped, exactly, where v_j >= acc_{j-1} + k, and a run of such children leaves acc as it is:
the hierarchy of a smooth union is over *document order* (contiguous halves, walked left to
right) and a subtree is skipped where its lower bound is >= the running acc + k.

No margin relative to the smallest value m is exact by itself. The quadratic smooth minimum
is not associative, and far children *before* a near one change the value: 100 children at
m + 2k accumulate to m + 1.04k, which blends with a child at m + 1.5k into m + 0.97k, and that
with m into m - 0.0003k, where the fold without the run gives exactly m
(``tests/test_composite_tree.py``, "far run, near last"); widening the margin does not help,
as a chain of children a little less than k apart in document order carries the difference down
to m, shrinking but never vanishing.

A window made exact by a certificate. Walking from acc = +inf skips nothing until acc is small,
so the walk first takes an upper bound U of m (the smallest value over the subtree of at most
``BUCKET`` children that a greedy descent of the tree reaches) and folds only the children
below T = U + b k (b in ``BANDS``), skipping subtrees whose bound is >= min(T, hi + k): hi is
the fold of the visited children. Beside hi it carries lo, a lower bound of the full fold: a
run of unvisited children (each >= T) takes any acc to at least min(acc, T - k) (the fold of
anything with values >= T never goes below T - k: smin(T - k, T) = T - k and smin is monotone),
so before each visited child lo <- min(lo, T - k), then lo <- smin(lo, v), and once more at the
end. The full fold lies in [lo, hi] (removing children only raises a fold). Where lo == hi, the
full fold is hi, exactly; the two meet when a visited child collapses both (v <= lo - k: both
become v, bit for bit), and after that the unvisited children cannot change it (acc <= T - 2k).
Where they do not meet, the next band, and last the walk without a window (T = inf, where lo
and hi are the same fold), are taken on those lanes. On 200,000 points in and around 4096
metaballs, the band 4k certified 93.4% and the band 16k the rest. The float32 margin: a subtree
is skipped where lambda D > bound + 1e-5 (1 + |x| + |bound|), which covers the rounding of the
child's own value.

**Cell lists first.** The certificate holds for any T as long as every unvisited child is
>= T. A uniform grid over the union's box (cells of ``CELL`` times the children's median box
extent, ``mitsdf.shapes.cell_lists``) holds per cell, in document order, the children whose
lower bound over the cell is <= t = m(c) + h + ``CELL_BAND`` k (m(c) the smallest value at the
cell's centre, h half the cell's diagonal: each child is 1-Lipschitz in the parent's units, so
m + h bounds the smallest value in the cell). A child not listed is > t anywhere in the cell, so
the first walk is over x's cell list alone with T = t, certified as above; the lanes it does not
certify (and points outside the grid, or in a cell whose list exceeded ``cell_lists.CAP``) take
the hierarchy's windows. A list holds the children near the cell, where the walk of the whole
tree tested boxes from the root down: at 4096 metaballs (blend scaled to the radius) 3.6
children evaluated and 9.2 boxes tested per point near the surface, against 22.7 and 209
before, and the same as at 64 (2.9 and 7.2) (``metaballs_bench --visits``). The lists are found
on the device by the same threaded walk (one lane per cell), at load and at each edit (0.15 s
at 4096 children).

A hard union (k = 0) is min: any order, so its hierarchy is spatial (median splits on the
longest axis, as the broad phase's) and a subtree is skipped where lambda D > min(U, best).

Cost: exact in document order means that a smooth union is as fast as its order is coherent in
space. Children listed in a spatially coherent order (``mitsdf_studies.metaballs_bench`` sorts
its spheres along a Morton curve) keep the tree's boxes small; a random order makes every
inner box the whole cloud (measured in ``docs/bench/metaballs.md``).

**Materials and uv.** The nearest child (smallest |v_i|, the first in document order among
equals, as the unrolled composite) is found by a walk of x's cell list, exact where the best
|v| found is <= the cell's t (a child not listed is > t), else of the same tree skipping where
lambda D > the best |v|; its uv, dp_du and dp_dv and material leaf are then evaluated for that child
alone.

**Gradients.** Dr.Jit cannot differentiate a symbolic loop in reverse mode, so the walks are
detached and carry the derivatives they need: the spatial gradient G of the fold (each
visited child's gradient by AD inside the loop body, folded by the chain rule of smin:
dF/dacc = 1/2 - (acc - v)/(2k), dF/dv = 1 - dF/dacc inside the blend, 1 or 0 outside), dF/dk
where the smoothness has gradients, and, where a child's values are attached, ``SLOTS`` blend
slots: the children since the last collapse that blended into the fold, with their weights
dF/dv_i (a collapse, dF/dacc = 0, zeroes the earlier ones; a ninth shifts the oldest out, the
one gradient term that is then dropped). The value is ``replace_grad(F, dot(G, q) + sum_slots
w_i v_i(q; attached params) + w_k k)``: first-order exact in q and in every attached parameter,
forward and reverse, the kernel's size independent of N and of how many children have
gradients. Children's ``mi.traverse`` keys are unchanged (``<id>.child{i}.<name>``).
"""

import itertools

import drjit as dr
import mitsuba as mi
import numpy as np

from mitsdf.platform import kernel_data
from mitsdf.shapes import cell_lists
from mitsdf.shapes.composite import smin
from mitsdf.shapes.hierarchy import NO_SHAPE, node_boxes, split, threaded, threaded_walk

WIDE_MIN = 64          # from this many children on, a union is traced as data (metaballs.md)
TOL = 1e-5             # the float32 margin of a skip (see the module docstring)
SLOTS = 8              # children a gradient follows per point (module docstring)
BUCKET = 8             # children of the subtree that gives the walks' start U
BANDS = (4.0, 16.0)    # the smooth walks' windows, in units of k (measured)
CELL = 0.5             # the cell lists' cell side, in the children's median box extent
CELL_BAND = 2.0        # a cell's window above its bound of the smallest value, in k
_uids = itertools.count()


def applies(op, records):
    """Whether the composite of ``records`` is traced as data (module docstring)."""
    if op != "union" or len(records) < WIDE_MIN:
        return False
    return all(r.bound[0] == "box" and not any(
        r.host[n][0] is mi.Float and np.ndim(r.host[n][1]) >= 1 for n in r.params)
        for r in records)


def _group_key(r):
    return (r.kind, r.key, tuple(r.params))


def _in_order(lo, hi, items):
    """A tree over ``items`` keeping their order: contiguous halves (``hierarchy.split``'s form)."""
    if len(items) == 1:
        return int(items[0])
    half = len(items) // 2
    return 0, _in_order(lo, hi, items[:half]), _in_order(lo, hi, items[half:])


def child_boxes(records):
    """Each child's box in the parent's frame (float64 lo, hi (n, 3)) and its lambda_i (n,)."""
    lo = np.stack([r.host["bound_lo"][1] for r in records]).astype(np.float64)
    hi = np.stack([r.host["bound_hi"][1] for r in records]).astype(np.float64)
    c = np.stack([r.host["center"][1] for r in records]).astype(np.float64)
    m = np.stack([r.host["to_world"][1][0] for r in records]).astype(np.float64)
    inv_l = np.array([float(r.host["inv_lipschitz"][1]) for r in records])
    bits = (np.arange(8)[:, None] >> np.arange(3)[None, :]) & 1          # (8, 3)
    corners = np.where(bits[None], hi[:, None], lo[:, None]) + c[:, None]  # (n, 8, 3)
    world = np.einsum("nij,nkj->nki", m[:, :3, :3], corners) + m[:, None, :3, 3]
    sv = np.linalg.svd(m[:, :3, :3], compute_uv=False)
    return world.min(axis=1), world.max(axis=1), sv.min(axis=1) * inv_l, sv, inv_l


def _flatten(kind, value):
    """A kernel value's host data as float32, flat (a transform: matrix, inverse transpose)."""
    return np.asarray(value, np.float32).ravel()


def _gather(kind, flat, index, active=True):
    if kind is mi.Transform4f:
        t = mi.Transform4f()
        t.matrix = dr.gather(mi.Matrix4f, flat, 2 * index, active)
        t.inverse_transpose = dr.gather(mi.Matrix4f, flat, 2 * index + 1, active)
        return t
    return dr.gather(kind, flat, index, active)


def _components(kind, value):
    """A one-lane attached value as a list of Floats, in ``_flatten``'s order."""
    if kind is mi.Transform4f:
        return ([value.matrix[i][j] for i in range(4) for j in range(4)]
                + [value.inverse_transpose[i][j] for i in range(4) for j in range(4)])
    if kind is mi.Float:
        return [value]
    return [value[i] for i in range(3)]


def _box_distance(x, lo, hi):
    return dr.norm(dr.maximum(dr.maximum(lo - x, x - hi), 0.0))


class TreeCore:
    """The union of ``records`` as data (module docstring); the interface of
    ``composite.CompositeCore`` (key, spec, bounds, distance, material, uv)."""

    def __init__(self, records, k, smooth, leaves, with_uv, uid):
        self.records, self.k, self.smooth, self.with_uv = list(records), float(k), smooth, with_uv
        self.uid = uid
        n = len(self.records)
        groups = {}
        for i, r in enumerate(self.records):
            groups.setdefault(_group_key(r), []).append(i)
        self.groups = list(groups.values())
        self.group_of = np.zeros(n, np.uint32)
        self.local_of = np.zeros(n, np.uint32)
        for g, members in enumerate(self.groups):
            self.group_of[members] = g
            self.local_of[members] = np.arange(len(members))
        self.first = [self.records[m[0]] for m in self.groups]
        self.names = [tuple(r.params) + ("center", "to_local", "to_world") for r in self.first]
        self.kinds = [{name: r.host[name][0] for name in names}
                      for r, names in zip(self.first, self.names)]
        self.offsets = np.concatenate([[0], np.cumsum(leaves)[:-1]]).astype(np.uint32)
        lo, hi, unit, sv, _ = child_boxes(self.records)
        self.unit = unit
        lam = (unit / sv.max(axis=1)) * (1.0 - 1e-6)
        lo32, hi32 = node_boxes(list(zip(lo, hi)))
        build = _in_order if smooth else split
        out = threaded(build(lo32.astype(np.float64), hi32.astype(np.float64), np.arange(n)),
                       lo32, hi32)
        self.t_lo = np.array(out["lo"], np.float32).ravel()
        self.t_hi = np.array(out["hi"], np.float32).ravel()
        self.t_leaf = np.array(out["shape"], np.uint32)
        self.t_skip = np.array(out["skip"], np.uint32)
        # lambda per node: the smallest over its subtree (children after their parent).
        node_lam = np.where(self.t_leaf != NO_SHAPE,
                            lam[np.minimum(self.t_leaf, n - 1)], np.inf).astype(np.float64)
        for i in range(len(node_lam) - 1, -1, -1):
            if self.t_leaf[i] == NO_SHAPE:
                node_lam[i] = min(node_lam[i + 1], node_lam[self.t_skip[i + 1]])
        self.t_lam = node_lam.astype(np.float32)
        # The kernels' arrays, made once here (each call made them anew from NumPy: 14 ms
        # of copies per query at 4096 children), before any of a frame's own values.
        f = kernel_data.from_numpy
        self.data = {"tree": (f(mi.Float, self.t_lo), f(mi.Float, self.t_hi),
                              f(mi.UInt32, self.t_leaf), f(mi.UInt32, self.t_skip),
                              f(mi.Float, self.t_lam)),
                     "group_of": f(mi.UInt32, self.group_of),
                     "local_of": f(mi.UInt32, self.local_of),
                     "offsets": f(mi.UInt32, self.offsets),
                     # opaque: a literal node count would make a kernel per tree size
                     "end": dr.opaque(mi.UInt32, len(self.t_leaf))}
        self.cells = self._cell_lists(lo32, hi32) if smooth else None
        if self.cells is not None:
            self.data.update({"c_lo": f(mi.Float, lo32.ravel()), "c_hi": f(mi.Float, hi32.ravel()),
                              "c_lam": f(mi.Float, lam.astype(np.float32))})
            self.data.update({name: f(mi.UInt32 if name in ("items", "start", "count")
                                      else mi.Float, value)
                              for name, value in self.cells.items()})

    def _cell_lists(self, lo32, hi32):
        """The cell lists of the smooth walk (module docstring): thresholds t = (the
        smallest value at the cell's centre) + (half its diagonal) + CELL_BAND k, an upper
        bound of the smallest value in the cell (each child is 1-Lipschitz in the parent's
        units) plus the window."""
        lo, hi = lo32.astype(np.float64), hi32.astype(np.float64)
        extent = np.median((hi - lo).max(axis=1))
        _, b_lo, b_hi = self.bounds()     # the box the tracer evaluates the union in
        origin, side, dims = cell_lists.grid(b_lo, b_hi, CELL * extent)
        m = self._smallest(cell_lists.centres(origin, side, dims))
        t = m + 0.5 * np.sqrt(3.0) * side + CELL_BAND * self.k
        start, count, items = cell_lists.build(self._tree(), origin, side, dims, t)
        grid = np.concatenate([origin, [1.0 / side], dims]).astype(np.float32)
        return {"grid": grid, "start": start, "count": count, "items": items,
                "t": np.where(count > 0, t, 0.0).astype(np.float32)}

    def _smallest(self, points):
        """The smallest child value at ``points`` (NumPy (M, 3)), by the hard walk from the
        bucket's bound, as ``distance`` takes a hard union (from +inf it walked the document
        order's prefix: 0.77 s at 4096 children's 175,616 cells, 0.23 s so)."""
        Pd = {name: kernel_data.from_numpy(mi.Float, np.asarray(v, np.float32).ravel())
              for name, _, v in self.spec() if name != "smoothness"}
        tree = self._tree()
        with dr.suspend_grad():
            x = mi.Vector3f(*(kernel_data.from_numpy(mi.Float, points[:, a].astype(np.float32))
                              for a in range(3)))
            v = self._fold(x, Pd, tree, self._upper(x, Pd, tree), None, False, [], False)[0]
            return v.numpy().astype(np.float64)

    # ---- what the record is made of ------------------------------------------------------
    def key(self):
        # One family per composite (its arrays are read whole: shape_table.Family.of).
        return ("tree", self.smooth, tuple(_group_key(r) for r in self.first), self.with_uv,
                self.uid)

    def spec(self):
        out = [("smoothness", mi.Float, self.k)] if self.smooth else []
        for g, members in enumerate(self.groups):
            for name in self.names[g]:
                kind = self.kinds[g][name]
                data = np.concatenate([_flatten(kind, self.records[i].host[name][1])
                                       for i in members])
                out.append((f"g{g}.{name}", mi.Float, data))
            out.append((f"g{g}.unit", mi.Float, self.unit[members].astype(np.float32)))
        return out

    def makers(self, child_makers):
        """name -> (the sources it depends on, a function making it attached) of the stacked
        values (``shape_record.makers``): the members' values concatenated, the attached
        ones in place."""
        out = {}
        for g, members in enumerate(self.groups):
            for name in self.names[g]:
                kind = self.kinds[g][name]
                per = []
                for j, i in enumerate(members):
                    made = child_makers(self.records[i]).get(name)
                    if made is not None:
                        per.append((j, i, made))
                deps = tuple(f"c{i}.{d}" for _, i, (ds, _) in per for d in ds)
                out[f"g{g}.{name}"] = (deps, self._stacked(g, name, kind, per))
        return out

    def _stacked(self, g, name, kind, per):
        def make():
            # One concatenation of the members' values, the attached ones as their own
            # (width-1) variables and each run of detached ones as one constant array. A
            # select per attached component over the whole array made the AD graph and the
            # kernel grow as (attached members) x N: 128 spheres' radii took 13 s in reverse
            # mode, 64 spheres with every parameter over 5 minutes.
            members = self.groups[g]
            made = {}
            for j, i, (deps, fn) in per:
                src = self.records[i].sources or {}
                if any(dr.grad_enabled(src[d]) for d in deps if d in src):
                    made[j] = fn
            host = [_flatten(kind, self.records[i].host[name][1]) for i in members]
            if not made:
                return kernel_data.from_numpy(mi.Float, np.concatenate(host))
            pieces, run = [], []
            for j in range(len(members)):
                if j not in made:
                    run.append(host[j])
                    continue
                if run:
                    pieces.append(kernel_data.from_numpy(mi.Float, np.concatenate(run)))
                    run = []
                pieces += [mi.Float(v) for v in _components(kind, kind(made[j]()))]
            if run:
                pieces.append(kernel_data.from_numpy(mi.Float, np.concatenate(run)))
            return dr.concat(pieces) if len(pieces) > 1 else pieces[0]
        return make

    def bounds(self, value_pad=0.0):
        """The union of the children's boxes grown as ``composite._child_box`` grows them."""
        lo, hi, unit, sv, _ = child_boxes(self.records)
        grow = ((0.25 * self.k + value_pad) * sv.max(axis=1) / unit)[:, None]
        lo, hi = lo - grow, hi + grow
        return "box", [float(v) for v in lo.min(axis=0)], [float(v) for v in hi.max(axis=0)]

    # ---- the kernel ----------------------------------------------------------------------
    def _tree(self):
        return self.data["tree"]

    def _child(self, g, x, P, loc, on):
        """Child ``loc`` of group g at the parent point x: (value, local point, params)."""
        kinds = self.kinds[g]
        sub = {n: _gather(kinds[n], P[f"g{g}.{n}"], loc, on) for n in self.names[g][:-3]}
        to_local = _gather(mi.Transform4f, P[f"g{g}.to_local"], loc, on)
        center = _gather(mi.Point3f, P[f"g{g}.center"], loc, on)
        qc = mi.Vector3f(to_local @ mi.Point3f(x) - center)
        unit = dr.gather(mi.Float, P[f"g{g}.unit"], loc, on)
        return self.first[g].distance(qc, sub) * unit, qc, sub

    def _walk(self, x, tree, met, visit, state, active=True, span=None):
        """The walk of the hierarchy in document order, or with ``span`` (the first and the
        end index into the cell lists' children) of that list: ``visit`` for each child whose
        lower bound ``met`` accepts."""
        t_lo, t_hi, t_leaf, t_skip, t_lam = tree
        width = dr.width(x)
        if span is None:
            arrays, lam, label = (t_lo, t_hi, t_leaf, t_skip), t_lam, "mitsdf.shapes.composite_tree"
            node, end = dr.zeros(mi.UInt32, width), self.data["end"]
        else:
            d = self.data
            arrays = (d["c_lo"], d["c_hi"], d["items"], None)
            lam, label = d["c_lam"], "mitsdf.shapes.composite_tree.cell"
            node, end = span

        def met_node(node, b_lo, b_hi, state):
            # Inside a box (D = 0) a child's value is not bounded below: never skipped there.
            dist = _box_distance(x, b_lo, b_hi)
            lb = dr.select(dist > 0.0, dr.gather(mi.Float, lam, node) * dist, -dr.inf)
            return met(lb, state)

        return threaded_walk(arrays, node, end, met_node, visit, state,
                             dr.full(mi.Bool, True, width) & active,
                             lambda s: dr.full(mi.Bool, True, width), label)

    def _cell(self, x):
        """x's cell: (its list's span, its threshold t, whether x lies in a listed cell)."""
        d = self.data
        grid = d["grid"]
        origin = mi.Vector3f(*(dr.gather(mi.Float, grid, i) for i in range(3)))
        inv_side = dr.gather(mi.Float, grid, 3)
        dims = mi.Vector3i(*(mi.Int32(dr.gather(mi.Float, grid, 4 + i)) for i in range(3)))
        g = (x - origin) * inv_side
        # Compared as floats: an infinite or NaN point is outside (its integer cell would be
        # undefined, and the gathers below would read out of bounds).
        inside = dr.all((g >= 0.0) & (g < mi.Vector3f(dims)))
        i = mi.Vector3i(dr.floor(dr.select(inside, g, 0.0)))
        i = dr.minimum(i, dims - 1)       # g just below a bound may round up to it
        cell = mi.UInt32((i.z * dims.y + i.y) * dims.x + i.x)
        start = dr.gather(mi.UInt32, d["start"], cell, inside)
        count = dr.gather(mi.UInt32, d["count"], cell, inside)
        t = dr.gather(mi.Float, d["t"], cell, inside)
        return (start, start + count), t, inside & (count > 0)

    def _upper(self, x, Pd, tree, absolute=False, active=True):
        """An upper bound U of the smallest value (of |value| where ``absolute``), which the
        walks start from: the smallest over the subtree of at most ``BUCKET`` children reached
        by a greedy descent (the nearer box at each node)."""
        t_lo, t_hi, t_leaf, t_skip, _ = tree
        width = dr.width(x)

        def box(node):
            # The distance to the box, and among boxes holding x the nearer centre.
            lo, hi = dr.gather(mi.Point3f, t_lo, node), dr.gather(mi.Point3f, t_hi, node)
            return _box_distance(x, lo, hi) + 0.25 * dr.norm(x - 0.5 * (lo + hi))

        def wide(node):      # a subtree of n leaves has 2 n - 1 nodes
            return dr.gather(mi.UInt32, t_skip, node) - node > 2 * BUCKET - 1

        def body(node, going):
            a = node + 1
            b = dr.gather(mi.UInt32, t_skip, a, going)
            node = dr.select(going, dr.select(box(b) < box(a), b, a), node)
            return node, going & wide(node)

        node = dr.zeros(mi.UInt32, width)
        on = dr.full(mi.Bool, True, width) & active
        node, _ = dr.while_loop((node, on & wide(node)), lambda node, going: going, body,
                                label="mitsdf.shapes.composite_tree.descent")

        def visit(j, state, lanes):
            v = self._values(x, Pd, j, lanes, False)[0]
            return (dr.select(lanes, dr.minimum(state[0], dr.abs(v) if absolute else v),
                              state[0]),)

        t_lo, t_hi, t_leaf, t_skip, _ = tree
        return threaded_walk((t_lo, t_hi, t_leaf, t_skip), node,
                             dr.gather(mi.UInt32, t_skip, node), lambda *a: mi.Bool(True),
                             visit, (dr.full(mi.Float, dr.inf, width),), on,
                             lambda s: dr.full(mi.Bool, True, width),
                             "mitsdf.shapes.composite_tree.bucket")[0]

    def _values(self, x, P, k_index, lanes, with_gradient):
        """The visited child's value (and its gradient in x) on ``lanes``."""
        group_of = self.data["group_of"]
        local_of = self.data["local_of"]
        g_of = dr.gather(mi.UInt32, group_of, k_index, lanes)
        loc = dr.gather(mi.UInt32, local_of, k_index, lanes)
        v, grad = mi.Float(0.0), mi.Vector3f(0.0)
        for g in range(len(self.groups)):
            mine = lanes & (g_of == g)
            if with_gradient:
                with dr.resume_grad():
                    xl = mi.Vector3f(dr.detach(x))
                    dr.enable_grad(xl)
                    vg = self._child(g, xl, P, loc, mine)[0]
                    dr.backward_from(vg)
                    gg = dr.detach(dr.grad(xl))
                    vg = dr.detach(vg)
                grad = dr.select(mine, gg, grad)
            else:
                vg = self._child(g, x, P, loc, mine)[0]
            v = dr.select(mine, vg, v)
        return v, grad

    def distance(self, q, P):
        x = mi.Vector3f(dr.detach(q))
        Pd = {n: dr.detach(v) for n, v in P.items()}
        tree = self._tree()
        spatial = dr.grad_enabled(q)
        weighted = self._weighted(P)     # blend slots where a child's values are attached
        k_att = self.smooth and dr.grad_enabled(P["smoothness"])
        k = Pd["smoothness"] if self.smooth else None
        n_w = (2 * SLOTS if weighted else 0) + (1 if k_att else 0)
        width = dr.width(x)
        if k is None:
            upper = self._upper(x, Pd, tree)
            acc, lo, grad, *w = self._fold(x, Pd, tree, upper, None, spatial, weighted, k_att)
        else:
            # The window [.., U + BAND k): certified where its fold and the lower bound of
            # the full fold meet (module docstring); elsewhere the walk without a window.
            # First the window of x's cell over its list; the rest from the bucket's U.
            out, ok = None, dr.full(mi.Bool, False, width)
            if self.cells is not None:
                span, t, listed = self._cell(x)
                out = self._fold(x, Pd, tree, t, k, spatial, weighted, k_att, active=listed,
                                 span=span)
                ok = listed & (out[0] == out[1])
            upper = self._upper(x, Pd, tree, active=~ok)
            for band in BANDS + (None,):
                threshold = upper + band * k if band is not None else mi.Float(dr.inf)
                now = self._fold(x, Pd, tree, threshold, k, spatial, weighted, k_att,
                                 active=~ok)
                out = now if out is None else tuple(dr.select(ok, a, b)
                                                    for a, b in zip(out, now))
                ok |= out[0] == out[1]
            acc, lo, grad, *w = out
        if not (spatial or n_w):
            return acc
        expr = mi.Float(0.0)
        if spatial:
            expr = expr + dr.dot(grad, q)
        if weighted:
            group_of = self.data["group_of"]
            local_of = self.data["local_of"]
            for s in range(SLOTS):
                j, ws = mi.UInt32(w[2 * s]), w[2 * s + 1]
                on = ws != 0.0
                g_of = dr.gather(mi.UInt32, group_of, j, on)
                loc = dr.gather(mi.UInt32, local_of, j, on)
                for g in range(len(self.groups)):
                    if g in weighted:
                        mine = on & (g_of == g)
                        v = self._child(g, x, P, loc, mine)[0]
                        expr = expr + dr.select(mine, ws * v, 0.0)
        if k_att:
            expr = expr + w[-1] * P["smoothness"]
        return dr.replace_grad(acc, expr)

    def _fold(self, x, Pd, tree, threshold, k, spatial, weighted, k_att, active=True,
              span=None):
        """The fold over the children below ``threshold`` (a smooth one: and below hi + k) in
        the tree's order: (hi, lo, its gradient in x, the weights). hi is that fold, lo the
        lower bound of the full fold (smooth; the hard fold's is hi itself)."""
        scale = 1.0 + dr.max(dr.abs(x))
        width = dr.width(x)

        def met(lb, state):
            hi = state[0]
            bound = dr.minimum(threshold, hi if k is None else hi + k)
            return ~(lb > bound + TOL * (scale + dr.abs(bound)))

        def visit(j, state, lanes):
            hi, lo, grad, w = state[0], state[1], state[2], list(state[3:])
            v, gv = self._values(x, Pd, j, lanes, spatial)
            if k is None:
                new, new_lo = dr.minimum(hi, v), dr.minimum(hi, v)
                da, dk = dr.select(v < hi, 0.0, 1.0), mi.Float(0.0)
            else:
                new = smin(hi, v, k)
                new_lo = smin(dr.minimum(lo, threshold - k), v, k)
                d = hi - v
                inside = dr.abs(d) < k
                r = d / dr.select(inside, 2.0 * k, 1.0)
                da = dr.select(inside, 0.5 - r, dr.select(hi < v, 1.0, 0.0))
                dk = dr.select(inside, r * r - 0.25, 0.0)
            db = 1.0 - da
            out = [dr.select(lanes, new, hi), dr.select(lanes, new_lo, lo),
                   dr.select(lanes, da * grad + db * gv, grad)]
            if weighted:
                # The children since the last collapse that blend into hi, with their weights
                # dF/dv (collapse: da = 0 zeroes the others); a new one shifts the oldest out.
                idx, old = w[0:2 * SLOTS:2], w[1:2 * SLOTS:2]
                scaled = [da * x_ for x_ in old]
                blend = lanes & (db > 0.0)
                new_idx, new_ws = [mi.Float(j)] + idx[:-1], [db] + scaled[:-1]
                for s_ in range(SLOTS):
                    out.append(dr.select(blend, new_idx[s_], idx[s_]))
                    out.append(dr.select(blend, new_ws[s_],
                                         dr.select(lanes, scaled[s_], old[s_])))
            if k_att:
                out.append(dr.select(lanes, da * w[-1] + dk, w[-1]))
            return tuple(out)

        n_w = (2 * SLOTS if weighted else 0) + (1 if k_att else 0)
        inf = dr.full(mi.Float, dr.inf, width)
        state = ((inf, mi.Float(inf), dr.zeros(mi.Vector3f, width))
                 + tuple(dr.zeros(mi.Float, width) for _ in range(n_w)))
        hi, lo, *rest = self._walk(x, tree, met, visit, state, active, span)
        if k is not None:
            lo = dr.minimum(lo, threshold - k)
        return (hi, lo, *rest)

    def _weighted(self, P):
        """The groups whose values are attached in P (only in an attached record)."""
        return [g for g in range(len(self.groups))
                if any(dr.grad_enabled(P[f"g{g}.{n}"]) for n in self.names[g])]

    def nearest(self, q, P):
        """The global index of the child whose surface is nearest q (detached walks): over
        x's cell list, exact where the best |v| found is <= the cell's t (a child not listed
        has v > t); elsewhere over the hierarchy from the bucket's bound."""
        x = mi.Vector3f(dr.detach(q))
        Pd = {n: dr.detach(v) for n, v in P.items()}
        tree = self._tree()
        width = dr.width(x)
        scale = 1.0 + dr.max(dr.abs(x))

        def walk(upper, active, span=None):
            def met(lb, state):
                bound = dr.minimum(upper, state[0])
                return ~(lb > bound + TOL * (scale + bound))

            def visit(j, state, lanes):
                best, index = state
                a = dr.abs(self._values(x, Pd, j, lanes, False)[0])
                nearer = lanes & ((a < best) | ((a == best) & (j < index)))
                return dr.select(nearer, a, best), dr.select(nearer, j, index)

            return self._walk(x, tree, met, visit, (dr.full(mi.Float, dr.inf, width),
                                                     dr.zeros(mi.UInt32, width)), active, span)

        ok, index = dr.full(mi.Bool, False, width), dr.zeros(mi.UInt32, width)
        if self.cells is not None:
            span, t, listed = self._cell(x)
            best, index = walk(mi.Float(dr.inf), listed, span)
            ok = listed & (best <= t)
        upper = self._upper(x, Pd, tree, absolute=True, active=~ok)
        return dr.select(ok, index, walk(upper, ~ok)[1])

    def _at_nearest(self, q, P, fn):
        """``fn(g, value, local point, params, child index, lanes)`` for the nearest child,
        per group, selected."""
        j = self.nearest(q, P)
        g_of = dr.gather(mi.UInt32, self.data["group_of"], j)
        loc = dr.gather(mi.UInt32, self.data["local_of"], j)
        out = None
        for g in range(len(self.groups)):
            mine = g_of == g
            _, qc, sub = self._child(g, q, P, loc, mine)
            value = fn(g, qc, sub, loc, mine, j)
            out = value if out is None else tuple(dr.select(mine, a, b)
                                                  for a, b in zip(value, out))
        return out

    def material(self, q, P):
        offsets = self.data["offsets"]

        def leaf(g, qc, sub, loc, mine, j):
            index = dr.gather(mi.UInt32, offsets, j)
            r = self.first[g]
            return (index + r.material(qc, sub) if r.material is not None else index,)
        return self._at_nearest(q, P, leaf)[0]

    def uv(self, q, P):
        def param(g, qc, sub, loc, mine, j):
            r = self.first[g]
            if r.uv is None:
                return mi.Point2f(0.0), mi.Vector3f(0.0), mi.Vector3f(0.0)
            uv, du, dv = r.uv(qc, sub)
            m = _gather(mi.Transform4f, P[f"g{g}.to_world"], loc, mine)
            return mi.Point2f(uv), mi.Vector3f(m @ mi.Vector3f(du)), mi.Vector3f(m @ mi.Vector3f(dv))
        return self._at_nearest(q, P, param)


def new_uid():
    return next(_uids)
