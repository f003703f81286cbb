"""Bounding-volume hierarchies over boxes, stored threaded and walked in Dr.Jit without a
stack: the broad phase's over a scene's shapes (``mitsdf.trace.broad_phase``) and a
composite's over its children (``mitsdf.shapes.composite_tree``).

A tree is built by median splits on the longest axis (NumPy) and laid out in depth-first
order, each node holding the index of the node after its subtree (``skip``): at node i, a box
that is met leads to i + 1, one that is missed to skip[i]. Node boxes are padded by ``PAD``
(relative) and rounded outwards to float32, so that the float32 node test never drops an item
whose exact (float64) box is met.
"""

import drjit as dr
import mitsuba as mi
import numpy as np

PAD = 1e-5            # relative padding of the node boxes (and 1e-5 of the set's extent)
NO_SHAPE = 0xFFFFFFFF  # the item index of an inner node


def split(lo, hi, items):
    """The tree over ``items`` (indices into lo/hi): a leaf index, or (axis, left, right)."""
    if len(items) == 1:
        return int(items[0])
    centre = 0.5 * (lo[items] + hi[items])
    axis = int(np.argmax(centre.max(axis=0) - centre.min(axis=0)))
    order = items[np.argsort(centre[:, axis], kind="stable")]
    half = len(order) // 2
    return axis, split(lo, hi, order[:half]), split(lo, hi, order[half:])


def _layout(tree, lo, hi, signs, out):
    """Append the subtree ``tree`` to ``out`` (lists lo, hi, shape, skip) in depth-first
    order, the child on the near side of rays of direction signs ``signs`` first; returns the
    subtree's box."""
    at = len(out["shape"])
    for k in ("lo", "hi", "shape", "skip"):
        out[k].append(None)
    if isinstance(tree, int):
        box, shape = (lo[tree], hi[tree]), tree
    else:
        axis, left, right = tree
        first, second = (right, left) if signs[axis] < 0 else (left, right)
        a = _layout(first, lo, hi, signs, out)
        b = _layout(second, lo, hi, signs, out)
        box, shape = (np.minimum(a[0], b[0]), np.maximum(a[1], b[1])), NO_SHAPE
    out["lo"][at], out["hi"][at], out["shape"][at] = box[0], box[1], shape
    out["skip"][at] = len(out["shape"])
    return box


def node_boxes(boxes):
    """The node boxes of ``boxes`` ((lo, hi) float64 per item): padded relative to each box's
    magnitude and to the whole set's extent, then rounded outwards to float32, so that the
    float32 node test is never stricter than the item's own (float64) box."""
    lo = np.array([b[0] for b in boxes], np.float64).reshape(-1, 3)
    hi = np.array([b[1] for b in boxes], np.float64).reshape(-1, 3)
    extent = np.max(hi.max(axis=0) - lo.min(axis=0)) if len(lo) else 0.0
    pad = PAD * (np.maximum(np.abs(lo), np.abs(hi)) + (hi - lo) + extent)
    lo32 = np.nextafter((lo - pad).astype(np.float32), np.float32(-np.inf))
    hi32 = np.nextafter((hi + pad).astype(np.float32), np.float32(np.inf))
    return lo32, hi32


def threaded(tree, lo, hi, signs=(1, 1, 1)):
    """The layout of ``tree`` (``split``'s form) in depth-first order, the child on the side
    of ``signs`` first (all +1: the left child first, so leaves keep their order in the
    tree): lists lo, hi, shape (the leaf's item, ``NO_SHAPE`` at inner nodes) and skip."""
    out = {k: [] for k in ("lo", "hi", "shape", "skip")}
    _layout(tree, lo, hi, signs, out)
    return out


def threaded_walk(arrays, node, end, met, visit, state, active, going, label, tests=False):
    """The walk of a threaded layout (``arrays``: Dr.Jit arrays lo, hi, shape, skip; lo and
    hi anything ``dr.gather(mi.Point3f, ...)`` reads) from ``node`` to
    ``end`` (per lane): ``visit(k, state, lanes)`` for each leaf whose box ``met(node, lo, hi,
    state)`` accepts, in layout order, a missed box skipping its subtree; ``going(state)``
    False ends a lane's walk. Returns the final state; with ``tests``, followed by the number
    of boxes each lane tested (a UInt32, for the benches).

    A list (``skip`` None): every node is a leaf, its item ``shape[node]``, whose box is
    ``lo``/``hi`` at the item, and ``met`` is given the item in place of the node."""
    lo, hi, shape, skip = arrays
    flat = skip is None

    def next_leaf(node, state, lanes, count):
        """The first node from ``node`` on that is a leaf the walk meets (``end``: none);
        ``count`` (a tuple: empty, or the boxes tested) is carried along."""
        def cond(node, going, *count):
            return going

        def body(node, going, *count):
            item = dr.gather(mi.UInt32, shape, node, going)
            at = item if flat else node
            b_lo = dr.gather(mi.Point3f, lo, at, going)
            b_hi = dr.gather(mi.Point3f, hi, at, going)
            m = met(at, b_lo, b_hi, state)
            found = m if flat else m & (item != NO_SHAPE)
            count = tuple(c + dr.select(going, 1, 0) for c in count)
            after = node + 1 if flat else dr.select(m, node + 1,
                                                     dr.gather(mi.UInt32, skip, node, going))
            node = dr.select(going & ~found, after, node)
            return (node, going & ~found & (node < end), *count)

        node, _, *count = dr.while_loop((node, lanes & (node < end), *count), cond, body,
                                        label=f"{label}.next_leaf")
        return node, tuple(count)

    n_count = 1 if tests else 0

    def cond(node, active, *state):
        return active

    def body(node, active, *rest):
        count, state = rest[:n_count], rest[n_count:]
        node, count = next_leaf(node, state, active & going(state), count)
        at_leaf = active & (node < end)
        k = dr.gather(mi.UInt32, shape, node, at_leaf)
        state = visit(k, state, at_leaf)
        return (node + 1, at_leaf, *count, *state)

    count = (dr.zeros(mi.UInt32, dr.width(node)),) if tests else ()
    out = dr.while_loop((node, mi.Bool(active), *count, *state), cond, body, label=label)
    return (*out[2 + n_count:], *out[2:2 + n_count])
