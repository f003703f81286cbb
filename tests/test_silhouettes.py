"""Silhouette derivatives of primary rays: ``sdf_path`` and ``sdf_phong`` with ``warp``
(``mitsdf.diff.warp``).

A flat-looking scene: a grey diffuse sdf_sphere lit only by a constant environment (sdf_path)
or an ambient term (sdf_phong), the environment also the background (sphere ~0.3, background
1), so that nearly all of the derivative of the image is at the silhouette. Gaussian film filter, 48x48. The derivative of sum(image * W), W a
fixed smooth weight, is compared with central finite differences of high-spp renders (same
seed): within 10% with ``warp``; without it the derivative is far off (the test can fail).
"""

import drjit as dr
import mitsuba as mi
import numpy as np
import pytest

from mitsdf_studies import image_derivatives
import mitsdf
import mitsdf.shapes.primitives
from mitsdf_studies.image_derivatives import FD_SPP, RES, SEED, SPP, WEIGHTS

T = mi.ScalarTransform4f
FD_H = 3e-2


INTEGRATORS = {"sdf_path": {"type": "sdf_path", "max_depth": 2},
               "sdf_phong": {"type": "sdf_phong", "ambient": {"type": "rgb", "value": 1.0},
                             "shadows": "none"}}


def scene(warp, sensor="perspective", rfilter="gaussian", integrator="sdf_path",
          distort=False, shape=None):
    sens = {"type": sensor, "to_world": T().look_at([0, 0, 4], [0, 0, 0], [0, 1, 0]),
            "film": {"type": "hdrfilm", "width": RES, "height": RES, "pixel_format": "rgb",
                     "rfilter": {"type": rfilter}},
            "sampler": {"type": "independent", "sample_count": SPP}}
    if sensor == "perspective":
        sens["fov"] = 35
    else:
        sens["to_world"] = sens["to_world"] @ T().scale([1.3, 1.3, 1])
    return mi.load_dict({
        "type": "scene", "integrator": dict(INTEGRATORS[integrator], warp=warp),
        "s": shape or dict({"type": "sdf_sphere", "radius": 0.8, "center": [0.1, 0.05, 0.0],
                            "bsdf": {"type": "diffuse",
                                     "reflectance": {"type": "rgb", "value": 0.3}}},
                           **({"distort_alpha": 4.0, "distort_beta": 0.08} if distort else {})),
        "env": {"type": "constant", "radiance": {"type": "rgb", "value": 1.0}},
        "sensor": sens})


def finite_difference(sc, key, h=FD_H, seed=SEED):
    return image_derivatives.finite_difference(sc, key, WEIGHTS, h, seed, FD_SPP)


def forward(sc, key):
    return image_derivatives.forward(sc, key, WEIGHTS, SEED)


def reverse(sc, key):
    return image_derivatives.reverse(sc, key, WEIGHTS, SEED)


CASES = [("sdf_path", "perspective", "s.radius"), ("sdf_path", "perspective", "s.center"),
         ("sdf_path", "orthographic", "s.radius"), ("sdf_path", "perspective", "s.distort_beta"),
         ("sdf_phong", "perspective", "s.radius"), ("sdf_phong", "perspective", "s.center"),
         ("sdf_phong", "perspective", "s.distort_beta")]


@pytest.mark.parametrize("integrator, sensor, key", CASES, ids=["-".join(c) for c in CASES])
def test01_warp_matches_finite_differences(integrator, sensor, key):
    """On a distorted sphere (alpha 4, beta 0.08) for ``distort_beta``."""
    kw = dict(integrator=integrator, distort=key == "s.distort_beta")
    fd = finite_difference(scene(False, sensor, **kw), key)
    # The reference's own noise and step error: another seed and half the step.
    fd2 = finite_difference(scene(False, sensor, **kw), key, h=FD_H / 2, seed=SEED + 1)
    assert abs(fd2 - fd) <= 0.03 * abs(fd), (fd, fd2)
    ours = forward(scene(True, sensor, **kw), key)
    plain = forward(scene(False, sensor, **kw), key)
    print(f"{integrator} {sensor} {key}: FD {fd:.2f}, warp {ours:.2f}, no warp {plain:.2f}")
    assert abs(fd) > 100.0
    assert abs(ours - fd) <= 0.1 * abs(fd), (ours, fd)
    assert abs(plain) < 0.5 * abs(fd), (plain, fd)   # without the warp: far off


@pytest.mark.parametrize("integrator", sorted(INTEGRATORS))
def test02_reverse_equals_forward(integrator):
    """The same derivative in reverse and forward mode (render_backward / render_forward)."""
    rev = reverse(scene(True, integrator=integrator), "s.radius")
    fwd = forward(scene(True, integrator=integrator), "s.radius")
    assert abs(rev - fwd) <= 1e-3 * abs(fwd), (rev, fwd)


@pytest.mark.parametrize("integrator", sorted(INTEGRATORS))
def test03_primal_unchanged_and_box_filter_refused(integrator):
    a = np.array(mi.render(scene(True, integrator=integrator), seed=SEED))
    b = np.array(mi.render(scene(False, integrator=integrator), seed=SEED))
    # Equal up to rounding: the film's splats of neighbouring samples are added by atomics
    # in whichever order the threads reach them (seen: a rare last-bit difference).
    assert np.allclose(a, b, rtol=1e-6, atol=0), (np.abs(a - b).max(), (a != b).sum())
    sc = scene(True, rfilter="box", integrator=integrator)
    params = mi.traverse(sc)
    dr.enable_grad(params["s.radius"])
    params.update()
    image = mi.render(sc, params, seed=SEED)
    with pytest.raises(ValueError, match=f"{integrator}: warp needs a smooth reconstruction "
                       "filter"):
        dr.forward(params["s.radius"])
    del image   # kept alive until the forward pass has reached the render



def lit_scene(warp, integrator):
    """A sun-lit sphere (its shading varies over it) on a dim background: here the warped
    primary ray's own motion over the surface is a large part of the derivative (it nearly
    cancels the interior term), which the flat scene above does not test."""
    integ = dict(INTEGRATORS[integrator], warp=warp)
    if integrator == "sdf_phong":
        integ["ambient"] = [0.0, 0.0, 0.0]
    sc = {"type": "scene", "integrator": integ,
          "s": {"type": "sdf_sphere", "radius": 0.8, "center": [0.1, 0.05, 0.0],
                "bsdf": {"type": "diffuse", "reflectance": {"type": "rgb", "value": 0.5}}},
          "env": {"type": "constant", "radiance": {"type": "rgb", "value": 0.2}},
          "sun": {"type": "directional", "direction": [-0.4, -0.5, -1.0], "irradiance": 3.0},
          "sensor": {"type": "perspective", "fov": 35,
                     "to_world": T().look_at([0, 0, 4], [0, 0, 0], [0, 1, 0]),
                     "film": {"type": "hdrfilm", "width": RES, "height": RES,
                              "pixel_format": "rgb", "rfilter": {"type": "gaussian"}},
                     "sampler": {"type": "independent", "sample_count": SPP}}}
    return mi.load_dict(sc)


@pytest.mark.parametrize("integrator", sorted(INTEGRATORS))
def test04_warp_on_a_lit_sphere(integrator):
    """Forward and reverse mode within 10% of FD (and of each other within 1e-3) where the
    shading varies; the interior term alone is far off."""
    fd = finite_difference(lit_scene(False, integrator), "s.radius")
    fwd = forward(lit_scene(True, integrator), "s.radius")
    plain = forward(lit_scene(False, integrator), "s.radius")
    rev = reverse(lit_scene(True, integrator), "s.radius")
    print(f"lit {integrator}: FD {fd:.2f}, warp forward {fwd:.2f} reverse {rev:.2f}, "
          f"no warp {plain:.2f}")
    assert abs(fwd - fd) <= 0.1 * abs(fd), (fwd, fd)
    assert abs(rev - fwd) <= 1e-3 * abs(fwd), (rev, fwd)
    assert abs(plain - fd) > 0.2 * abs(fd), (plain, fd)


# ---- composites and user SDFs: the same warp, through their composed distance ---------------

def rounded_box(q, half, rounding):
    """A user's distance: a box's exact distance less a rounding radius."""
    return mitsdf.shapes.primitives.box(q, half) - rounding


mitsdf.register_sdf("test_silhouette_rounded_box", rounded_box,
                    params={"half": [0.45, 0.35, 0.3], "rounding": 0.15},
                    bounds=lambda v: ([-(h + v["rounding"]) for h in v["half"]],
                                      [h + v["rounding"] for h in v["half"]]))

GREY = {"type": "diffuse", "reflectance": {"type": "rgb", "value": 0.3}}
SHAPES = {
    "smooth_union": {"type": "sdf_union", "smoothness": 0.3, "bsdf": GREY,
                     "a": {"type": "sdf_sphere", "radius": 0.5, "center": [-0.35, 0.0, 0.0]},
                     "b": {"type": "sdf_sphere", "radius": 0.4, "center": [0.4, 0.1, 0.0]}},
    "user_sdf": {"type": "test_silhouette_rounded_box", "bsdf": GREY,
                 "to_world": T().rotate([0.3, 1.0, 0.2], 30.0)},
}
SHAPE_CASES = [("smooth_union", "s.smoothness"), ("smooth_union", "s.child0.radius"),
               ("user_sdf", "s.rounding")]


@pytest.mark.parametrize("shape, key", SHAPE_CASES, ids=["-".join(c) for c in SHAPE_CASES])
def test05_warp_on_composites_and_user_sdfs(shape, key):
    """A smooth union's smoothness and a child's radius, and a register_sdf shape's own
    parameter: the warp within 10% of finite differences (the rule of test01), the interior
    terms alone far off."""
    kw = dict(integrator="sdf_phong", shape=SHAPES[shape])
    fd = finite_difference(scene(False, **kw), key)
    fd2 = finite_difference(scene(False, **kw), key, h=FD_H / 2, seed=SEED + 1)
    assert abs(fd2 - fd) <= 0.03 * abs(fd), (fd, fd2)
    ours = forward(scene(True, **kw), key)
    plain = forward(scene(False, **kw), key)
    print(f"{shape} {key}: FD {fd:.2f}, warp {ours:.2f}, no warp {plain:.2f}")
    assert abs(fd) > 20.0
    assert abs(ours - fd) <= 0.1 * abs(fd), (ours, fd)
    assert abs(plain) < 0.5 * abs(fd), (plain, fd)


def test06_warp_matches_mitsubas_projective_sampling_on_the_analytic_sphere():
    """The undistorted sphere's radius derivative against a reference that shares no code with
    mitsdf: Mitsuba's ``prb_projective`` on its analytic ``sphere`` (``mitsdf_studies.silhouettes``,
    tent filter, 32x32). Measured at 64 spp over seeds 7 and 8: warp -1409.6 +- 8.4,
    prb_projective -1417.4 +- 2.0 (-0.55%); at 512 and 1024 spp over four seeds: -0.33% +-
    0.08% (docs/bench/silhouettes.md). The bound is 2%: over 3 standard errors of the
    difference at 64 spp, and twice the issue's 1% for the undistorted silhouettes."""
    from mitsdf_studies import silhouettes as sil
    warp = np.mean([sil.forward(sil.sdf_scene, sil.move_sdf, "radius", seed, 64)
                    for seed in (7, 8)])
    ref = np.mean([sil.forward(sil.native_scene, sil.move_native, "radius", seed, 64)
                   for seed in (7, 8)])
    assert abs(ref) > 1000.0
    assert abs(warp - ref) <= 0.02 * abs(ref), (warp, ref)


@pytest.mark.parametrize("integrator", INTEGRATORS)
def test07_only_a_bsdf_parameter_gives_the_plain_derivative(integrator):
    """With only a BSDF's parameter attached no silhouette moves: the warp's renders give the
    plain render's derivative, in both modes (forward mode raised here before: its traversal
    of the warp had nothing to follow)."""
    key = "s.bsdf.reflectance.value"
    plain = [f(scene(False, integrator=integrator), key) for f in (forward, reverse)]
    warped = [f(scene(True, integrator=integrator), key) for f in (forward, reverse)]
    assert plain[0] != 0.0
    assert warped == pytest.approx(plain, rel=1e-5)
