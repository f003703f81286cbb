"""Derivatives of a weighted image sum, sum(image * W), with respect to one scene parameter:
by central finite differences of high-spp renders, and by Mitsuba's forward and reverse mode.
Shared by the silhouette, shadow-edge and overlap tests and studies. W is a fixed smooth weight (``weights``), so
that a derivative concentrated on a few pixels still counts with a known, nonzero weight.

Parameters are moved by a scalar x: a float parameter becomes base + x, a ``center`` its x
component base.x + x.
"""

import drjit as dr
import mitsuba as mi
import numpy as np


def weights(res):
    yy, xx = np.mgrid[0:res, 0:res] / res
    return ((0.3 + xx) * (1.0 + 0.3 * np.cos(2.0 * yy)))[..., None] * np.array([1.0, 0.8, 0.6])


# What the silhouette and shadow-edge tests share: image size, spp of the derivative renders
# and of the finite differences, seed, and the weights of the image sum.
RES = 48
SPP = 16
FD_SPP = 256
SEED = 7
WEIGHTS = weights(RES)


def _set(params, key, base, x):
    if key.endswith("center"):
        params[key] = mi.Point3f(base.x + x, base.y, base.z)
    else:
        params[key] = base + x
    params.update()


def finite_difference(scene, key, w, h, seed, spp):
    """(f(+h) - f(-h)) / 2h with the same seed; the parameter is restored after."""
    params = mi.traverse(scene)
    base = type(params[key])(params[key])

    def value(x):
        _set(params, key, base, mi.Float(x))
        return np.sum(np.array(mi.render(scene, seed=seed, spp=spp), np.float64) * w)

    out = (value(h) - value(-h)) / (2 * h)
    _set(params, key, base, mi.Float(0.0))
    return out


def forward(scene, key, w, seed, spp=0):
    """Forward mode (``render_forward``): the derivative along x. ``spp`` 0: the scene's
    own."""
    params = mi.traverse(scene)
    base = type(params[key])(params[key])
    theta = mi.Float(0.0)
    dr.enable_grad(theta)
    _set(params, key, base, theta)
    image = mi.render(scene, params, seed=seed, spp=spp)
    dr.forward(theta)
    return float(np.sum(np.array(dr.grad(image), np.float64) * w))


def reverse(scene, key, w, seed, spp=0):
    """Reverse mode (``render_backward``): the same derivative from the parameter's gradient
    (a ``center``'s x component, a colour's components summed). ``spp`` 0: the scene's
    own."""
    params = mi.traverse(scene)
    dr.enable_grad(params[key])
    params.update()
    image = mi.render(scene, params, seed=seed, spp=spp)
    dr.backward(dr.sum(image * mi.TensorXf(w.astype(np.float32)), axis=None))
    g = dr.grad(params[key])
    if key.endswith("center"):
        return float(g.x[0])
    # A colour moves along (1, 1, 1) in forward mode (base + x): the sum of its components.
    return float(np.sum(np.array(dr.ravel(g), np.float64)))
