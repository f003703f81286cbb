"""NumPy rays in, NumPy hits out: the bridge the benchmark and the extremes study measure
mitsdf through. Rays are (N, 3) float64 arrays, traced in float32 as Mitsuba does."""

import drjit as dr
import mitsuba as mi
import numpy as np

from mitsdf.query import intersect_with_stats


def to_ray(o, d):
    return mi.Ray3f(mi.Point3f(*[o[:, i].astype(np.float32) for i in range(3)]),
                    mi.Vector3f(*[d[:, i].astype(np.float32) for i in range(3)]))


def hits(scene, o, d, settings=None, **overrides):
    """(t, n, steps) of ``mitsdf.ray_intersect`` as arrays; t = inf on a miss."""
    si, steps = intersect_with_stats(scene, to_ray(o, d), True, settings, **overrides)
    t = np.array(dr.select(si.is_valid(), si.t, dr.inf), np.float64)
    n = np.stack([np.array(c, np.float64) for c in (si.n.x, si.n.y, si.n.z)], 1)
    return t, n, np.array(steps)
