"""dt/d(parameter) of hits, by forward-mode AD against central finite differences of the
traced t: shared by the tests of user SDFs, modifiers and composites.

A vector parameter is moved along one axis (``vector_axis``). Rays whose differences at h and
h/2 disagree (a silhouette or a change of the surface crossed) are left out: ``ok``."""

import drjit as dr
import mitsuba as mi
import numpy as np

import mitsdf


def dt_ad_and_fd(scene, name, ray, h=1e-3, vector_axis=None):
    """(AD dt/dx, central-difference dt/dx, ok) per ray, the parameter ``name`` moved by x
    (restored after)."""
    params = mi.traverse(scene)
    base = type(params[name])(params[name])

    def moved(x):
        if vector_axis is not None:
            e = [0.0, 0.0, 0.0]
            e[vector_axis] = 1.0
            return type(base)(base + x * mi.Vector3f(e))
        return type(base)(base + x)

    def t_at(x):
        params[name] = moved(mi.Float(x))
        params.update()
        return np.array(mitsdf.ray_intersect(scene, ray).t, np.float64)

    tp, tm, tp2, tm2 = t_at(h), t_at(-h), t_at(h / 2), t_at(-h / 2)
    ok = np.isfinite(tp) & np.isfinite(tm) & np.isfinite(tp2) & np.isfinite(tm2)
    tp, tm, tp2, tm2 = (np.where(ok, x, 0.0) for x in (tp, tm, tp2, tm2))
    fd, fd2 = (tp - tm) / (2 * h), (tp2 - tm2) / h
    theta = mi.Float(0.0)
    dr.enable_grad(theta)
    params[name] = moved(theta)
    params.update()
    si = mitsdf.ray_intersect(scene, ray)
    dr.forward(theta)
    ad = np.array(dr.grad(si.t))
    params[name] = base
    params.update()
    ok &= np.abs(fd - fd2) <= 2e-3 * (1 + np.abs(fd))
    return ad, fd, ok
