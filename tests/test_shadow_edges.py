"""Shadow edges cast by SDF shapes: ``sdf_path`` with ``warp`` (``mitsdf.diff.warp.first_bounce_terms``).

An sdf_sphere (radius 0.5, 0.3 above a native floor) lit by a small spherical area light (a
native sphere, radius 0.15) casts a shadow onto the floor (a native rectangle); the camera
looks down at the tip of the shadow and sees only the floor (not the sphere, nor its warp
box, nor the light), so that the whole derivative of the image is at the shadow's penumbra.
Gaussian film filter, 48x48, max_depth 2. The derivative of sum(image * W), W a fixed smooth
weight, is compared with central finite differences of high-spp renders (same seed; their
noise shown small by a second step size and seed): within 10% with ``warp``; without it the
derivative is 0 (the floor is native: no interior term), so the test can fail. For scale,
Mitsuba's ``direct_projective`` on the same scene with a native sphere gave -2256 (radius)
and -1359 (centre x) against finite differences -2264 and -1358.
"""

import os
import re
import subprocess
import sys

import drjit as dr
import mitsuba as mi
import numpy as np
import pytest

from mitsdf_studies import image_derivatives
from mitsdf_studies.image_derivatives import FD_SPP, RES, SEED, SPP, WEIGHTS

T = mi.ScalarTransform4f
FD_H = 1e-2


def scene_dict(occluder, integrator):
    """The floor, the light and the camera around ``occluder``."""
    return {
        "type": "scene", "integrator": integrator, "s": occluder,
        "floor": {"type": "rectangle", "to_world": T().scale(3.0),
                  "bsdf": {"type": "diffuse", "reflectance": {"type": "rgb", "value": 0.5}}},
        "light": {"type": "sphere", "radius": 0.15, "center": [-1.0, 0.0, 2.5],
                  "emitter": {"type": "area", "radiance": {"type": "rgb", "value": 400.0}}},
        "sensor": {"type": "perspective", "fov": 26,
                   "to_world": T().look_at([1.6, 0, 3], [1.6, 0, 0], [0, 1, 0]),
                   "film": {"type": "hdrfilm", "width": RES, "height": RES,
                            "pixel_format": "rgb", "rfilter": {"type": "gaussian"}},
                   "sampler": {"type": "independent", "sample_count": SPP}}}


def scene(warp, distort=False):
    occluder = {"type": "sdf_sphere", "radius": 0.5, "center": [0.0, 0.0, 0.8],
                "bsdf": {"type": "diffuse"}}
    if distort:
        occluder.update(distort_alpha=3.0, distort_beta=0.05)
    return mi.load_dict(scene_dict(occluder, {"type": "sdf_path", "max_depth": 2,
                                              "warp": warp}))


def finite_difference(sc, key, h=FD_H, seed=SEED):
    return image_derivatives.finite_difference(sc, key, WEIGHTS, h, seed, FD_SPP)


def forward(sc, key):
    return image_derivatives.forward(sc, key, WEIGHTS, SEED)


CASES = [("s.radius", False), ("s.center", False), ("s.distort_beta", True)]


@pytest.mark.parametrize("key, distort", CASES, ids=[c[0] for c in CASES])
def test01_shadow_edges_match_finite_differences(key, distort):
    fd = finite_difference(scene(False, distort), key)
    fd2 = finite_difference(scene(False, distort), key, h=3 * FD_H, seed=SEED + 1)
    ours = forward(scene(True, distort), key)
    plain = forward(scene(False, distort), key)
    print(f"{key}: FD {fd:.1f} (h x3, other seed: {fd2:.1f}), warp {ours:.1f}, "
          f"no warp {plain:.1f}")
    assert abs(fd) > 500.0
    assert abs(fd2 - fd) <= 0.02 * abs(fd), (fd, fd2)    # the reference's own noise
    assert abs(ours - fd) <= 0.1 * abs(fd), (ours, fd)
    assert abs(plain) < 0.1 * abs(fd), (plain, fd)       # without the warp: far off


def test02_reverse_equals_forward():
    """The same derivative in reverse and forward mode (render_backward / render_forward)."""
    rev = image_derivatives.reverse(scene(True), "s.radius", WEIGHTS, SEED)
    fwd = forward(scene(True), "s.radius")
    assert abs(rev - fwd) <= 1e-3 * abs(fwd), (rev, fwd)


def test03_primal_unchanged():
    a = np.array(mi.render(scene(True), seed=SEED))
    b = np.array(mi.render(scene(False), seed=SEED))
    assert np.allclose(a, b, rtol=1e-6, atol=0), (np.abs(a - b).max(), (a != b).sum())
    # With gradients enabled too: the primal of a differentiable render is the plain one.
    sc = scene(True)
    params = mi.traverse(sc)
    dr.enable_grad(params["s.radius"])
    params.update()
    c = np.array(mi.render(sc, params, seed=SEED))
    assert np.allclose(c, b, rtol=1e-6, atol=0), (np.abs(c - b).max(), (c != b).sum())


def native_scene():
    """The same scene through Mitsuba's ``direct_projective`` with a native sphere of the same
    size, radius and centre carried by ``to_world`` (a native sphere's only parameter). The
    film's ``sample_border`` that Mitsuba's warning suggests is left off: with it the
    derivative measured -2639 against finite differences of -2264 (without: -2255)."""
    return mi.load_dict(scene_dict({"type": "sphere", "bsdf": {"type": "diffuse"}},
                                   {"type": "direct_projective"}))


@pytest.fixture(scope="module")
def direct_projective():
    """Mitsuba's ``direct_projective`` derivatives of the native scene, by key. They run in a
    process of their own, both keys in one (one interpreter start): ``direct_projective``
    leaves AD state behind that makes later forward-mode renders in the process fail
    ("forward-propagate derivatives across edge ... outside of the current dr.isolate_grad()
    scope"; after its reverse mode this also hits Mitsuba's own ``prb``)."""
    code = (f"import sys; sys.path.insert(0, {os.path.dirname(__file__)!r})\n"
            "import mitsuba as mi; mi.set_variant('llvm_ad_rgb')\n"
            "import test_shadow_edges as t\n"
            "for key in ('radius', 'center.x'):\n"
            "    print('derivative', key, t.direct_projective_derivative(key))\n")
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True,
                         check=True)
    # Mitsuba's log lines (colour codes and all) share the stream.
    return {key: float(value) for key, value in re.findall(r"derivative (\S+) (\S+)", out.stdout)}


# Both keys on one pytest-xdist worker: on two, each would run the module fixture's 60-second
# subprocess.
@pytest.mark.xdist_group("direct_projective")
@pytest.mark.parametrize("key", ["radius", "center.x"])
def test04_matches_mitsubas_direct_projective(key, direct_projective):
    """The undistorted sdf_sphere's whole derivative (here all of it at the shadow edge)
    against Mitsuba's projective-sampling ``direct_projective`` on a native sphere of the
    same size and place: within 5%, both in forward mode at the same spp."""
    theirs = direct_projective[key]
    ours = image_derivatives.forward(scene(True), "s.radius" if key == "radius" else "s.center",
                                     WEIGHTS, SEED, spp=64)
    print(f"{key}: direct_projective {theirs:.1f}, sdf_path warp {ours:.1f}")
    assert abs(theirs) > 500.0
    assert abs(ours - theirs) <= 0.05 * abs(theirs), (ours, theirs)


def direct_projective_derivative(key):
    """d sum(image * W) / d (radius or centre x) of the native scene, forward mode, 64 spp."""
    sc = native_scene()
    params = mi.traverse(sc)
    theta = mi.Float(0.0)
    dr.enable_grad(theta)
    r = 0.5 + (theta if key == "radius" else 0.0)
    x = theta if key == "center.x" else 0.0
    params["s.to_world"] = mi.Transform4f().translate(mi.Vector3f(x, 0.0, 0.8)).scale(r)
    params.update()
    image = mi.render(sc, params, seed=SEED, spp=64)
    dr.forward(theta)
    return float(np.sum(np.array(dr.grad(image), np.float64) * WEIGHTS))
