"""The core of a composite shape (``sdf_union``, ``sdf_intersection``, ``sdf_difference``): its
children's fields folded by one operator, in the composite's own frame.

A composite is a node of the shape tree like any other: this module makes the ``Core``
(``plugins/sdf_shape.py``) that its modifiers, distortion and frame then wrap exactly as a
primitive's distance, so one mechanism (``make_record``, ``compose``) makes every shape.

**Children in the parent's frame.** Child i keeps its own record: field f_i, in its own
centred local frame q_i = A_i^-1 (x - t_i) - c_i (A_i, t_i its ``to_world``, c_i its
``center``), with Lipschitz factor L_i (its distortion's, modifiers' and primitive's). As a
function of the parent point x, f_i is L_i / s_i-Lipschitz, s_i the smallest singular value
of A_i (|A_i^-1| = 1 / s_i). So v_i = f_i * s_i / L_i is a 1-Lipschitz bound of the distance
to child i's surface in the parent's units (exact for an exact child under a rigid or
uniformly scaled transform), with the same zero set and sign. The fold of 1-Lipschitz values by
min, max or Quilez's quadratic smooth minimum is 1-Lipschitz, so a composite's own factor is
1. The factor s_i / L_i (``c{i}.unit``) is detached: the surface of a hard composite does
not depend on it, a smooth blend's does (the blend reads the scaled values) and its derivative
in a child's Lipschitz factor or scale is not followed (a child's geometric parameters and
the smoothness are).

**The fold** (left to right, children in document order), k = ``smoothness``:
smin(a, b) = min(a, b) - h^2 / (4 k), h = max(k - |a - b|, 0) (Quilez's quadratic polynomial
smooth minimum, h^2 k / 4 of his normalised h); union smin(a, b), intersection
-smin(-a, -b), difference -smin(-a, b). With k = 0 and no gradient on it: plain min / max, no
blend instruction.

**Bounds.** A union's box is the union of its children's (in the parent's frame: each child's
clipping box carried by its ``to_world``), an intersection's their overlap, a difference's its
first child's; a smooth blend adds at most k / 4 to a union, the composite's own round and
onion their values, and each child's box is grown by that pad times L_i / unit-scale
(``_child_box``: a child's value underestimates its distance by up to that factor) for every
operator. An unbounded child makes a union unbounded (and is left out of an intersection's
overlap).

**Values.** The composite's kernel values are its own (``smoothness``) and, per child, the
child's params, ``center``, ``to_local``, ``to_world`` and ``unit``, named ``c{i}.{name}``:
flat, so that a family (``mitsdf.shapes.shape_table``) stacks composites of one structure like any
other shapes, and ``shape_record.attached`` re-attaches them through the children's records.

**Many children.** From ``composite_tree.WIDE_MIN`` (64) box-bounded children on, a union is
traced as data instead (``mitsdf.shapes.composite_tree``: children of one kind gathered by index,
cell lists and a hierarchy over their boxes skipping those that cannot change the value,
exactly); below it
the unrolled fold here, which is faster per frame (``docs/bench/metaballs.md``).

**Materials.** ``material(q, P)`` is the index, among the composite's material leaves, of the
child whose own surface is nearest q (smallest |v_i|): a child is a leaf unless it is a
composite without a BSDF of its own, whose leaves it contributes (its own nearest child
decides). uv is that child's parameterisation, dp_du and dp_dv carried by its ``to_world``.
"""

import drjit as dr
import mitsuba as mi
import numpy as np

OPERATORS = ("union", "intersection", "difference")


def smin(a, b, k):
    """h^2 / (4 k) as h (h / k) / 4, the ratio in [0, 1] and 0 at k = 0 by a select. Why: at
    k = 0 (a clipped ``smoothness``) the quotient's derivative divides by k^2, which is 0 in
    float32 even for k clamped to 1e-30: NaN, where the true derivative is 0 (no blend)."""
    h = dr.maximum(k - dr.abs(a - b), 0.0)
    on = k > 0.0
    ratio = dr.select(on, h / dr.select(on, k, 1.0), 0.0)
    return dr.minimum(a, b) - 0.25 * h * ratio


def fold(op, values, k=None):
    """The operator over the children's values; ``k`` None: hard."""
    lo = dr.minimum if k is None else (lambda a, b: smin(a, b, k))
    acc = values[0]
    for v in values[1:]:
        if op == "union":
            acc = lo(acc, v)
        elif op == "intersection":
            acc = -lo(-acc, -v)
        else:
            acc = -lo(-acc, v)
    return acc


def _smallest_singular(matrix):
    a = np.array(matrix, dtype=np.float64)[:3, :3]
    return float(np.linalg.svd(a, compute_uv=False).min())


def _child_box(record, pad=0.0):
    """The child's clipping box in the parent's frame (float64 lo, hi), or None: unbounded,
    grown so that it holds every point where the child's value v_i is at most ``pad`` (a
    blend's k / 4, the parent's round and onion). Outside the child's own box its field is at
    least the local distance to that box (the box holds the surface, with the distortion's
    displacement and the modifiers' guard), so at a parent distance D outside the box's image
    v_i >= D s_i / (L_i sigma_max_i) (sigma_max_i, s_i: the largest and smallest singular
    values of its to_world): the pad is pad L_i sigma_max_i / s_i, not pad (measured: a rounded
    union of a sphere scaled (1, 2, 1) lost its tips, tests/test_properties_composition.py)."""
    if record.bound[0] != "box":
        return None
    lo, hi, c = (record.host[k][1].astype(np.float64).reshape(3)
                 for k in ("bound_lo", "bound_hi", "center"))
    m = record.host["to_world"][1][0].astype(np.float64)
    corners = np.array([[(hi if (k >> i) & 1 else lo)[i] for i in range(3)] for k in range(8)])
    world = (corners + c) @ m[:3, :3].T + m[:3, 3]
    sv = np.linalg.svd(m[:3, :3], compute_uv=False)
    grow = pad * sv.max() / (sv.min() * float(record.host["inv_lipschitz"][1]))
    return world.min(axis=0) - grow, world.max(axis=0) + grow


class CompositeCore:
    """The fold of ``records`` (the children's current records) by ``op``; ``smooth``:
    whether the blend is in the kernel (k > 0, or k with gradients); ``leaves``: per child,
    its number of material leaves (1, or a composite child's count)."""

    def __init__(self, op, records, k, smooth, leaves, with_uv):
        self.op, self.records, self.k, self.smooth = op, list(records), float(k), smooth
        self.leaves = list(leaves)
        self.with_uv = with_uv
        self.names = [tuple(r.params) for r in self.records]

    # ---- what the record is made of ------------------------------------------------------
    def key(self):
        return (self.op, self.smooth, tuple(r.key for r in self.records), tuple(self.leaves),
                self.with_uv)

    def spec(self):
        out = [("smoothness", mi.Float, self.k)] if self.smooth else []
        for i, r in enumerate(self.records):
            spec = {name: (kind, value) for name, kind, value in r.spec}
            for name in self.names[i] + ("center", "to_local", "to_world"):
                kind, value = spec[name]
                out.append((f"c{i}.{name}", kind, value))
            to_world = spec["to_world"][1]
            unit = _smallest_singular(to_world) * float(r.host["inv_lipschitz"][1])
            out.append((f"c{i}.unit", mi.Float, unit))
        return out

    def bounds(self, value_pad=0.0):
        """("box", lo, hi) in the composite's frame (see the module docstring), ("all",), or
        None: the intersection is empty. ``value_pad``: what the composite's own value
        operators (round, onion) add to the region its surface can reach."""
        pad = 0.25 * self.k + value_pad
        boxes = [_child_box(r, pad) for r in self.records]
        if self.op == "union":
            if any(b is None for b in boxes):
                return ("all",)
            lo, hi = np.min([b[0] for b in boxes], 0), np.max([b[1] for b in boxes], 0)
        elif self.op == "intersection":
            boxes = [b for b in boxes if b is not None]
            if not boxes:
                return ("all",)
            lo, hi = np.max([b[0] for b in boxes], 0), np.min([b[1] for b in boxes], 0)
            if np.any(lo > hi):
                return None
        else:
            if boxes[0] is None:
                return ("all",)
            lo, hi = boxes[0]
        return "box", [float(v) for v in lo], [float(v) for v in hi]

    # ---- the kernel ------------------------------------------------------------------------
    def _children(self, q, P):
        """Per child: (its value in the parent's units, its local point, its params)."""
        out = []
        x = mi.Point3f(q)
        for i, r in enumerate(self.records):
            sub = {n: P[f"c{i}.{n}"] for n in self.names[i]}
            qc = mi.Vector3f(P[f"c{i}.to_local"] @ x - P[f"c{i}.center"])
            out.append((r.distance(qc, sub) * P[f"c{i}.unit"], qc, sub))
        return out

    def distance(self, q, P):
        values = [v for v, _, _ in self._children(q, P)]
        return fold(self.op, values, P["smoothness"] if self.smooth else None)

    def material(self, q, P):
        """The material leaf of the child whose surface is nearest q."""
        best, index, offset = None, mi.UInt32(0), 0
        for i, (v, qc, sub) in enumerate(self._children(q, P)):
            r = self.records[i]
            leaf = mi.UInt32(offset)
            if r.material is not None:
                leaf = leaf + r.material(qc, sub)
            a = dr.abs(v)
            if best is None:
                best, index = a, leaf
            else:
                nearer = a < best
                best, index = dr.select(nearer, a, best), dr.select(nearer, leaf, index)
            offset += self.leaves[i]
        return index

    def uv(self, q, P):
        """The nearest child's uv, dp_du and dp_dv (carried into the composite's frame)."""
        best = None
        for i, (v, qc, sub) in enumerate(self._children(q, P)):
            r = self.records[i]
            if r.uv is None:
                uv, du, dv = mi.Point2f(0.0), mi.Vector3f(0.0), mi.Vector3f(0.0)
            else:
                uv, du, dv = r.uv(qc, sub)
                m = P[f"c{i}.to_world"]
                du, dv = m @ mi.Vector3f(du), m @ mi.Vector3f(dv)
            item = (dr.abs(v), mi.Point2f(uv), mi.Vector3f(du), mi.Vector3f(dv))
            if best is None:
                best = item
            else:
                nearer = item[0] < best[0]
                best = tuple(dr.select(nearer, a, b) for a, b in zip(item, best))
        return best[1:]
