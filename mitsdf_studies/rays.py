"""NumPy rays in, NumPy hits out: the one bridge the tests, the benchmark and the extremes
study run mitsdf (and Mitsuba's own shapes) through. Rays are (N, 3) float64 arrays, traced
in float32 as Mitsuba does; a miss is t = inf."""

import drjit as dr
import mitsuba as mi
import numpy as np

import mitsdf
from mitsdf.platform import kernel_data
from mitsdf.trace.query import intersect_with_stats


def inward_rays(n, seed, radius, spread):
    """n rays (o, d float64 (n, 3)) from random points of the sphere of ``radius`` about 0
    towards random points within ``spread`` (per axis) of 0."""
    rng = np.random.default_rng(seed)
    o = rng.normal(size=(n, 3))
    o *= radius / np.linalg.norm(o, axis=1, keepdims=True)
    d = rng.uniform(-spread, spread, size=(n, 3)) - o
    d /= np.linalg.norm(d, axis=1, keepdims=True)
    return o, d


def to_mi_ray(o, d):
    return mi.Ray3f(kernel_data.from_numpy(mi.Point3f, *o.T), kernel_data.from_numpy(mi.Vector3f, *d.T))


def _arrays(si, *more):
    """t and n (and ``more`` arrays) as NumPy, evaluated in one kernel: read one at a time,
    each would launch a kernel of its own that marches every ray again."""
    t = dr.select(si.is_valid(), si.t, dr.inf)
    dr.eval(t, si.n, *more)
    n = np.stack([np.array(c, np.float64) for c in (si.n.x, si.n.y, si.n.z)], 1)
    return (np.array(t, np.float64), n, *[np.array(m) for m in more])


def mitsdf_hits(scene, o, d, settings=None, **overrides):
    """(t, n) of ``mitsdf.ray_intersect``; ``overrides`` are TracerSettings fields."""
    si = mitsdf.ray_intersect(scene, to_mi_ray(o, d), settings=settings, **overrides)
    return _arrays(si)


def hits_and_steps(scene, o, d, settings=None, **overrides):
    """(t, n, steps): ``mitsdf_hits`` plus the sphere-tracing steps each ray spent."""
    si, steps = intersect_with_stats(scene, to_mi_ray(o, d), settings=settings, **overrides)
    return _arrays(si, steps)


def mitsuba_hits(scene, o, d):
    """(t, n) of Mitsuba's own ``scene.ray_intersect`` (native shapes only)."""
    return _arrays(scene.ray_intersect(to_mi_ray(o, d)))
