"""Warp derivatives where SDF shapes' boxes overlap (issue 26): the fixed scenes of
``mitsdf_studies.overlap_derivatives`` (a sphere sunk into a box, a torus beside a box,
their boxes overlapping; a sphere inside a torus ring), at 48x48. The derivative of
sum(image * W) by ``sdf_path`` / ``sdf_phong`` with ``warp``, forward or reverse, against
central differences of the same loss, both averaged over four seeds; the tolerance is 10% of
the reference plus three standard errors measured from the seeds' spread, and the seeds
must agree (``_within``).

Before the fix (each point weighted by its own shape's distance alone, static shapes
absent from the field, direction fields' points down to the shading point) the first two
were off by factors of 5 to 40 on one seed and changed sign between seeds.
"""

import functools
import statistics

import mitsuba as mi
import numpy as np
import pytest

from mitsdf_studies import image_derivatives
from mitsdf_studies import overlap_derivatives as study

RES = 48
SPP = 64
FD_SPP = 512
SEEDS = (3, 4, 5, 6)


def _scene(case, warp, integrator, spp):
    return study.scene(case, spp, warp=warp, res=RES, integrator=integrator)


@functools.lru_cache(maxsize=None)
def _finite_differences(case, integrator):
    _, key, h = study.CASES[case]
    w = image_derivatives.weights(RES)
    return tuple(image_derivatives.finite_difference(_scene(case, False, integrator, FD_SPP), key,
                                                     w, h, seed + 50, FD_SPP) for seed in SEEDS)


def _derivatives(case, integrator, mode):
    _, key, _ = study.CASES[case]
    w = image_derivatives.weights(RES)
    fd = _finite_differences(case, integrator)
    fn = image_derivatives.forward if mode == "forward" else image_derivatives.reverse
    ad = [fn(_scene(case, True, integrator, SPP), key, w, seed) for seed in SEEDS]
    return ad, fd


def _within(ad, fd, rel=0.1):
    """The means within ``rel`` of the reference plus three standard errors of their
    difference, and the seeds agreeing: their spread at most ``rel`` of the reference (a
    few samples of 1e5, as the warp gave before, spread them by more than the mean)."""
    noise = (statistics.variance(ad) / len(ad) + statistics.variance(fd) / len(fd)) ** 0.5
    a, f = statistics.fmean(ad), statistics.fmean(fd)
    agree = statistics.stdev(ad) <= rel * abs(f)
    return agree and abs(a - f) <= rel * abs(f) + 3.0 * noise, (a, f, noise)


CASES = [("interpenetrating", "sdf_path", "forward"),
         ("interpenetrating", "sdf_phong", "reverse"),
         ("torus_beside_box", "sdf_path", "reverse"),
         ("torus_beside_box", "sdf_phong", "forward"),
         ("sphere_in_ring", "sdf_path", "forward")]


@pytest.mark.parametrize("case, integrator, mode", CASES, ids=["-".join(c) for c in CASES])
def test01_overlapping_boxes_match_finite_differences(case, integrator, mode):
    ad, fd = _derivatives(case, integrator, mode)
    ok, (a, f, noise) = _within(ad, fd)
    print(f"{case} {integrator} {mode}: warp {ad}, FD {fd} (noise {noise:.2f})")
    assert ok, (ad, fd, noise)


def test02_the_rule_fails_without_the_warp():
    """The same comparison on the plain derivative (no silhouettes) fails: the rule can."""
    _, key, _ = study.CASES["interpenetrating"]
    w = image_derivatives.weights(RES)
    fd = _finite_differences("interpenetrating", "sdf_phong")
    plain = [image_derivatives.forward(_scene("interpenetrating", False, "sdf_phong", SPP), key,
                                       w, seed) for seed in SEEDS]
    # A flat-shaded scene: all of its derivative is at the outline.
    assert np.all(np.abs(plain) < 0.2 * abs(statistics.fmean(fd))), plain
    assert not _within(plain, fd)[0]
