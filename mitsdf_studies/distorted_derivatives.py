"""Derivatives on a distorted shape against finite differences (issue 19's setting): a
distorted sdf_sphere (alpha 6, beta 0.1), diffuse, lit by a constant environment, through
``sdf_path`` at max_depth 2 with ``warp``, tent filter, 32x32. The derivative of
sum(image * W) (W a fixed smooth weight) with respect to ``distort_beta``, ``distort_alpha``
and ``radius``: forward mode at ``spp`` against central differences of renders at
``fd_spp``, each difference with the same seed for both sides, averaged over ``fd_seeds``
seeds (its standard error reported: the differences of one seed scatter by about 1% for
beta and radius and 6% for alpha at 2048 spp, the alpha derivative being small).

    python -m mitsdf_studies.distorted_derivatives

``mitsdf bench`` runs it as one of its parts; ``tests/test_distorted_derivatives.py`` checks
beta and radius at a smaller size.
"""

import statistics
import sys

import mitsuba as mi
import numpy as np

from mitsdf_studies import image_derivatives

RES = 32
KEYS = {"s.distort_beta": 1e-2, "s.distort_alpha": 5e-2, "s.radius": 2e-2}   # key -> FD step


def weights(res=RES):
    yy, xx = np.mgrid[0:res, 0:res] / res
    return ((0.3 + xx) * (1.0 + 0.3 * np.cos(2.0 * yy)))[..., None] * np.array([1.0, 0.8, 0.6])


def setting(integrator, shape, spp, res=RES, sampler="independent"):
    """The scene of this setting with ``integrator`` and ``shape`` (dicts): a constant
    environment, the camera on +z, a tent filter (shared by ``mitsdf_studies.silhouettes``)."""
    T = mi.ScalarTransform4f
    return mi.load_dict({
        "type": "scene", "integrator": integrator, "s": shape,
        "env": {"type": "constant", "radiance": {"type": "rgb", "value": 1.0}},
        "sensor": {"type": "perspective", "fov": 35,
                   "to_world": T().look_at([0, 0, 4], [0, 0, 0], [0, 1, 0]),
                   "film": {"type": "hdrfilm", "width": res, "height": res,
                            "pixel_format": "rgb", "rfilter": {"type": "tent"}},
                   "sampler": {"type": sampler, "sample_count": spp}}})


# The sphere's radius and centre and the sampler: the bench's workload, and issue 26's other
# one (a smaller sphere off centre, a stratified sampler), whose ripples hide more of the
# bounce rays' hemisphere.
WORKLOADS = {"bench": (0.8, [0.1, 0.05, 0.0], "independent"),
             "off_centre": (0.6, [0.25, -0.15, 0.0], "stratified")}


def scene(spp, res=RES, workload="bench", **integrator):
    radius, center, sampler = WORKLOADS[workload]
    return setting({"type": "sdf_path", "max_depth": 2, "warp": True, **integrator},
                   {"type": "sdf_sphere", "radius": radius, "center": center,
                    "distort_alpha": 6.0, "distort_beta": 0.1,
                    "bsdf": {"type": "diffuse", "reflectance": {"type": "rgb", "value": 0.3}}},
                   spp, res, sampler)


def finite_difference(key, seeds, spp, res=RES, workload="bench"):
    """Mean and standard error over ``seeds`` of (f(+h) - f(-h)) / 2h, each with one seed."""
    sc = scene(spp, res, workload)
    w = weights(res)
    values = [image_derivatives.finite_difference(sc, key, w, KEYS[key], seed, spp)
              for seed in seeds]
    err = statistics.stdev(values) / len(values) ** 0.5 if len(values) > 1 else float("nan")
    return statistics.fmean(values), err


def forward(key, seed, spp, res=RES, workload="bench", **integrator):
    """Forward-mode derivative of sum(image * W) along ``key`` (a fresh scene: a warp render
    leaves AD state that a second forward pass of the same scene trips over)."""
    sc = scene(spp, res, workload, **integrator)
    return image_derivatives.forward(sc, key, weights(res), seed, spp)


def run(spp=1024, fd_spp=2048, fd_seeds=(11, 12, 13, 14), tiny=False, progress=lambda s: None):
    if tiny:
        spp, fd_spp, fd_seeds = 16, 64, (11, 12)
    rows = {}
    for key in KEYS:
        fd, fd_err = finite_difference(key, fd_seeds, fd_spp)
        fwd = [forward(key, seed, spp) for seed in (7, 8)]
        value = statistics.fmean(fwd)
        rows[key] = {"warp": value, "warp_seeds": fwd, "fd": fd, "fd_stderr": fd_err,
                     "rel_error": abs(value - fd) / abs(fd)}
        progress(f"distorted derivatives: {key}")
    return {"res": RES, "spp": spp, "fd_spp": fd_spp, "fd_seeds": list(fd_seeds),
            "fd_steps": KEYS, "rows": rows}


def main():
    mi.set_variant("llvm_ad_rgb")
    import mitsdf
    mitsdf.register()
    out = run(progress=lambda s: sys.stderr.write(s + "\n"))
    for key, r in out["rows"].items():
        print(f"{key}: warp {r['warp']:.3f}, FD {r['fd']:.3f} +- {r['fd_stderr']:.3f}, "
              f"rel error {r['rel_error']:.3f}")


if __name__ == "__main__":
    main()
