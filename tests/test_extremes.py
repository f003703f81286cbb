"""Numerical stability at the extremes (the figures are in docs/extremes.md): no NaN, bounded
steps, agreement with float64 closed forms or dense references within the stated bounds."""

import numpy as np
import pytest

from mitsdf import extremes as E

STEP_CAP = 2 * 256   # two passes of the default cap: the most a ray can spend


def sane(r):
    assert r["nan"] == 0
    assert r["steps_max"] <= STEP_CAP


@pytest.mark.parametrize("radius,dist", [(1e-4, 3), (1e4, 3), (10.0, 10), (1e3, 10), (1e4, 10)])
def test01_scale(radius, dist):
    r = E.case_scale(radius, dist)
    sane(r)
    assert r["disagree"] == 0 and r["dt_p99"] <= 1e-4 and r["normal_p99"] <= 1e-3


def test02_far_from_the_origin():
    r = E.case_scale(1.0, 5, center=(1e4, 0.0, 0.0))
    sane(r)
    assert r["disagree"] == 0
    # float32 rounding of the ray origin at 1e4 is 1e-3 absolute; t is about 4 here.
    assert r["dt_max"] * 6.0 <= 8 * np.spacing(np.float32(1e4))
    assert r["normal_p99"] <= 5e-3


@pytest.mark.parametrize("deg", [0.5, 2, 10])
def test03_plane_grazing_is_exact(deg):
    r = E.case_plane_grazing(deg, distorted=False)
    sane(r)
    assert r["disagree"] == 0 and r["dt_max"] <= 1e-5 and r["steps_max"] == 0


@pytest.mark.parametrize("deg", [1, 5, 10])
def test04_rippled_plane_grazing(deg):
    r = E.case_plane_grazing(deg, distorted=True)
    sane(r)
    assert r["dt_p99"] <= 5e-4
    if deg >= 5:
        assert r["disagree"] <= 0.02


@pytest.mark.parametrize("kind", list(E.INSIDE))
def test05_rays_from_inside_report_the_exit(kind):
    r = E.case_inside(kind)
    sane(r)
    assert r["disagree"] == 0 and r["dt_max"] <= 1e-5 and r["normal_along_ray"] == 1.0


def test06_ray_from_inside_the_torus():
    r = E.case_torus_inside()
    sane(r)
    assert r["disagree"] == 0 and r["dt_p99"] <= 1e-5 and r["normal_along_ray"] == 1.0


def test07_extreme_settings():
    tiny = E.case_settings(epsilon=1e-9)
    sane(tiny)
    assert tiny["disagree"] == 0 and tiny["dt_p99"] <= 1e-5
    one = E.case_settings(max_steps=1)
    assert one["nan"] == 0 and one["hits"] == 0 and one["steps_max"] <= 2
    many = E.case_settings(max_steps=100000)
    sane(many)
    assert many["disagree"] == 0 and many["seconds"] < 30


@pytest.mark.parametrize("alpha,beta", [(4.0, 0.25), (6.0, 0.25), (50.0, 0.02)])
def test08_folding_distortions(alpha, beta):
    r = E.case_fold(alpha, beta)
    sane(r)
    assert r["disagree"] <= 0.005 and r["facing"] == 0


@pytest.mark.parametrize("kind", list(E.DEGENERATE))
def test09_degenerate_shapes(kind):
    r = E.case_degenerate(kind)
    sane(r)
    assert r["disagree"] <= 0.005 and r["dt_p99"] <= 1e-4


def test10_thin_torus():
    r = E.case_thin_torus()
    sane(r)
    assert r["tube_hits"] > 1000 and r["disagree"] <= 0.005 and r["dt_p99"] <= 1e-4
