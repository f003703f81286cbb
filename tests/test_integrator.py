"""sdf_phong against Mitsuba's analytic sphere, soft-shadow penumbrae, fog, AOVs."""

import numpy as np
import pytest

import mitsuba as mi

T = mi.ScalarTransform4f


def scene_dict(shapes, integrator=None, res=(128, 128), emitters=None, origin=(0, 1.0, -6)):
    d = {
        "type": "scene",
        "integrator": integrator or {"type": "sdf_phong", "shadows": "hard"},
        "sensor": {"type": "perspective", "fov": 35,
                   "to_world": T().look_at(origin=list(origin), target=[0, 0, 0], up=[0, 1, 0]),
                   "sampler": {"type": "independent", "sample_count": 1},
                   "film": {"type": "hdrfilm", "width": res[0], "height": res[1],
                            "rfilter": {"type": "box"}}},
        "sun": {"type": "directional", "direction": [-0.4, -1, 0.6],
                "irradiance": {"type": "rgb", "value": 3.0}},
    }
    d.update(emitters or {})
    d.update(shapes)
    return d


def render(d, **kw):
    return np.array(mi.render(mi.load_dict(d), seed=0, **kw))


PHONG = {"type": "phong", "diffuse_reflectance": {"type": "rgb", "value": [0.6, 0.3, 0.2]},
         "specular_reflectance": {"type": "rgb", "value": [0.3, 0.3, 0.3]}, "exponent": 20.0}


@pytest.mark.parametrize("shadows", ["none", "hard"])
def test01_sdf_sphere_renders_like_the_analytic_sphere(shadows):
    floor = {"type": "rectangle", "to_world": T().translate([0, -1, 0]).rotate([1, 0, 0], -90).scale(6)}
    integ = {"type": "sdf_phong", "shadows": shadows}
    a = render(scene_dict({"s": {"type": "sdf_sphere", "bsdf": PHONG}, "floor": floor}, integ))
    b = render(scene_dict({"s": {"type": "sphere", "bsdf": PHONG}, "floor": floor}, integ))
    assert a.max() > 0.3                                           # something is lit
    rmse = np.sqrt(np.mean((a - b) ** 2))
    assert rmse <= 1e-3, rmse


def box_on_plane(shadows, k=8.0, res=(256, 64)):
    """A box above a plane, camera looking straight down; the penumbra edge crosses x."""
    integ = {"type": "sdf_phong", "shadows": shadows, "shadow_k": k,
             "ambient": {"type": "rgb", "value": 0.0}}
    shapes = {"box": {"type": "sdf_box", "center": [0, 1.5, 0], "half_extents": [0.5, 0.5, 2.0]},
              "floor": {"type": "sdf_plane", "bsdf": {"type": "diffuse"}}}
    d = scene_dict(shapes, integ, res=res, origin=(1.5, 8.0, 0.001))
    d["sensor"]["to_world"] = T().look_at(origin=[1.5, 8, 0], target=[1.5, 0, 0], up=[0, 0, 1])
    d["sun"] = {"type": "directional", "direction": [0.3, -1, 0], "irradiance": {"type": "rgb", "value": 1.0}}
    return render(d)


def test02_soft_shadow_penumbra_is_monotone():
    img = box_on_plane("soft")[:, :, 0]
    row = img[img.shape[0] // 2]
    # The scanline crosses the umbra into full light: the ramp must not band (no reversals).
    lit = row.max()
    ramp = (row > 0.02 * lit) & (row < 0.98 * lit)
    assert ramp.sum() >= 8, "the penumbra spans several pixels"
    idx = np.where(ramp)[0]
    seg = row[idx.min() - 1: idx.max() + 2]
    diffs = np.diff(seg)
    assert (diffs >= -1e-6 * lit).all() or (diffs <= 1e-6 * lit).all(), seg


def test03_large_shadow_k_tends_to_the_hard_shadow():
    hard = box_on_plane("hard")
    soft = box_on_plane("soft", k=1e4)
    assert np.mean(np.abs(hard - soft) > 0.05) < 2e-3


def test04_fog_matches_the_formula():
    density, exponent = 2e-3, 2.0
    integ = {"type": "sdf_phong", "shadows": "none", "fog_density": density,
             "fog_exponent": exponent, "fog_color": {"type": "rgb", "value": [0.2, 0.4, 0.6]},
             "aovs": "depth"}
    shapes = {"s": {"type": "sdf_sphere", "bsdf": PHONG}}
    clear = dict(integ, fog_density=0.0)
    a = render(scene_dict(shapes, integ, res=(64, 64)))
    b = render(scene_dict(shapes, clear, res=(64, 64)))
    depth = a[:, :, 3]
    hit = depth > 0
    f = np.exp(-density * depth[hit] ** exponent)[:, None]
    expected = b[:, :, :3][hit] * f + np.array([0.2, 0.4, 0.6]) * (1 - f)
    assert np.abs(a[:, :, :3][hit] - expected).max() < 1e-4
    assert np.allclose(a[~hit][:, :3], [0.2, 0.4, 0.6], atol=1e-6)   # misses: all fog


@pytest.mark.parametrize("closed_form", [False, True])
def test05_aovs_depth_normal_steps(closed_form):
    integ = {"type": "sdf_phong", "aovs": "depth,normal,steps", "closed_form": closed_form}
    img = render(scene_dict({"s": {"type": "sdf_sphere"}}, integ, res=(32, 32)))
    assert img.shape[2] == 3 + 5
    depth, normal, steps = img[:, :, 3], img[:, :, 4:7], img[:, :, 7]
    hit = depth > 0
    assert hit.any() and (~hit).any()
    assert np.allclose(np.linalg.norm(normal[hit], axis=1), 1, atol=1e-5)
    assert np.isfinite(img).all()
    if closed_form:   # the undistorted sphere is not marched
        assert (steps == 0).all()
    else:
        assert steps[hit].min() >= 1


def test06_missed_rays_see_the_environment():
    integ = {"type": "sdf_phong"}
    env = {"env": {"type": "constant", "radiance": {"type": "rgb", "value": [0.1, 0.2, 0.3]}}}
    img = render(scene_dict({"s": {"type": "sdf_sphere", "center": [0, 50, 0]}}, integ,
                            res=(8, 8), emitters=env))
    assert np.allclose(img[:, :, :3], [0.1, 0.2, 0.3], atol=1e-6)


def test07_no_self_shadow_acne_on_a_lit_sphere():
    """A sphere lit from the camera side: every visible point facing the light is unshadowed."""
    integ = {"type": "sdf_phong", "shadows": "soft", "ambient": {"type": "rgb", "value": 0.0},
             "aovs": "normal"}
    d = scene_dict({"s": {"type": "sdf_sphere", "bsdf": {"type": "diffuse"},
                          "distort_alpha": 6.0, "distort_beta": 0.1}}, integ, res=(96, 96))
    d["sun"]["direction"] = [0, -0.2, 1]
    shadowed = render(d)
    d["integrator"] = dict(integ, shadows="none")
    free = render(d)
    n = shadowed[:, :, 3:6]
    light = -np.array([0, -0.2, 1]) / np.linalg.norm([0, -0.2, 1])
    facing = (n @ light) > 0.5
    ratio = shadowed[:, :, 0][facing] / np.maximum(free[:, :, 0][facing], 1e-9)
    assert np.percentile(ratio, 1) > 0.97


BAD = [({"shadows": "soft-ish"}, "shadows"), ({"shadow_k": 0.0}, "shadow_k"),
       ({"fog_density": -1.0}, "fog_density"), ({"max_steps": 0}, "max_steps"),
       ({"relaxation": 2.5}, "relaxation"), ({"aovs": "depth,albedo"}, "aovs"),
       ({"bogus": 1.0}, "bogus")]


@pytest.mark.parametrize("extra,param", BAD)
def test08_bad_integrator_parameters(extra, param):
    with pytest.raises(Exception) as e:
        mi.load_dict(dict({"type": "sdf_phong"}, **extra))
    assert "sdf_phong" in str(e.value) and param in str(e.value), str(e.value)


def test_quality_presets_are_tracer_settings():
    from mitsdf.trace.tracer import PRESETS, TracerSettings
    for name in ("draft", "preview", "final"):
        for kind in ("sdf_phong", "sdf_path"):
            integ = mi.load_dict({"type": kind, "quality": name})
            assert integ.settings == TracerSettings.make(None, **PRESETS[name])
    # The presets themselves, as docs/bench measures them (not through PRESETS).
    draft = mi.load_dict({"type": "sdf_phong", "quality": "draft"}).settings
    assert (draft.epsilon, draft.newton_steps, draft.max_steps, draft.relaxation) == \
        (3e-3, 0, 128, 1.5)
    final = mi.load_dict({"type": "sdf_path", "quality": "final"}).settings
    assert (final.epsilon, final.newton_steps, final.max_steps) == (1e-4, 2, 1024)
    # Settings given beside a preset override it.
    integ = mi.load_dict({"type": "sdf_phong", "quality": "draft", "max_steps": 64})
    assert integ.settings.max_steps == 64 and integ.settings.newton_steps == 0
    with pytest.raises(Exception, match="sdf_path: parameter 'quality'"):
        mi.load_dict({"type": "sdf_path", "quality": "fast"})


def _env_scene(**integrator):
    return mi.load_dict({
        "type": "scene", "integrator": {"type": "sdf_phong", "shadows": "none", **integrator},
        "sensor": {"type": "perspective", "to_world": mi.ScalarTransform4f().look_at(
            [0, 0, -4], [0, 0, 0], [0, 1, 0]), "film": {"type": "hdrfilm", "width": 16,
                                                        "height": 16}},
        "env": {"type": "constant", "radiance": {"type": "rgb", "value": [0.5, 0.5, 0.5]}},
        "ball": {"type": "sdf_sphere", "radius": 0.5}})


def test_hide_emitters_hides_the_environment_as_path_does():
    shown = np.array(mi.render(_env_scene(), spp=1))
    hidden = np.array(mi.render(_env_scene(hide_emitters=True), spp=1))
    corner = (0, 0)
    assert shown[corner][0] == pytest.approx(0.5, rel=1e-5) and hidden[corner][0] == 0.0
    path = mi.render(_env_scene(), spp=1, integrator=mi.load_dict(
        {"type": "path", "hide_emitters": True}))
    assert np.array(path)[corner][0] == 0.0       # Mitsuba's own meaning of the property


def test_fog_edit_is_applied_and_checked():
    scene = _env_scene()
    before = np.array(mi.render(scene, spp=1))
    params = mi.traverse(scene)
    params["integrator.fog_density"] = 0.05
    params.update()
    foggy = np.array(mi.render(scene, spp=1))
    centre = (8, 8)
    assert foggy[centre][0] != pytest.approx(before[centre][0], rel=1e-3)
    params["integrator.fog_density"] = -1.0
    with pytest.raises(Exception, match="sdf_phong: parameter 'fog_density'"):
        params.update()
    assert float(params["integrator.fog_density"][0]) == pytest.approx(0.05)
