"""Bad input to composites, modifiers and the new primitives: refused at load with the plugin
and the parameter named (and nothing left half-built: the next load works), and a refused
mi.traverse edit leaves the old value."""

import math

import mitsuba as mi
import pytest

import mitsdf

S = {"type": "sdf_sphere"}


def load(shape):
    return mi.load_dict({"type": "scene", "s": shape})


@pytest.mark.parametrize("shape,plugin,parameter", [
    ({"type": "sdf_union", "smoothness": -0.1, "a": S}, "sdf_union", "smoothness"),
    ({"type": "sdf_union", "smoothness": math.nan, "a": S}, "sdf_union", "smoothness"),
    ({"type": "sdf_intersection"}, "sdf_intersection", "children"),
    ({"type": "sdf_difference", "a": S, "b": {"type": "sphere"}}, "sdf_difference", "b"),
    ({"type": "sdf_sphere", "repeat": [1, 0, 0], "repeat_count": [-1, 0, 0]}, "sdf_sphere",
     "repeat_count"),
    ({"type": "sdf_sphere", "repeat": [1, 0, 0], "repeat_count": [1.5, 0, 0]}, "sdf_sphere",
     "repeat_count"),
    ({"type": "sdf_box", "repeat": [-1, 0, 0]}, "sdf_box", "repeat"),
    ({"type": "sdf_box", "round": -0.1}, "sdf_box", "round"),
    ({"type": "sdf_torus", "onion": -0.1}, "sdf_torus", "onion"),
    ({"type": "sdf_box", "elongate": [0, -1, 0]}, "sdf_box", "elongate"),
    ({"type": "sdf_plane", "twist": 1.0}, "sdf_plane", "twist"),
    ({"type": "sdf_capsule", "a": [0, 1, 0], "b": [0, 1, 0]}, "sdf_capsule", "b"),
    ({"type": "sdf_cylinder", "radius": 0.0}, "sdf_cylinder", "radius"),
    ({"type": "sdf_cylinder", "half_height": -1.0}, "sdf_cylinder", "half_height"),
    ({"type": "sdf_cone", "half_height": 0.0}, "sdf_cone", "half_height"),
    ({"type": "sdf_cone", "radius_bottom": -0.1}, "sdf_cone", "radius_bottom"),
    ({"type": "sdf_cone", "radius_bottom": 0.0, "radius_top": 0.0}, "sdf_cone", "radius_top"),
    ({"type": "sdf_intersection", "a": S, "b": {"type": "sdf_sphere", "center": [5, 0, 0]}},
     "sdf_intersection", "children"),
])
def test01_refused_at_load_naming_plugin_and_parameter(shape, plugin, parameter):
    with pytest.raises(Exception) as e:
        load(shape)
    text = str(e.value)
    assert plugin in text and f"'{parameter}'" in text, text
    assert len(load({"type": "sdf_union", "a": S}).shapes()) == 1    # the next load works


@pytest.mark.parametrize("key,bad", [("s.smoothness", -1.0), ("s.child0.radius", -1.0),
                                     ("s.round", -0.5)])
def test02_a_refused_traverse_edit_leaves_the_old_value(key, bad):
    scene = load({"type": "sdf_union", "smoothness": 0.1, "a": {"type": "sdf_sphere", "radius": 0.5},
                  "b": {"type": "sdf_box", "center": [0.6, 0, 0]}})
    params = mi.traverse(scene)
    old = float(params[key][0])
    ray = mi.Ray3f(mi.Point3f(0, 0, -4), mi.Vector3f(0, 0, 1))
    t = mitsdf.ray_intersect(scene, ray).t[0]
    params[key] = bad
    with pytest.raises(Exception):
        params.update()
    assert float(params[key][0]) == old
    assert mitsdf.ray_intersect(scene, ray).t[0] == t
