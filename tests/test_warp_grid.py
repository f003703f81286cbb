"""``warp_grid``: the primary rays' warp field at the nodes of a film grid, interpolated
(``mitsdf.diff.warp._grid_warp``), on the warp study's workload (a flat-shaded distorted sphere,
48x48, 16 spp, d/d distort_beta of a weighted image sum; ``mitsdf_studies.warp_trade``).

Its bias is O(g) against the per-sample field (warp_grid 0) of the same samples: the
derivative moves towards the per-sample one as the grid is refined, and stays within 2% of
finite differences at 0.25 px (measured: 1.1% at the default points and epsilon; docs/bench,
"Warp")."""

import drjit as dr
import mitsuba as mi
import numpy as np
import pytest

from mitsdf_studies import image_derivatives
from mitsdf_studies import warp_trade as wt

RES = 48
WEIGHTS = wt._weights(RES)
KEY = wt.KEY


def _scene(grid, **kw):
    return wt._scene(RES, warp=True, warp_grid=grid, **kw)


@pytest.fixture(scope="module")
def per_sample():
    return image_derivatives.forward(_scene(0.0), KEY, WEIGHTS, wt.SEED)


def test01_the_grid_converges_to_the_per_sample_field(per_sample):
    errors = [abs(image_derivatives.forward(_scene(g), KEY, WEIGHTS, wt.SEED) - per_sample)
              / abs(per_sample) for g in (0.5, 0.25, 0.125)]
    assert errors[0] > errors[1] > errors[2], errors
    assert errors[2] <= 5e-3, errors


def test02_within_two_percent_of_finite_differences_at_a_quarter_pixel():
    """Both sides are means over the study's four seeds: one seed's finite difference
    scatters over 596-621 here, its warp derivative by about 1%."""
    sc = _scene(0.25)
    fd = np.mean([image_derivatives.finite_difference(sc, KEY, WEIGHTS, wt.FD_H, s, wt.FD_SPP)
                  for s in wt.SEEDS])
    grid = np.mean([image_derivatives.forward(sc, KEY, WEIGHTS, s) for s in wt.SEEDS])
    assert abs(grid - fd) <= 0.02 * abs(fd), (grid, fd)


def test03_reverse_mode_agrees_with_forward_mode():
    sc = _scene(0.25)
    fwd = image_derivatives.forward(sc, KEY, WEIGHTS, wt.SEED)
    rev = image_derivatives.reverse(sc, KEY, WEIGHTS, wt.SEED)
    assert rev == pytest.approx(fwd, rel=1e-3)


def test04_a_grid_too_fine_for_memory_is_refused():
    sc = _scene(1e-3)
    with pytest.raises(ValueError, match="warp_grid 0.001 gives .* grid nodes"):
        image_derivatives.forward(sc, KEY, WEIGHTS, wt.SEED)


@pytest.mark.parametrize("border,crop", [(True, False), (False, True), (True, True)],
                         ids=["border", "crop", "border-crop"])
def test05_the_grid_covers_a_film_border_and_a_crop_window(border, crop):
    """The nodes span the sample positions of a film with ``sample_border`` and a crop
    window. Measured: -0.27% to -0.50% from the per-sample field. Checked to fail with the
    nodes placed from the film's origin instead of the crop offset (the field lands pixels
    away from the silhouette); a border left out only leaves its samples extrapolated, which
    this scene, whose sphere stays clear of the border, cannot see."""
    film = {"sample_border": border}
    if crop:
        film.update(crop_offset_x=8, crop_offset_y=4, crop_width=32, crop_height=36)
    w = WEIGHTS[:36, :32] if crop else WEIGHTS

    def derivative(grid):
        return image_derivatives.forward(_scene(grid, film=film), KEY, w, wt.SEED)
    per_sample, grid = derivative(0.0), derivative(0.25)
    assert abs(grid - per_sample) <= 0.01 * abs(per_sample), (grid, per_sample)
