"""The forward derivative of splatting samples whose film positions and values are attached.

Why not forward AD through ``ImageBlock.put``: Dr.Jit propagates a forward derivative through
each of the put's scatters in turn (a copy of the gradient buffer, a launch and a reduction
per filter tap and channel), 27 launches for a gaussian filter, about 3.5 ms at 48^2 and 16
spp: a sixth of a warped forward render. Here the derivative of every tap is formed from the
samples' own derivatives (elementwise, no scatter in the AD graph) and scattered in one
launch:

    d S_p = sum_s  dv_s h(c_p - u_s) - v_s grad h(c_p - u_s) . du_s

with S_p the block's sum at pixel p (centre c_p), v_s a sample's channel values and u_s its
film position; h = h_x h_y is the film's separable reconstruction filter. The film turns the
block into the image (its normalisation, colour conversion) by elementwise operations only, so
that the image's derivative follows from d S by forward AD through ``film.develop`` (a leaf
tensor S whose gradient is d S). Tested against forward AD through Mitsuba's own put
(tests/test_film_derivative.py).
"""

import drjit as dr
import mitsuba as mi


class _Channels:
    """Stands in for an ImageBlock in ``ADIntegrator._splat_to_block``, which composes the
    film's channels (colour conversion, alpha, weight, AOVs) and hands them to ``put``: the
    channels are kept instead."""

    def __init__(self, count):
        self.count = count
        self.values = None

    def channel_count(self):
        return self.count

    def put(self, pos, values):
        self.values = list(values)


def channels(film, value, weight, alpha, aovs, wavelengths):
    """The film's channel values of samples, as Mitsuba's AD integrators splat them."""
    from mitsuba.ad.integrators.common import ADIntegrator
    recorder = _Channels(film.create_block().channel_count())
    ADIntegrator._splat_to_block(recorder, film, mi.Point2f(0.0), value=value, weight=weight,
                                 alpha=alpha, aovs=aovs, wavelengths=wavelengths)
    return recorder.values


def _taps(block, pos):
    """Per axis, the first footprint pixel (block tensor coordinates, may lie outside) and the
    filter's arguments c - pos at the 2n + 1 pixel centres c around pos (the footprint of a
    coalesced put: every pixel within the filter's radius of some position in pos's pixel)."""
    rfilter = block.rfilter()
    n = max(int(dr.ceil(rfilter.radius() - 0.5)), 0)
    first = mi.Point2i(dr.floor(pos)) - n
    start = first + (block.border_size() - mi.ScalarPoint2i(block.offset()))
    rel = mi.Point2f(first) + 0.5 - pos
    return start, [rel + i for i in range(2 * n + 1)]


def splat_forward(film, pos, values):
    """The forward derivative of the developed image of samples at film positions ``pos``
    with channel values ``values`` (``channels``): both attached, their forward gradients
    already propagated (``dr.forward_to``). The image itself is not returned."""
    block = film.create_block()
    if block.rfilter() is None or block.normalize():
        raise NotImplementedError("mitsdf.diff.film_derivative: a film whose blocks have no "
                                  "reconstruction filter or normalise their samples")
    # Read before suspend_grad: inside it every gradient reads as zero.
    u, du = dr.detach(pos), mi.Point2f(dr.grad(pos))
    v = [dr.detach(c) for c in values]
    dv = [dr.grad(c) for c in values]
    with dr.suspend_grad():
        block.put(u, v)
        S = block.tensor()
        dS = dr.zeros(mi.Float, dr.width(S.array))
        rfilter = block.rfilter()
        start, rel = _taps(block, u)
        # The filter's value and slope at each tap, per axis (forward AD, elementwise).
        h, dh = [], []
        for r in rel:
            with dr.resume_grad():
                x = mi.Point2f(r)
                dr.enable_grad(x)
                w = mi.Point2f(rfilter.eval(x.x), rfilter.eval(x.y))
                dr.set_grad(x, 1.0)
                dr.forward_to(w)
                h.append(dr.detach(w))
                dh.append(dr.grad(w))
        size = mi.ScalarPoint2i(block.size()) + 2 * block.border_size()
        ch = block.channel_count()
        k = len(rel)
        for j in range(k):
            y = start.y + j
            for i in range(k):
                x = start.x + i
                inside = (x >= 0) & (x < size.x) & (y >= 0) & (y < size.y)
                w = h[i].x * h[j].y
                # d w / d pos = -(h_x' h_y, h_x h_y') (the arguments are c - pos).
                dw = -(dh[i].x * h[j].y * du.x + h[i].x * dh[j].y * du.y)
                index = mi.UInt32((y * size.x + x) * ch)
                for c in range(ch):
                    dr.scatter_add(dS, dv[c] * w + v[c] * dw, index + c, inside)
    with dr.resume_grad():
        leaf = mi.TensorXf(S.array, S.shape)
        dr.enable_grad(leaf)
        dr.set_grad(leaf, mi.TensorXf(dS, S.shape))
        film.clear()
        film.put_block(mi.ImageBlock(leaf, block.offset(), rfilter, border=block.has_border(),
                                     normalize=block.normalize(), coalesce=block.coalesce()))
        image = film.develop()
        dr.forward_to(image, flags=dr.ADFlag.Default | dr.ADFlag.AllowNoGrad)
        grad = dr.grad(image)
    dr.eval(grad)
    film.clear()
    return grad
