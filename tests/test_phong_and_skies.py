"""The phong BSDF against Mitsuba's chi-square test; the skies' animation and sampling."""

import numpy as np
import pytest

import drjit as dr
import mitsuba as mi
from mitsuba.chi2 import BSDFAdapter, ChiSquareTest, SphericalDomain


@pytest.mark.parametrize("wi", [(0, 0, 1), (0.6, 0, 0.8), (0.94, 0.1, 0.31)])
@pytest.mark.parametrize("exponent", [3.0, 40.0])
def test01_phong_passes_chi2(wi, exponent, tmp_path, monkeypatch):
    monkeypatch.chdir(tmp_path)  # a failing ChiSquareTest dumps chi2_data.py into the cwd
    wi = [float(v) for v in np.array(wi) / np.linalg.norm(wi)]
    xml = ('<rgb name="diffuse_reflectance" value="0.5, 0.4, 0.3"/>'
           '<rgb name="specular_reflectance" value="0.4"/>'
           f'<float name="exponent" value="{exponent}"/>')
    sample, pdf = BSDFAdapter("phong", xml, wi=wi)
    chi2 = ChiSquareTest(domain=SphericalDomain(), sample_func=sample, pdf_func=pdf,
                         sample_dim=3)
    assert chi2.run()


def test02_phong_conserves_energy_and_refuses_more():
    with pytest.raises(Exception, match="phong: parameter 'specular_reflectance'"):
        mi.load_dict({"type": "phong", "diffuse_reflectance": {"type": "rgb", "value": 0.8},
                      "specular_reflectance": {"type": "rgb", "value": 0.4}})
    with pytest.raises(Exception, match="phong: parameter 'exponent'"):
        mi.load_dict({"type": "phong", "exponent": -1.0})
    # Albedo by Monte Carlo: at most k_d + k_s.
    bsdf = mi.load_dict({"type": "phong", "diffuse_reflectance": {"type": "rgb", "value": 0.6},
                         "specular_reflectance": {"type": "rgb", "value": 0.4}, "exponent": 10.0})
    n = 200000
    si = dr.zeros(mi.SurfaceInteraction3f, n)
    si.wi = mi.Vector3f(0, 0, 1)
    sampler = mi.load_dict({"type": "independent"})
    sampler.seed(1, n)
    _, w = bsdf.sample(mi.BSDFContext(), si, sampler.next_1d(), sampler.next_2d())
    albedo = float(np.mean(np.array(w)[:, 0]))
    assert 0.9 < albedo <= 1.0 + 0.01


def phong_at_mirror(bsdf):
    """f cos at wi = wo = the normal, where both lobes peak."""
    si = dr.zeros(mi.SurfaceInteraction3f)
    si.wi = mi.Vector3f(0, 0, 1)
    return np.array(bsdf.eval(mi.BSDFContext(), si, mi.Vector3f(0, 0, 1))).ravel()


def diffuse_fraction(bsdf, n=40000):
    si = dr.zeros(mi.SurfaceInteraction3f, n)
    si.wi = mi.Vector3f(0, 0, 1)
    sampler = mi.load_dict({"type": "independent"})
    sampler.seed(2, n)
    bs, _ = bsdf.sample(mi.BSDFContext(), si, sampler.next_1d(), sampler.next_2d())
    return float(np.mean(np.array(bs.sampled_component) == 0))


def load_phong():
    return mi.load_dict({"type": "phong", "diffuse_reflectance": {"type": "rgb", "value": 0.5},
                         "specular_reflectance": {"type": "rgb", "value": 0.3}})


@pytest.mark.parametrize("key,value,named", [
    ("specular_reflectance", 0.6, "specular_reflectance' plus diffuse_reflectance exceeds 1"),
    ("diffuse_reflectance.value", 0.8, "diffuse_reflectance' plus specular_reflectance exceeds 1"),
    ("specular_reflectance", -0.1, "specular_reflectance' must have components in"),
    ("diffuse_reflectance.value", float("nan"), "diffuse_reflectance' must have components in"),
])
def test06_phong_edit_is_checked_like_load_and_undone(key, value, named):
    bsdf = load_phong()
    params = mi.traverse(bsdf)
    old, f_old = np.array(params[key]), phong_at_mirror(bsdf)
    params[key] = mi.Color3f(value)
    with pytest.raises(Exception, match=f"phong: parameter '{named}"):
        params.update()
    assert np.array_equal(np.array(params[key]), old)       # reads its previous value
    assert np.array_equal(phong_at_mirror(bsdf), f_old)     # and the BSDF is the previous one


def test07_phong_valid_edit_changes_the_bsdf_and_its_sampling():
    bsdf = load_phong()
    assert abs(diffuse_fraction(bsdf) - 0.5 / 0.8) < 0.01
    params = mi.traverse(bsdf)
    params["diffuse_reflectance.value"] = mi.Color3f(0.2)
    params["specular_reflectance"] = mi.Color3f(0.5, 0.4, 0.3)
    params.update()
    n = 30.0                                                 # the default exponent
    expected = 0.2 / np.pi + np.array([0.5, 0.4, 0.3]) * (n + 2) / (2 * np.pi)
    assert np.allclose(phong_at_mirror(bsdf), expected, rtol=1e-5)
    assert abs(diffuse_fraction(bsdf) - 0.2 / 0.6) < 0.01   # the lobe choice follows the edit


def sky_radiance(kind, time, dirs, **params):
    emitter = mi.load_dict(dict({"type": kind}, **params))
    si = dr.zeros(mi.SurfaceInteraction3f, len(dirs))
    si.wi = -mi.Vector3f(dirs[:, 0], dirs[:, 1], dirs[:, 2])
    si.time = mi.Float(time)
    return np.array(emitter.eval(si))


@pytest.mark.parametrize("kind", ["firework", "ghost_sky"])
def test03_skies_change_with_time_and_repeat_for_the_same_time(kind):
    rng = np.random.default_rng(3)
    dirs = rng.normal(size=(4000, 3)) * [0.4, 0.4, 1] + [0, 0, 1.5]
    dirs /= np.linalg.norm(dirs, axis=1, keepdims=True)
    a = sky_radiance(kind, 0.0, dirs)
    b = sky_radiance(kind, 0.0, dirs)
    c = sky_radiance(kind, 2.0, dirs)
    assert np.array_equal(a, b)
    assert np.abs(a - c).mean() > 1e-2
    assert np.isfinite(a).all() and a.min() >= 0


@pytest.mark.parametrize("kind", ["firework", "ghost_sky"])
def test04_sky_is_the_environment_and_lights_the_path_integrator(kind):
    scene = mi.load_dict({
        "type": "scene", "integrator": {"type": "path", "max_depth": 3},
        "sky": {"type": kind},
        "ball": {"type": "sphere"},
        "sensor": {"type": "perspective", "to_world": mi.ScalarTransform4f().look_at(
            origin=[0, 0, -4], target=[0, 0, 0], up=[0, 1, 0]),
            "film": {"type": "hdrfilm", "width": 16, "height": 16}}})
    assert scene.environment() is not None
    img = np.array(mi.render(scene, spp=16))
    assert np.isfinite(img).all() and img[6:10, 6:10].mean() > 0   # the ball is lit by the sky


def test05_sky_sampling_is_consistent():
    emitter = mi.load_dict({"type": "firework"})
    n = 1000
    it = dr.zeros(mi.Interaction3f, n)
    sampler = mi.load_dict({"type": "independent"})
    sampler.seed(0, n)
    ds, w = emitter.sample_direction(it, sampler.next_2d())
    pdf = emitter.pdf_direction(it, ds)
    radiance = emitter.eval_direction(it, ds)
    assert np.allclose(np.array(pdf), 1 / (4 * np.pi))
    assert np.allclose(np.array(w), np.array(radiance) * 4 * np.pi, rtol=1e-5)


def test08_phong_specular_gradient_matches_finite_differences():
    """d eval / d k_s of the specular lobe (an independent check: eval is linear in k_s)."""
    import drjit as dr
    bsdf = mi.load_dict({"type": "phong", "specular_reflectance": 0.3, "exponent": 20.0})
    params = mi.traverse(bsdf)
    si = dr.zeros(mi.SurfaceInteraction3f)
    si.wi = dr.normalize(mi.Vector3f(0.2, 0.1, 1.0))
    wo = dr.normalize(mi.Vector3f(-0.2, -0.1, 1.0))

    def value(ks):
        params["specular_reflectance"] = mi.Color3f(ks)
        params.update()
        return float(bsdf.eval(mi.BSDFContext(), si, wo)[0][0])

    fd = (value(0.35) - value(0.25)) / 0.1
    ks = mi.Color3f(0.3)
    dr.enable_grad(ks)
    params["specular_reflectance"] = ks
    params.update()
    f = bsdf.eval(mi.BSDFContext(), si, wo)
    dr.backward(f[0])
    assert abs(float(dr.grad(params["specular_reflectance"])[0][0]) - fd) <= 1e-3 * abs(fd)


@pytest.mark.parametrize("key, bad", [("base_color", mi.Color3f(-0.1, 0.0, 0.0)),
                                      ("base_color", mi.Color3f(float("nan"), 0.0, 0.0))])
def test09_sky_colour_edits_are_checked_as_loads(key, bad):
    sky = mi.load_dict({"type": "firework"})
    params = mi.traverse(sky)
    params[key] = bad
    with pytest.raises(Exception, match=f"firework: parameter '{key}'"):
        params.update()
