"""Bad input to the BSDF, the skies and the integrator: refused at load, naming the plugin
and the parameter (the shapes' and the CLI's cases are in their own test files)."""

import numpy as np
import pytest

import mitsuba as mi

BAD = [
    ({"type": "phong", "diffuse_reflectance": {"type": "rgb", "value": [1.2, 0.1, 0.1]}},
     "phong", "diffuse_reflectance"),
    ({"type": "phong", "specular_reflectance": {"type": "rgb", "value": [-0.1, 0.1, 0.1]}},
     "phong", "specular_reflectance"),
    ({"type": "phong", "exponent": 0.0}, "phong", "exponent"),
    ({"type": "phong", "shininess": 3.0}, "phong", "shininess"),
    ({"type": "firework", "scale": 0.0}, "firework", "scale"),
    ({"type": "firework", "petals": -2.0}, "firework", "petals"),
    ({"type": "firework", "speed": float("nan")}, "firework", "speed"),
    ({"type": "firework", "base_color": {"type": "rgb", "value": [-1.0, 0.0, 0.0]}},
     "firework", "base_color"),
    ({"type": "ghost_sky", "ghost_colour": 1.0}, "ghost_sky", "ghost_colour"),
    ({"type": "ghost_sky", "time_offset": float("inf")}, "ghost_sky", "time_offset"),
    ({"type": "ghost_sky", "to_world": mi.ScalarTransform4f().scale([1.0, 0.0, 1.0])},
     "ghost_sky", "to_world"),
    ({"type": "sdf_phong", "shadow_max_steps": 0}, "sdf_phong", "shadow_max_steps"),
    ({"type": "sdf_phong", "fog_exponent": -3.0}, "sdf_phong", "fog_exponent"),
    ({"type": "sdf_phong", "fog_color": {"type": "rgb", "value": [-1.0, 0.0, 0.0]}},
     "sdf_phong", "fog_color"),
    ({"type": "sdf_phong", "epsilon_mode": "footprint"}, "sdf_phong", "epsilon_mode"),
    ({"type": "sdf_phong", "normals": "magic"}, "sdf_phong", "normals"),
    ({"type": "sdf_phong", "max_steps": 2.5}, "sdf_phong", "max_steps"),
    ({"type": "sdf_phong", "max_depth": 3}, "sdf_phong", "max_depth"),
    ({"type": "sdf_phong", "warp": 1.0}, "sdf_phong", "warp"),
    ({"type": "sdf_path", "warp_points": 0}, "sdf_path", "warp_points"),
    ({"type": "sdf_phong", "warp_epsilon": -1e-2}, "sdf_phong", "warp_epsilon"),
    ({"type": "sdf_path", "warp_grid": -0.5}, "sdf_path", "warp_grid"),
    ({"type": "sdf_path", "closed_form": 1}, "sdf_path", "closed_form"),
    # Mitsuba's SamplingIntegrator reads these; the AD render mitsdf's integrators use ignores
    # them, so they are refused rather than silently dropped.
    ({"type": "sdf_phong", "samples_per_pass": 16}, "sdf_phong", "samples_per_pass"),
    ({"type": "sdf_path", "timeout": 1.0}, "sdf_path", "timeout"),
]


@pytest.mark.parametrize("props,plugin,param", BAD, ids=[f"{p}-{q}" for _, p, q in BAD])
def test01_refused_naming_plugin_and_parameter(props, plugin, param):
    with pytest.raises(Exception) as e:
        mi.load_dict(props)
    msg = str(e.value)
    assert plugin in msg and param in msg, msg


def test02_nothing_half_loaded():
    """A scene with one bad shape is not loaded at all, and says which shape and parameter."""
    with pytest.raises(Exception, match="sdf_box: parameter 'half_extents' must have every "
                                        "component > 0"):
        mi.load_string('<scene version="3.0.0"><shape type="sdf_sphere"/>'
                       '<shape type="sdf_box"><vector name="half_extents" value="1, -1, 1"/>'
                       '</shape></scene>')


def test03_bad_sky_edit_is_refused():
    scene = mi.load_dict({"type": "scene", "sky": {"type": "firework"},
                          "integrator": {"type": "sdf_phong"}})
    params = mi.traverse(scene)
    key = next(k for k in params.keys() if k.endswith(".scale"))
    before = np.array(mi.render(scene, sensor=sensor(), spp=1))
    params[key] = -1.0
    with pytest.raises(Exception, match="firework: parameter 'scale'"):
        params.update()
    # Undone: the parameter and the picture are what they were.
    assert float(mi.traverse(scene)[key][0]) == 1.0
    assert np.array_equal(np.array(mi.render(scene, sensor=sensor(), spp=1)), before)


def test04_singular_sky_transform_edit_is_refused():
    """A to_world edit without an inverse is refused and undone (its local frame is the
    inverse: kernel_data.inverse would give infinities, where np.linalg.inv raised)."""
    scene = mi.load_dict({"type": "scene", "sky": {"type": "ghost_sky"},
                          "integrator": {"type": "sdf_phong"}})
    params = mi.traverse(scene)
    before = np.array(mi.render(scene, sensor=sensor(), spp=1))
    params["sky.to_world"] = mi.Transform4f(mi.ScalarTransform4f().scale([1.0, 1.0, 0.0]))
    with pytest.raises(Exception, match="ghost_sky: parameter 'to_world' must be invertible"):
        params.update()
    assert np.array_equal(np.array(mi.render(scene, sensor=sensor(), spp=1)), before)


def sensor():
    return mi.load_dict({"type": "perspective", "film": {"type": "hdrfilm", "width": 8,
                                                         "height": 8}})
