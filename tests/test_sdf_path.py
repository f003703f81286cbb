"""sdf_path (issue 8, section 2) renders what Mitsuba's ``path`` renders, within Monte Carlo
error (tests/montecarlo.py): on native shapes, on SDF shapes standing in for native ones (a
sphere-traced glass sphere included), under area, environment, point, spot, directional and
constant emitters, with every kind of BSDF, ``hide_emitters`` and ``max_depth`` 1; and its
forward-mode derivative of a diffuse reflectance on an SDF sphere matches finite differences."""

import drjit as dr
import mitsuba as mi
import numpy as np
import pytest

from mitsdf_studies.cornell import cornell_box, diffuse, rgb, sensor, wall
from montecarlo import assert_equal_within_noise, renders

T = mi.ScalarTransform4f
RUNS = 8
SPP = 16     # the configuration tests/test_montecarlo_rule.py shows the rule safe at


def cornell(sdf, integrator, light=True):
    return mi.load_dict(cornell_box(sdf, integrator, light=light))


def path(max_depth=5, **kw):
    return {"type": "path", "max_depth": max_depth, **kw}


def sdf_path(max_depth=5, **kw):
    return {"type": "sdf_path", "max_depth": max_depth, **kw}


def test01_native_cornell_box_matches_path():
    ours = cornell(False, sdf_path())
    theirs = cornell(False, path())
    assert_equal_within_noise(renders(ours, 16, RUNS), renders(theirs, 16, RUNS, seed0=7))


def test02_sdf_cornell_box_matches_path_on_native_shapes():
    ours = cornell(True, sdf_path())
    theirs = cornell(False, path())
    assert_equal_within_noise(renders(ours, 16, RUNS), renders(theirs, 16, RUNS, seed0=7))


# ---- an open stage: every BSDF on SDF spheres, environment and delta lights -----------------
def envmap_bitmap():
    """A small sky: bright above, a warm patch, dark below."""
    h, w = 16, 32
    v = (np.arange(h)[:, None] + 0.5) / h
    u = (np.arange(w)[None, :] + 0.5) / w
    img = np.zeros((h, w, 3), np.float32)
    img[...] = (0.2 + 1.5 * (1 - v))[..., None] * np.array([0.6, 0.8, 1.0], np.float32)
    img[(np.abs(u - 0.3) < 0.08) & (v < 0.3)] = [6.0, 4.0, 2.0]
    return mi.Bitmap(img)


def checker_bitmap(n=8):
    i, j = np.meshgrid(np.arange(n), np.arange(n), indexing="ij")
    c = np.where((i + j) % 2 == 0, 0.8, 0.2).astype(np.float32)
    return mi.Bitmap(np.stack([c, c * 0.9, c * 0.7], -1))


def textured(value):
    """A bitmap-textured parameter: a checker of ``value`` and 0.6 ``value`` (uv on SDF hits
    map it as on Mitsuba's sphere: tests/test_uv.py)."""
    i, j = np.meshgrid(np.arange(4), np.arange(4), indexing="ij")
    c = np.where((i + j) % 2 == 0, 1.0, 0.6)[..., None] * np.array(value, np.float32)
    return {"type": "bitmap", "bitmap": mi.Bitmap(c.astype(np.float32)), "filter_type": "nearest"}


ZOO = [
    {"type": "plastic", "diffuse_reflectance": rgb(0.2, 0.4, 0.7)},
    {"type": "roughplastic", "alpha": 0.15, "diffuse_reflectance": rgb(0.7, 0.3, 0.2)},
    {"type": "conductor", "material": "Cu"},
    {"type": "roughdielectric", "alpha": 0.2, "int_ior": 1.5},
    {"type": "thindielectric"},
    {"type": "twosided", "bsdf": {"type": "diffuse", "reflectance": textured(0.6)}},
    {"type": "blendbsdf", "weight": 0.4, "bsdf_0": diffuse(0.8, 0.2, 0.2),
     "bsdf_1": {"type": "roughconductor", "alpha": 0.3}},
    {"type": "dielectric", "int_ior": 1.33},
]


def stage(sdf, integrator, emitters, zoo=ZOO):
    d = {"type": "scene", "integrator": integrator,
         "sensor": sensor([0, 2.2, 5.0], [0, 0.3, 0], size=48, fov=45),
         "floor": {"type": "rectangle", "to_world": T().rotate([1, 0, 0], -90).scale(4),
                   "bsdf": {"type": "diffuse", "reflectance": {
                       "type": "bitmap", "bitmap": checker_bitmap(), "filter_type": "nearest"}}}}
    d.update(emitters)
    for k, bsdf in enumerate(zoo):
        c = [-1.8 + 1.2 * (k % 4), 0.5, -0.6 + 1.3 * (k // 4)]
        kind = "sdf_sphere" if sdf else "sphere"
        d[f"ball{k}"] = {"type": kind, "center": c, "radius": 0.5, "bsdf": bsdf}
    return mi.load_dict(d)


ENVMAP = {"sky": {"type": "envmap", "bitmap": envmap_bitmap()}}
POINT = {"lamp": {"type": "point", "position": [1.0, 3.0, 2.0], "intensity": rgb(25.0)}}
OTHERS = {"spot": {"type": "spot", "to_world": T().look_at([-2, 3, 2], [0, 0, 0], [0, 1, 0]),
                   "cutoff_angle": 35, "intensity": rgb(30.0)},
          "sun": {"type": "directional", "direction": [0.3, -1, -0.4], "irradiance": rgb(1.5)},
          "ambient": {"type": "constant", "radiance": rgb(0.3)}}


@pytest.mark.parametrize("emitters", [ENVMAP, POINT, OTHERS], ids=["envmap", "point",
                                                                    "spot_sun_constant"])
def test03_every_bsdf_on_sdf_spheres_matches_path(emitters):
    ours = stage(True, sdf_path(max_depth=6), emitters)
    theirs = stage(False, path(max_depth=6), emitters)
    assert_equal_within_noise(renders(ours, SPP, RUNS), renders(theirs, SPP, RUNS, seed0=7))


def test04_hide_emitters_and_max_depth_one_as_path():
    # The area light faces the camera: hidden, it shows the spheres behind it.
    light = {"panel": {"type": "rectangle",
                       "to_world": T().translate([0.3, 0.8, 1.5]).scale(0.6),
                       "emitter": {"type": "area", "radiance": rgb(3.0)}}}
    zoo = ZOO[:4]
    for kw in ({"hide_emitters": True}, {"max_depth": 1}):
        ours = stage(True, sdf_path(**{"max_depth": 4, **kw}), {**ENVMAP, **light}, zoo)
        theirs = stage(False, path(**{"max_depth": 4, **kw}), {**ENVMAP, **light}, zoo)
        a, b = renders(ours, SPP, RUNS), renders(theirs, SPP, RUNS, seed0=7)
        assert_equal_within_noise(a, b)
        if kw.get("hide_emitters"):
            assert a[:, :12].mean() < 0.05   # the sky at the top of the image, hidden
    # Both: nothing is left to see, for path as for sdf_path.
    kw = {"max_depth": 1, "hide_emitters": True}
    for scene in (stage(True, sdf_path(**kw), {**ENVMAP, **light}, zoo),
                  stage(False, path(**kw), {**ENVMAP, **light}, zoo)):
        assert np.array(mi.render(scene, spp=4)).max() == 0


def test05_max_depth_zero_is_black_and_bad_properties_are_refused():
    img = mi.render(cornell(True, sdf_path(max_depth=0)), spp=1)
    assert np.array(img).max() == 0
    for bad in ({"max_depth": -2}, {"rr_depth": 0}, {"max_depth": 2.5}, {"epsilon": -1.0},
                {"hide_emitters": 1}, {"shadows": "hard"}):
        with pytest.raises(Exception, match="sdf_path"):
            mi.load_dict({"type": "sdf_path", **bad})


# ---- forward-mode derivative of a BSDF parameter on an SDF shape -------------------------
KEY = "ball.bsdf.reflectance.value"


def gradient_scene():
    d = {"type": "scene", "integrator": sdf_path(max_depth=4, rr_depth=100),
         "sensor": sensor([0, 1, 3.6], [0, 0.5, 0]),
         "floor": wall(T().rotate([1, 0, 0], -90).scale(3), diffuse(0.6)),
         "back": wall(T().translate([0, 1, -1]).scale(3), diffuse(0.6)),
         "light": {"type": "rectangle",
                   "to_world": T().translate([0, 2.5, 0.5]).rotate([1, 0, 0], 90).scale(0.5),
                   "emitter": {"type": "area", "radiance": rgb(10.0)}},
         "sky": {"type": "constant", "radiance": rgb(0.2)},
         "ball": {"type": "sdf_sphere", "center": [0, 0.55, 0], "radius": 0.5,
                  "distort_alpha": 4.0, "distort_beta": 0.05, "bsdf": diffuse(0.5)}}
    return mi.load_dict(d)


def test06_reflectance_derivative_matches_central_difference():
    """d(image mean)/d rho (all three channels) of the distorted SDF sphere, forward mode vs
    the central difference (f(rho + h) - f(rho - h)) / 2h with the same seed.

    Without Russian roulette (rr_depth > max_depth) the diffuse sphere's sampling does not
    depend on rho, so with one seed both estimate the derivative of the same polynomial in
    rho. The FD's noise is measured over the seeds (its spread between seeds); the derivative
    must agree with it to 4 standard errors of the paired difference, plus the FD's truncation
    error h^2/6 f''' bounded by comparing the steps h and 2h."""
    scene = gradient_scene()
    integrator = scene.integrator()
    params = mi.traverse(scene)
    rho, h, spp = 0.5, 0.02, 8
    ad, fd, fd2 = [], [], []

    def mean_at(value, seed):
        params[KEY] = mi.Color3f(value)
        params.update()
        return float(np.mean(np.array(mi.render(scene, spp=spp, seed=seed))))

    seeds = range(0, 4000, 1000)
    for seed in seeds:
        params[KEY] = mi.Color3f(rho)
        dr.enable_grad(params[KEY])
        params.update()
        # The texture's copy of the value is derived from params[KEY]: push the tangent
        # there and cut the edge, as render_forward requires.
        dr.forward(params[KEY], dr.ADFlag.ClearEdges)
        grad = integrator.render_forward(scene, params, seed=seed, spp=spp)
        ad.append(float(np.mean(np.array(grad))))
        dr.disable_grad(params[KEY])
        fd.append((mean_at(rho + h, seed) - mean_at(rho - h, seed)) / (2 * h))
        fd2.append((mean_at(rho + 2 * h, seed) - mean_at(rho - 2 * h, seed)) / (4 * h))
    # Reverse mode (mi.render + dr.backward) gives the forward-mode value of the last seed.
    params[KEY] = mi.Color3f(rho)
    dr.enable_grad(params[KEY])
    params.update()
    img = mi.render(scene, params, spp=spp, seed=1, seed_grad=seeds[-1])
    dr.backward(dr.mean(img, axis=None))
    back = float(np.sum(np.array(dr.grad(params[KEY]))))
    dr.disable_grad(params[KEY])
    params.update()
    assert abs(back - ad[-1]) <= 1e-4 * abs(ad[-1]), (back, ad[-1])
    ad, fd, fd2 = map(np.array, (ad, fd, fd2))
    diff = ad - fd
    truncation = abs(np.mean(fd2 - fd)) / 3   # (FD(2h) - FD(h)) = 3 h^2/6 f'''
    tol = 4 * diff.std(ddof=1) / np.sqrt(len(diff)) + 2 * truncation + 1e-6 * abs(fd.mean())
    assert ad.mean() > 0.05
    assert abs(diff.mean()) <= tol, (ad, fd, fd2, tol)
    # The gradient is not trivially right: it is well away from zero compared to the seeds'
    # spread, and the tolerance is tight compared to the derivative itself.
    assert tol < 0.01 * abs(fd.mean()), (tol, fd.mean())
