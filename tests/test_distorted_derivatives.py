"""Derivatives on a distorted shape (issue 19): a distorted sdf_sphere (alpha 6, beta 0.1),
diffuse, under a constant environment, sdf_path at max_depth 2 with warp, tent filter,
32x32 (``mitsdf_studies.distorted_derivatives``). d/d distort_beta of a weighted image sum,
forward mode against central finite differences (each of one seed for both sides, averaged
over four seeds; one seed's scatter by about 1.5%), within 3%. The radius and alpha are
measured in docs/bench by the same study with more seeds (alpha's derivative is small, the
ripples' motions cancelling, and its differences scatter by 6% per seed at 2048 spp).

Before the warp's points were moved to their cells' closest approach and the first bounce's
BSDF sample was warped, d/d distort_beta was 11% below the differences in this setting."""



import pytest

from mitsdf_studies import distorted_derivatives as dd


@pytest.mark.parametrize("workload", ["bench", "off_centre"])
def test01_distorted_sphere_derivative_matches_finite_differences(workload):
    """Both workloads of the study (``off_centre``: radius 0.6 off centre, a stratified
    sampler). Measured (fd 1024 spp x 4 seeds, forward 512 x 2): bench -362.7 vs FD -365.6
    (0.8%), off_centre -431.9 vs -438.0 (1.4%); before the first bounce's replay held its
    direction fixed in the world (plugins/sdf_path.py): 2.0% and 5.7%."""
    key = "s.distort_beta"
    fd, fd_err = dd.finite_difference(key, seeds=(11, 12, 13, 14), spp=1024, workload=workload)
    warp = 0.5 * (dd.forward(key, 7, 512, workload=workload)
                  + dd.forward(key, 8, 512, workload=workload))
    print(f"{workload}: warp {warp:.2f}, FD {fd:.2f} +- {fd_err:.2f}")
    assert abs(warp - fd) <= 0.03 * abs(fd), (warp, fd, fd_err)


def test02_without_the_warp_the_derivative_is_far_off():
    """The test above can fail: the interior terms alone miss most of the derivative."""
    fd, _ = dd.finite_difference("s.distort_beta", seeds=(11,), spp=256)
    plain = dd.forward("s.distort_beta", 7, 64, warp=False)
    assert abs(plain - fd) > 0.2 * abs(fd)
