"""What the loader must not accept silently (issue 11), refused edits, the Mitsuba-shaped shape
methods and the kernel cache across loads."""

import subprocess
import sys

import drjit as dr
import mitsuba as mi
import pytest

import mitsdf
from mitsdf.platform.props import ParameterError

RAY = mi.Ray3f(mi.Point3f(0, 0, -5), mi.Vector3f(0, 0, 1))


def load_xml(body):
    return mi.load_string(f'<scene version="3.0.0">{body}</scene>')


@pytest.mark.parametrize("nested, part", [
    ('<emitter type="area"><rgb name="radiance" value="1"/></emitter>', "emitter"),
    ('<boolean name="flip_normals" value="true"/>', "flip_normals"),
    ('<medium type="homogeneous" name="interior"/>', "medium"),
    ('<medium type="homogeneous" name="exterior"/>', "medium"),
    ('<sensor type="irradiancemeter"/>', "sensor"),
    ('<boolean name="face_normals" value="true"/>', "face_normals"),
    ('<float name="silhouette_sampling_weight" value="2"/>', "silhouette_sampling_weight"),
])
@pytest.mark.parametrize("kind", ["sdf_sphere", "sdf_plane"])
def test01_unsupported_parts_are_refused_at_load(kind, nested, part):
    with pytest.raises(Exception) as e:
        load_xml(f'<shape type="{kind}">{nested}</shape>')
    text = str(e.value)
    assert f"{kind}: parameter '" in text and part in text, text


@pytest.mark.parametrize("key, bad", [("radius", -1.0), ("radius", float("nan")),
                                      ("center", mi.Point3f(float("inf"), 0, 0)),
                                      ("to_world", mi.Transform4f().scale([0, 1, 1]))])
def test02_a_refused_edit_leaves_the_previous_value(key, bad):
    scene = load_xml('<shape type="sdf_sphere" id="s"><float name="radius" value="0.5"/></shape>')
    params = mi.traverse(scene)
    before = str(params[f"s.{key}"])
    params[f"s.{key}"] = bad
    with pytest.raises(ParameterError, match=f"sdf_sphere: parameter '{key}'"):
        params.update()
    assert str(params[f"s.{key}"]) == before
    assert float(mitsdf.ray_intersect(scene, RAY).t[0]) == pytest.approx(4.5, rel=1e-6)
    # The shape keeps working with the next, valid edit.
    params["s.radius"] = 1.0
    params.update()
    assert float(mitsdf.ray_intersect(scene, RAY).t[0]) == pytest.approx(4.0, rel=1e-6)


def test03_shape_methods_mean_what_mitsubas_mean():
    scene = load_xml('<shape type="sdf_sphere" id="s"/><shape type="sphere" id="ref">'
                     '<point name="center" value="0, 3, 0"/></shape>')
    shape = mitsdf.sdf_shapes(scene)[0]
    ray = mi.Ray3f(mi.Point3f([0.0, 0.0, 0.0], [0.0, 0.5, 2.0], [-5.0, -5.0, -5.0]),
                   mi.Vector3f(0, 0, 1))
    pi = shape.ray_intersect_preliminary(ray, 0, True)    # Mitsuba's (ray, prim_index, active)
    assert dr.allclose(pi.t, [4.0, 5.0 - 0.75 ** 0.5, dr.inf], rtol=1e-5)
    assert list(pi.is_valid()) == [True, True, False]
    si = shape.compute_surface_interaction(ray, pi)
    assert list(si.is_valid()) == [True, True, False]
    n, p = si.n, si.p
    for i in range(2):
        assert dr.allclose(mi.Vector3f(n.x[i], n.y[i], n.z[i]),
                           mi.Vector3f(p.x[i], p.y[i], p.z[i]), atol=1e-4)
    assert shape.primitive_count() == 1
    bb = shape.bbox()
    assert dr.allclose(bb.min, -1.0, atol=0.01) and dr.allclose(bb.max, 1.0, atol=0.01)
    # Scene level: the SDF sphere and the native one, nearest first, as Scene's methods.
    up = mi.Ray3f(mi.Point3f(0, -5, 0), mi.Vector3f(0, 1, 0))
    down = mi.Ray3f(mi.Point3f(0, 9, 0), mi.Vector3f(0, -1, 0))
    assert mitsdf.ray_intersect_preliminary(scene, up).shape == mi.ShapePtr(shape)
    assert mitsdf.ray_intersect(scene, down).shape == mi.ShapePtr(scene.shapes()[
        [s.id() for s in scene.shapes()].index("ref")])
    short = mi.Ray3f(mi.Point3f(0, -5, 0), mi.Vector3f(0, 1, 0), 3.9, 0.0, [])
    assert not mitsdf.ray_test(scene, short)[0] and mitsdf.ray_test(scene, up)[0]


RELOAD = """
import gc, sys
import drjit as dr, mitsuba as mi
mi.set_variant("llvm_ad_rgb")
import mitsdf
body = sys.argv[1]
def kernels():
    scene = mi.load_string('<scene version="3.0.0">' + body + '</scene>')
    dr.kernel_history()  # clears it
    dr.eval(mi.render(scene, spp=1))
    return [(e["hash"], e["cache_hit"]) for e in dr.kernel_history()
            if e["type"] == dr.KernelType.JIT]
dr.set_flag(dr.JitFlag.KernelHistory, True)
first = kernels()
gc.collect()
again = kernels()
print([h for h, _ in first] == [h for h, _ in again] and all(c for _, c in again)
      or (first, again))
"""


def test04_loading_the_same_scene_again_compiles_nothing():
    # In a fresh process: instance ids (which Mitsuba's vcalls put in the kernel) depend on
    # every object alive in the process, for Mitsuba's own shapes as for ours, so only there
    # is "the same scene" the same kernel. Everything mitsdf adds (shape pointers, opaque
    # parameters made in one order) must then give the very kernel of the first load.
    body = ('<integrator type="sdf_phong"/><sensor type="perspective">'
            '<transform name="to_world"><lookat origin="0,0,-6" target="0,0,0" up="0,1,0"/>'
            '</transform><film type="hdrfilm"><integer name="width" value="16"/>'
            '<integer name="height" value="16"/></film></sensor>'
            '<emitter type="directional"><vector name="direction" value="0,-1,1"/></emitter>'
            + "".join(f'<shape type="sdf_sphere"><point name="center" value="{i - 1.5},0,0"/>'
                      f'<float name="radius" value="0.4"/><float name="distort_alpha" value="6"/>'
                      f'<float name="distort_beta" value="{0.05 * i}"/></shape>' for i in range(4)))
    r = subprocess.run([sys.executable, "-c", RELOAD, body], capture_output=True, text=True,
                       timeout=300)
    assert r.returncode == 0, r.stderr[-2000:]
    assert r.stdout.strip() == "True", r.stdout


def test05_instanced_sdf_shape_is_warned_about_by_the_query(monkeypatch):
    from mitsdf.trace import query
    monkeypatch.setattr(query, "_warned", set())    # ids of deleted scenes are reused
    logged = []
    monkeypatch.setattr(query.mi, "Log", lambda level, text: logged.append(text))
    scene = mi.load_dict({"type": "scene", "g": {"type": "shapegroup", "a": {"type": "sdf_sphere"}},
                          "i": {"type": "instance", "shapegroup": {"type": "ref", "id": "g"}}})
    mitsdf.ray_intersect(scene, RAY)
    assert id(scene) in query._warned
    mitsdf.ray_intersect(scene, RAY)
    assert len(logged) == 1 and "shapegroup are not supported" in logged[0]   # once
    plain = load_xml('<shape type="sdf_sphere"/>')
    mitsdf.ray_intersect(plain, RAY)
    assert id(plain) not in query._warned      # no instances: nothing to warn about
