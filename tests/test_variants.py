"""mitsdf on the spectral and mono variants, and its refusal of the variants it cannot serve.

The session runs on llvm_ad_rgb (conftest.py), so each other variant runs in one subprocess
that does all of its renders and prints their numbers as JSON; the RGB references are rendered
here. Images are small: what is checked is that the plugins work and upsample colours as
Mitsuba does, not their noise.
"""

import json
import os
import subprocess
import sys

import numpy as np
import pytest

import drjit as dr
import mitsuba as mi

ROOT = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))

# Shared by this process (llvm_ad_rgb) and the subprocesses: scene dictionaries of plain values.
SCENES = r'''
import mitsuba as mi

def sensor(res, origin=(0, 0, -4), target=(0, 0, 0)):
    return {"type": "perspective", "fov": 40,
            "to_world": mi.ScalarTransform4f().look_at(origin=list(origin), target=list(target),
                                                        up=[0, 1, 0]),
            "film": {"type": "hdrfilm", "width": res, "height": res, "rfilter": {"type": "box"}}}

def sky_scene(kind, integrator):
    # A sky behind two spheres, SDF and analytic: background and sky light alike.
    white = {"type": "phong", "diffuse_reflectance": {"type": "rgb", "value": 0.7}}
    return {"type": "scene", "integrator": integrator, "sky": {"type": kind, "scale": 0.5},
            "sensor": sensor(24),
            "a": {"type": "sdf_sphere", "center": [-0.6, 0, 0], "radius": 0.4, "bsdf": white},
            "b": {"type": "sphere", "center": [0.6, 0, 0], "radius": 0.4, "bsdf": white}}

def ambient_scene(ambient):
    # No light but the ambient term: a white sphere shows ambient * 0.8 where it is hit.
    return {"type": "scene",
            "integrator": {"type": "sdf_phong", "shadows": "none",
                           "ambient": {"type": "rgb", "value": ambient}},
            "sensor": sensor(16, origin=(0, 0, -3)),
            "s": {"type": "sdf_sphere", "radius": 1.2,
                  "bsdf": {"type": "diffuse", "reflectance": {"type": "rgb", "value": 0.8}}}}

def phong_scene():
    # Mitsuba's own path integrator through the phong BSDF, coloured k_d and k_s.
    return {"type": "scene", "integrator": {"type": "path", "max_depth": 3},
            "sensor": sensor(16, origin=(0, 0, -3)),
            "light": {"type": "point", "position": [0, 1, -3],
                      "intensity": {"type": "rgb", "value": 10}},
            "s": {"type": "sphere", "bsdf": {
                "type": "phong", "diffuse_reflectance": {"type": "rgb", "value": [0.6, 0.3, 0.1]},
                "specular_reflectance": {"type": "rgb", "value": [0.1, 0.3, 0.3]}}}}

RED = [1.0, 0.05, 0.05]
SKY_DIRS = [[0, 0, 1], [0.1, 0.05, 1], [0.2, -0.1, 1], [-0.25, 0.2, 1], [0, 0.3, -1]]
'''

# One subprocess per variant: every render of that variant, its means as JSON.
SCRIPT = SCENES + r'''
import json, sys
import numpy as np
import drjit as dr
mi.set_variant(sys.argv[1])
mi.set_log_level(mi.LogLevel.Error)     # mono's hdrfilm warns once per film that it is mono
import mitsdf

def render(scene, spp, integrator=None):
    kw = {} if integrator is None else {"integrator": integrator}
    img = np.array(mi.render(scene, spp=spp, seed=0, **kw))
    return img

out = {}
xml = open("scenes/crosscheck_sphere.xml").read()
res = dict(width="64", height="64")
both = mi.load_file("scenes/crosscheck_sphere.xml", **res)
native = mi.load_string(xml.replace('type="sdf_sphere"', 'type="sphere"'), **res)
for name, integ, spp in (("sdf_phong", None, 4),
                         ("sdf_path", {"type": "sdf_path", "max_depth": 3}, 16)):
    a = render(both, spp, integ and mi.load_dict(integ))
    b = render(native, spp, integ and mi.load_dict(integ))
    # The camera looks along +z: the SDF sphere (x < 0) is the image's right half.
    out[name] = {"sdf_half": float(a[:, 32:].mean()), "analytic_half": float(a[:, :32].mean()),
                 "native_same_half": float(b[:, 32:].mean()),
                 "finite": bool(np.isfinite(a).all())}

for kind in ("firework", "ghost_sky"):
    for integ in ({"type": "sdf_phong"}, {"type": "path", "max_depth": 3}):
        img = render(mi.load_dict(sky_scene(kind, integ)), 8)
        out[f"{kind}/{integ['type']}"] = {"mean": img.mean(axis=(0, 1)).tolist(),
                                          "finite": bool(np.isfinite(img).all())}
    # The sky's wavelengths sampling, through the film's conversion (sRGB or luminance).
    sky = mi.load_dict({"type": kind, "scale": 0.5})
    n = 40000
    sampler = mi.load_dict({"type": "independent"})
    sampler.seed(0, n * len(SKY_DIRS))
    d = np.repeat(np.array(SKY_DIRS, float) / np.linalg.norm(SKY_DIRS, axis=1)[:, None], n, 0)
    si = dr.zeros(mi.SurfaceInteraction3f, len(d))
    si.wi = -mi.Vector3f(d[:, 0], d[:, 1], d[:, 2])
    wav, w = sky.sample_wavelengths(si, sampler.next_1d())
    if mi.is_spectral:
        rgb = np.array(mi.spectrum_to_srgb(w, wav))
    else:
        rgb = np.array(w)
    out[f"{kind}/sample_wavelengths"] = rgb.reshape(-1, len(SKY_DIRS), n).mean(axis=2).tolist()

img = render(mi.load_dict(ambient_scene(RED)), 32)   # saturated: spectral noise
out["red_ambient"] = img[6:10, 6:10].mean(axis=(0, 1)).tolist()
img = render(mi.load_dict(phong_scene()), 16)
out["phong"] = {"mean": img.mean(axis=(0, 1)).tolist(), "finite": bool(np.isfinite(img).all())}
print("RESULT " + json.dumps(out))
'''

exec(SCENES)  # the scene builders, for the RGB references


def run(variant):
    r = subprocess.run([sys.executable, "-c", SCRIPT, variant], cwd=ROOT, capture_output=True,
                       text=True, timeout=900)
    assert r.returncode == 0, r.stderr[-3000:]
    # Mitsuba's log shares stdout (and its colour codes the line).
    return json.loads(r.stdout.rsplit("RESULT ", 1)[1])


_RESULTS = {}


@pytest.fixture(params=["llvm_ad_spectral", "llvm_ad_mono"], scope="module")
def variant(request):
    if request.param not in _RESULTS:
        _RESULTS[request.param] = run(request.param)
    return request.param, _RESULTS[request.param]


def to_variant(rgb, variant):
    """What the variant's film shows for an RGB colour: itself, or its luminance in mono."""
    rgb = np.asarray(rgb, float)
    if variant.endswith("mono"):
        return np.array([0.212671, 0.715160, 0.072169]) @ rgb[..., :3].T
    return rgb


def rgb_render(scene, spp):
    return np.array(mi.render(mi.load_dict(scene), spp=spp, seed=0))


@pytest.mark.parametrize("integrator", ["sdf_phong", "sdf_path"])
def test01_crosscheck_halves_agree(variant, integrator):
    name, out = variant
    r = out[integrator]
    assert r["finite"] and r["sdf_half"] > 0.05
    assert abs(r["sdf_half"] / r["analytic_half"] - 1) <= 0.02, r
    # Sharper: the SDF half against the same half with the sphere made analytic.
    assert abs(r["sdf_half"] / r["native_same_half"] - 1) <= 0.005, r


@pytest.mark.parametrize("kind", ["firework", "ghost_sky"])
@pytest.mark.parametrize("integrator", ["sdf_phong", "path"])
def test02_skies_render_as_in_rgb(variant, kind, integrator):
    name, out = variant
    r = out[f"{kind}/{integrator}"]
    assert r["finite"] and min(r["mean"]) > 1e-3, r
    integ = {"type": "sdf_phong"} if integrator == "sdf_phong" else {"type": "path",
                                                                       "max_depth": 3}
    ref = to_variant(rgb_render(sky_scene(kind, integ), 8).mean(axis=(0, 1)), name)
    # Emission upsampled with D65 (spectral) or as luminance (mono) keeps the colour.
    assert np.allclose(r["mean"], ref, rtol=0.04), (r["mean"], ref)


@pytest.mark.parametrize("kind", ["firework", "ghost_sky"])
def test03_sky_wavelength_sampling_is_unbiased(variant, kind):
    name, out = variant
    sky = mi.load_dict({"type": kind, "scale": 0.5})
    d = np.array(SKY_DIRS, float) / np.linalg.norm(SKY_DIRS, axis=1)[:, None]
    si = dr.zeros(mi.SurfaceInteraction3f, len(d))
    si.wi = -mi.Vector3f(d[:, 0], d[:, 1], d[:, 2])
    ref = to_variant(np.array(sky.eval(si)).T, name)           # the radiance, in RGB
    got = np.array(out[f"{kind}/sample_wavelengths"])           # channels x directions
    got = got[0] if name.endswith("mono") else got.T
    assert np.allclose(got, ref, rtol=0.03, atol=2e-3), (got, ref)


def test04_phong_renders_under_path(variant):
    name, out = variant
    r = out["phong"]
    assert r["finite"] and min(r["mean"]) > 1e-3, r
    ref = to_variant(rgb_render(phong_scene(), 16).mean(axis=(0, 1)), name)
    assert np.allclose(r["mean"], ref, rtol=0.1), (r["mean"], ref)


def test05_rgb_ambient_is_upsampled(variant):
    name, out = variant
    got = np.array(out["red_ambient"])
    if name.endswith("mono"):
        assert np.allclose(got, 0.8 * to_variant(RED, name), rtol=1e-3), got
    else:
        # D65-upsampled red light on a white (flat) reflectance renders red again.
        assert got[0] > 5 * max(got[1], got[2]), got
        assert np.allclose(got, 0.8 * np.array(RED), rtol=0.03, atol=3e-3), got


REFUSALS = r'''
import sys
import mitsuba as mi
mi.set_variant("llvm_ad_rgb")
import mitsdf
for v in ("scalar_rgb", "scalar_spectral", "llvm_ad_spectral_polarized", "cuda_ad_rgb_double"):
    try:
        mitsdf.register(v)
        print("accepted", v)
    except mitsdf.UnsupportedVariant as e:
        assert mi.variant() == "llvm_ad_rgb", mi.variant()    # the active variant is kept
        print(e)
'''


def test06_unsupported_variants_are_refused_in_one_line():
    r = subprocess.run([sys.executable, "-c",
                        "import mitsuba as mi; mi.set_variant('scalar_rgb'); import mitsdf"],
                       cwd=ROOT, capture_output=True, text=True, timeout=300)
    assert r.returncode != 0
    last = r.stderr.strip().splitlines()[-1]
    assert last.startswith("mitsdf.platform.llvm.UnsupportedVariant: mitsdf: Mitsuba variant "
                           "'scalar_rgb' is not supported"), r.stderr
    assert "llvm_ad_rgb, llvm_ad_spectral, llvm_ad_mono" in last
    assert "TypeError" not in r.stderr

    r = subprocess.run([sys.executable, "-c", REFUSALS], cwd=ROOT, capture_output=True,
                       text=True, timeout=300)
    assert r.returncode == 0, r.stderr
    lines = r.stdout.strip().splitlines()
    assert len(lines) == 4 and not any(line.startswith("accepted") for line in lines), lines
    assert all("llvm_ad_rgb, llvm_ad_spectral, llvm_ad_mono" in line for line in lines), lines


# In-process switches (issue 26): llvm_ad_rgb -> llvm_ad_spectral -> llvm_ad_rgb, with
# mitsdf.register() after each, in one subprocess. Each integrator renders a sphere (image and
# a warp reverse derivative) on each variant; the second rgb renders equal the first's.
SWITCH = SCENES + r'''
import json, sys
import numpy as np
import drjit as dr
mi.set_variant("llvm_ad_rgb")
import mitsdf

def scene(integrator):
    return {"type": "scene", "integrator": integrator, "sky": {"type": "constant"},
            "sensor": dict(sensor(12), film={"type": "hdrfilm", "width": 12, "height": 12,
                                             "rfilter": {"type": "gaussian"}}),
            "s": {"type": "sdf_sphere", "radius": 0.8}}

out = []
for variant in ("llvm_ad_rgb", "llvm_ad_spectral", "llvm_ad_rgb"):
    mi.set_variant(variant)
    mitsdf.register()
    row = {"variant": variant}
    for name in ("sdf_path", "sdf_phong"):
        sc = mi.load_dict(scene({"type": name, "warp": True}))
        row[name + "_class"] = type(sc.integrator()).__name__
        img = np.array(mi.render(sc, spp=2, seed=0))
        params = mi.traverse(sc)
        dr.enable_grad(params["s.radius"])
        params.update()
        dr.backward(dr.mean(mi.render(sc, params, spp=2, seed=0), axis=None))
        row[name] = [img.tolist(), float(dr.grad(params["s.radius"])[0])]
    out.append(row)
print("RESULT " + json.dumps(out))
'''


def test07_plugins_survive_an_in_process_variant_switch_and_back():
    r = subprocess.run([sys.executable, "-c", SWITCH], cwd=ROOT, capture_output=True,
                       text=True, timeout=900)
    assert r.returncode == 0, r.stderr[-3000:]
    rows = json.loads(r.stdout.rsplit("RESULT ", 1)[1])
    assert [row["variant"] for row in rows] == ["llvm_ad_rgb", "llvm_ad_spectral", "llvm_ad_rgb"]
    for name, cls in (("sdf_path", "SDFPath"), ("sdf_phong", "SDFPhong")):
        for row in rows:
            img, grad = np.array(row[name][0]), row[name][1]
            assert row[name + "_class"] == cls, row["variant"]
            assert np.isfinite(img).all() and np.isfinite(grad), (row["variant"], name)
            centre, corner = img[6, 6].mean(), img[0, 0].mean()
            assert abs(centre - corner) > 0.05, (row["variant"], name, centre, corner)
            assert grad != 0.0, (row["variant"], name)
        assert np.array_equal(rows[0][name][0], rows[2][name][0]), name
        # (the derivative sums by atomics: measured 1.3e-6 apart)
        assert rows[0][name][1] == pytest.approx(rows[2][name][1], rel=1e-5), name
