"""Ray clipping against a shape's bounds, so that rays outside them cost no steps."""

import drjit as dr


def clip_box(o, d, lo, hi):
    """Slab test: the parameter interval [t0, t1] of o + t d inside the box (empty: t0 > t1)."""
    inv = dr.rcp(d)
    ta, tb = (lo - o) * inv, (hi - o) * inv
    t0 = dr.max(dr.minimum(ta, tb))
    t1 = dr.min(dr.maximum(ta, tb))
    return t0, t1


def clip_slab(o, d, n, lo, hi):
    """Interval of o + t d with lo <= n.(o + t d) <= hi."""
    no, nd = dr.dot(n, o), dr.dot(n, d)
    inv = dr.rcp(nd)
    ta, tb = (lo - no) * inv, (hi - no) * inv
    inside = (no >= lo) & (no <= hi)
    parallel = nd == 0  # the slab is all or nothing for this ray
    t0 = dr.select(parallel, dr.select(inside, -dr.inf, dr.inf), dr.minimum(ta, tb))
    t1 = dr.select(parallel, dr.select(inside, dr.inf, -dr.inf), dr.maximum(ta, tb))
    return t0, t1
