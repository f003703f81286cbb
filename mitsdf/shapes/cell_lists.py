"""Lists of a composite's children per cell of a uniform grid, in document order: for each
cell, the children that could have a value below the cell's threshold t anywhere in the cell
(``mitsdf.shapes.composite_tree``, where the smooth union's first walk is over its cell's list
instead of the whole hierarchy).

Child j is listed in a cell when lambda_j D(cell, box_j) <= t (D the distance between the two
boxes, lambda_j the child's lower-bound factor): a child that is not listed has, at every point
of the cell, a value >= lambda_j D(x, box_j) >= lambda_j D(cell, box_j) > t. That is the
property the walk's certificate needs, whatever t is; t only decides how often it holds. The
cell's box is padded (``PAD`` of its side and of the grid's magnitude) so that a point the
float32 lookup puts in it lies in its box, and t by ``MARGIN`` for the float32 distances.

The lists are found by the walk of the composite's own hierarchy (``hierarchy.threaded_walk``,
one lane per cell, a subtree skipped where its box's lower bound exceeds t), twice: once to
count, once to write each list in place, so in document order. Cells whose list would exceed
``CAP`` children are left empty (their points take the hierarchy), and so are the longest
lists beyond ``ITEMS_MAX`` children in all (100,000 metaballs at smoothness 0.04 listed 94
million, 6.7 GB for the process).
"""

import drjit as dr
import mitsuba as mi
import numpy as np

from mitsdf.platform import kernel_data
from mitsdf.shapes.hierarchy import threaded_walk

CELLS_MAX = 1 << 20    # cells of the grid at most (a float and two integers each)
CAP = 256              # children of one cell's list at most
ITEMS_MAX = 1 << 25    # children in all lists at most (128 MB): the longest lists go first
PAD = 1e-4             # relative padding of a cell's box (of its side; 1e-6 of |origin|)
MARGIN = 1e-5          # relative: a child is listed up to t + MARGIN (1 + |t| + extent)


def grid(lo, hi, side):
    """A grid over the box [lo, hi] of cells of side ``side`` (grown so that there are at
    most ``CELLS_MAX``): (origin, side, dims)."""
    lo, hi = np.asarray(lo, np.float64), np.asarray(hi, np.float64)
    extent = np.maximum(hi - lo, 1e-12)
    side = max(float(side), float(np.prod(extent) / CELLS_MAX) ** (1 / 3))
    dims = np.maximum(np.ceil(extent / side).astype(np.int64), 1)
    while np.prod(dims) > CELLS_MAX:
        side *= 1.05
        dims = np.maximum(np.ceil(extent / side).astype(np.int64), 1)
    return lo, side, dims


def centres(origin, side, dims):
    """The cells' centres (M, 3), x fastest."""
    iz, iy, ix = np.meshgrid(*(np.arange(d) for d in dims[::-1]), indexing="ij")
    idx = np.stack([ix.ravel(), iy.ravel(), iz.ravel()], axis=1)
    return origin + (idx + 0.5) * side


def build(tree, origin, side, dims, t):
    """The lists: (start, count) per cell (uint32) and the children (uint32), each list in
    document order. ``tree``: the hierarchy's Dr.Jit arrays (lo, hi, leaf, skip, lambda per
    node); ``t``: the cells' thresholds (M,), NumPy (a cell whose t is not finite gets none)."""
    t_lo, t_hi, t_leaf, t_skip, t_lam = tree
    c = centres(origin, side, dims)
    pad = PAD * side + 1e-6 * float(np.max(np.abs(origin)) + np.max(dims) * side)
    f = kernel_data.from_numpy
    c_lo = mi.Vector3f(*(f(mi.Float, (c[:, a] - 0.5 * side - pad).astype(np.float32))
                         for a in range(3)))
    c_hi = mi.Vector3f(*(f(mi.Float, (c[:, a] + 0.5 * side + pad).astype(np.float32))
                         for a in range(3)))
    extent = float(np.max(dims) * side)
    near = np.isfinite(t)
    bound = np.where(near, t + MARGIN * (1.0 + np.abs(t) + extent), -np.inf)
    bound = f(mi.Float, bound.astype(np.float32))
    m = len(t)
    end = dr.opaque(mi.UInt32, dr.width(t_leaf))     # not a literal: one kernel for any size

    def met(node, b_lo, b_hi, state):
        gap = dr.maximum(dr.maximum(b_lo - c_hi, c_lo - b_hi), 0.0)
        return dr.gather(mi.Float, t_lam, node) * dr.norm(gap) <= bound

    def walk(visit, state, active):
        return threaded_walk((t_lo, t_hi, t_leaf, t_skip), dr.zeros(mi.UInt32, m), end, met,
                             visit, state, active, lambda s: dr.full(mi.Bool, True, m),
                             "mitsdf.shapes.cell_lists")

    with dr.suspend_grad():
        on = mi.Bool(f(mi.UInt32, near.astype(np.uint32)) != 0)
        count, = walk(lambda j, s, lanes: (s[0] + dr.select(lanes, 1, 0),),
                      (dr.zeros(mi.UInt32, m),), on)
        count = count.numpy().astype(np.int64)
        count[count > CAP] = 0
        if count.sum() > ITEMS_MAX:       # empty the longest lists first
            order = np.argsort(count, kind="stable")
            keep = np.cumsum(count[order]) <= ITEMS_MAX
            count[order[~keep]] = 0
        start = np.concatenate([[0], np.cumsum(count)[:-1]]).astype(np.int64)
        total = int(count.sum())
        items = dr.zeros(mi.UInt32, max(total, 1))

        def write(j, s, lanes):
            dr.scatter(items, j, s[0], lanes)
            return (s[0] + dr.select(lanes, 1, 0),)

        if total:
            filled = mi.Bool(f(mi.UInt32, (count > 0).astype(np.uint32)) != 0)
            walk(write, (f(mi.UInt32, start.astype(np.uint32)),), filled)
        items = items.numpy()
    return start.astype(np.uint32), count.astype(np.uint32), items.astype(np.uint32)
