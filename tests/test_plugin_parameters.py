"""XML parameters: defaults, validation at load, nested bsdf, mi.traverse and edits."""

import numpy as np
import pytest

import mitsuba as mi

import mitsdf

RAY = mi.Ray3f(mi.Point3f(0, 0, -5), mi.Vector3f(0, 0, 1))


def load_xml(body):
    return mi.load_string(f'<scene version="3.0.0">{body}</scene>')


def shape_xml(kind, params=""):
    return load_xml(f'<shape type="{kind}" id="s">{params}</shape>')


def hit_t(scene, ray=RAY):
    return float(mitsdf.ray_intersect(scene, ray).t[0])


def test01_defaults_match_the_reference_table():
    # Default radius 1 -> hit at 4; default box 1 1 1 -> hit at 4; torus R=1 r=0.25 along y
    assert hit_t(shape_xml("sdf_sphere")) == pytest.approx(4.0, rel=1e-6)
    assert hit_t(shape_xml("sdf_box")) == pytest.approx(4.0, rel=1e-6)
    assert hit_t(shape_xml("sdf_ellipsoid")) == pytest.approx(4.0, rel=1e-5)
    down = mi.Ray3f(mi.Point3f(1, 5, 0), mi.Vector3f(0, -1, 0))
    assert hit_t(shape_xml("sdf_torus"), down) == pytest.approx(4.75, rel=1e-6)
    plane = shape_xml("sdf_plane")
    assert hit_t(plane, down) == pytest.approx(5.0, rel=1e-6)   # y = 0, normal +y


def test02_nested_bsdf_and_default_bsdf():
    s = load_xml('<shape type="sdf_sphere"><bsdf type="conductor"/></shape>')
    assert "Conductor" in str(mitsdf.sdf_shapes(s)[0].bsdf())
    s = shape_xml("sdf_sphere")
    assert "Diffuse" in str(mitsdf.sdf_shapes(s)[0].bsdf())


def test03_printable():
    s = shape_xml("sdf_torus", '<float name="distort_beta" value="0.1"/>')
    text = str(mitsdf.sdf_shapes(s)[0])
    assert "major_radius=1.0" in text and "beta=0.1" in text


BAD = [
    ("sdf_sphere", '<float name="radius" value="0"/>', "radius"),
    ("sdf_sphere", '<float name="radius" value="-2"/>', "radius"),
    ("sdf_sphere", '<float name="radius" value="nan"/>', "radius"),
    ("sdf_sphere", '<float name="radius" value="inf"/>', "radius"),
    ("sdf_sphere", '<point name="center" value="0, nan, 0"/>', "center"),
    ("sdf_box", '<vector name="half_extents" value="1, 0, 1"/>', "half_extents"),
    ("sdf_torus", '<float name="minor_radius" value="0"/>', "minor_radius"),
    ("sdf_torus", '<float name="major_radius" value="-1"/>', "major_radius"),
    ("sdf_ellipsoid", '<vector name="radii" value="1, 1, -1"/>', "radii"),
    ("sdf_plane", '<vector name="normal" value="0, 0, 0"/>', "normal"),
    ("sdf_plane", '<float name="offset" value="inf"/>', "offset"),
    ("sdf_sphere", '<string name="distort_axes" value="xw"/>', "distort_axes"),
    ("sdf_sphere", '<string name="distort_axes" value=""/>', "distort_axes"),
    ("sdf_sphere", '<float name="distort_alpha" value="nan"/>', "distort_alpha"),
    ("sdf_sphere", '<float name="distort_beta" value="inf"/>', "distort_beta"),
    ("sdf_sphere", '<float name="remap_gamma" value="0"/><float name="remap_delta" value="0.1"/>'
                   '<float name="remap_epsilon" value="0.2"/>', "remap_gamma"),
    ("sdf_sphere", '<float name="remap_gamma" value="0.1"/><float name="remap_delta" value="0.1"/>'
                   '<float name="remap_epsilon" value="0.1"/>', "remap_epsilon"),
    ("sdf_sphere", '<float name="remap_gamma" value="0.1"/>', "remap_delta"),
    ("sdf_sphere", '<float name="radiuss" value="1"/>', "radiuss"),
    ("sdf_box", '<float name="radius" value="1"/>', "radius"),
    ("sdf_sphere", '<string name="radius" value="big"/>', "radius"),
]


@pytest.mark.parametrize("kind,xml,param", BAD)
def test04_bad_values_fail_at_load_naming_plugin_and_parameter(kind, xml, param):
    with pytest.raises(Exception) as e:
        shape_xml(kind, xml)
    msg = str(e.value)
    assert kind in msg and f"'{param}'" in msg, msg


def test05_singular_to_world_is_refused():
    with pytest.raises(Exception, match=r"sdf_sphere: parameter 'to_world'"):
        shape_xml("sdf_sphere", '<transform name="to_world"><scale value="0"/></transform>')


def test06_traverse_exposes_and_edits_parameters():
    scene = shape_xml("sdf_sphere", '<float name="distort_beta" value="0"/>')
    params = mi.traverse(scene)
    for key in ("s.radius", "s.center", "s.to_world", "s.distort_alpha", "s.distort_beta",
                "s.bsdf.reflectance.value"):
        assert key in params, key
    assert hit_t(scene) == pytest.approx(4.0, rel=1e-6)
    params["s.radius"] = 2.0
    params.update()
    assert hit_t(scene) == pytest.approx(3.0, rel=1e-6)
    params["s.center"] = mi.Point3f(0, 0, 1)
    params.update()
    assert hit_t(scene) == pytest.approx(4.0, rel=1e-6)
    params["s.to_world"] = mi.Transform4f().translate([0, 0, -1])
    params.update()
    assert hit_t(scene) == pytest.approx(3.0, rel=1e-6)
    # The carrier's box follows the edits.
    assert np.allclose(np.array(scene.bbox().min), [-2, -2, -2], atol=0.01)
    # A second edit through the same SceneParameters still reaches the shape.
    params["s.radius"] = 1.0
    params.update()
    assert hit_t(scene) == pytest.approx(4.0, rel=1e-6)


def test07_bad_edit_is_refused():
    scene = shape_xml("sdf_sphere")
    params = mi.traverse(scene)
    params["s.radius"] = -1.0
    with pytest.raises(Exception, match="sdf_sphere: parameter 'radius'"):
        params.update()


def test08_enabling_distortion_by_edit_changes_the_surface():
    ray = mi.Ray3f(mi.Point3f(0.3, 0.2, -5), mi.Vector3f(0, 0, 1))
    scene = shape_xml("sdf_sphere", '<float name="distort_alpha" value="6"/>')
    params = mi.traverse(scene)
    before = hit_t(scene, ray)
    params["s.distort_beta"] = 0.25
    params.update()
    loaded = shape_xml("sdf_sphere", '<float name="distort_alpha" value="6"/>'
                                     '<float name="distort_beta" value="0.25"/>')
    assert hit_t(scene, ray) == pytest.approx(hit_t(loaded, ray), rel=1e-6)
    assert abs(hit_t(scene, ray) - before) > 1e-2


def test09_scene_bbox_is_the_shape_bounds():
    scene = shape_xml("sdf_box", '<vector name="half_extents" value="1, 2, 3"/>'
                                 '<point name="center" value="1, 0, 0"/>')
    bb = scene.bbox()
    assert np.allclose(np.array(bb.min), [0, -2, -3], atol=0.01)
    assert np.allclose(np.array(bb.max), [2, 2, 3], atol=0.01)
