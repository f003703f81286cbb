"""mitsdf.diff.film_derivative against forward AD through Mitsuba's own ImageBlock.put and film
development: samples at attached film positions with attached values, for the filters the
warp accepts, with and without alpha, a film border and a crop offset."""

import drjit as dr
import mitsuba as mi
import numpy as np
import pytest
from mitsuba.ad.integrators.common import ADIntegrator

from mitsdf.diff import film_derivative


def _film(rfilter, pixel_format, border, crop):
    film = {"type": "hdrfilm", "width": 23, "height": 17, "pixel_format": pixel_format,
            "rfilter": {"type": rfilter}, "sample_border": border}
    if crop:
        film.update(crop_offset_x=3, crop_offset_y=2, crop_width=15, crop_height=11)
    film = mi.load_dict(film)
    film.prepare(["aov"] if pixel_format == "rgb" else [])
    return film


def _samples(film, seed, n=4000):
    """Attached positions and values of n samples (some outside the crop, some on pixel
    corners), on a fresh leaf theta: each traversal gets a graph of its own (a second
    forward traversal of a graph kept by ClearNone would add to its gradients)."""
    rng = np.random.default_rng(seed)
    theta = mi.Float(0.0)
    dr.enable_grad(theta)
    dr.set_grad(theta, 1.0)
    lo = np.array(film.crop_offset(), np.float64)
    size = np.array(film.crop_size(), np.float64)
    p = lo - 2.5 + rng.uniform(0.0, 1.0, (n, 2)) * (size + 5.0)   # the crop and around it
    p[:40] = np.floor(p[:40])            # on pixel corners
    f = lambda a: mi.Float(np.asarray(a, np.float32))
    pos = mi.Point2f(f(p[:, 0]), f(p[:, 1])) + theta * mi.Point2f(f(rng.normal(0, 3, n)),
                                                                  f(rng.normal(0, 3, n)))
    value = mi.Color3f(*[f(rng.uniform(0, 2, n)) * (1.0 + theta * f(rng.normal(0, 1, n)))
                         for _ in range(3)])
    weight = 1.0 + theta * f(rng.normal(0, 0.5, n))
    alpha = mi.Float(1.0) + 0.0 * theta
    aovs = [f(rng.uniform(0, 1, n)) * (1.0 - theta)]
    return pos, value, weight, alpha, aovs


@pytest.mark.parametrize("rfilter", ["gaussian", "tent", "lanczos"])
@pytest.mark.parametrize("pixel_format,border,crop", [("rgb", False, False),
                                                      ("rgba", True, False),
                                                      ("rgb", True, True)])
def test01_matches_forward_ad_through_mitsubas_put(rfilter, pixel_format, border, crop):
    film = _film(rfilter, pixel_format, border, crop)
    keep = pixel_format == "rgb"
    pos, value, weight, alpha, aovs = _samples(film, 1)
    aovs = aovs if keep else []

    block = film.create_block()
    ADIntegrator._splat_to_block(block, film, pos, value=value, weight=weight, alpha=alpha,
                                 aovs=aovs, wavelengths=[])
    film.put_block(block)
    image = film.develop()
    dr.forward_to(image, flags=dr.ADFlag.ClearNone)
    expected = np.array(dr.grad(image))
    film.clear()

    pos, value, weight, alpha, aovs = _samples(film, 1)
    aovs = aovs if keep else []
    values = film_derivative.channels(film, value, weight, alpha, aovs, [])
    dr.forward_to(pos, *values, flags=dr.ADFlag.ClearNone)
    got = np.array(film_derivative.splat_forward(film, pos, values))

    assert got.shape == expected.shape
    scale = np.abs(expected).max()
    assert scale > 1.0
    assert np.abs(got - expected).max() <= 1e-4 * scale


def test02_the_position_term_is_not_zero():
    """The comparison above sees the filter's slope: with the positions' derivative left
    out the two differ."""
    film = _film("gaussian", "rgb", False, False)
    results = []
    for moving in (True, False):
        pos, value, weight, alpha, aovs = _samples(film, 1)
        if not moving:
            pos = mi.Point2f(dr.detach(pos))
            dr.enable_grad(pos)
        values = film_derivative.channels(film, value, weight, alpha, aovs, [])
        dr.forward_to(pos, *values, flags=dr.ADFlag.ClearNone)
        results.append(np.array(film_derivative.splat_forward(film, pos, values)))
    full, without = results
    assert np.abs(full - without).max() > 0.1 * np.abs(full).max()
