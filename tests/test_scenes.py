"""Every scene in scenes/ loads and renders small with finite values."""

import glob
import os

import drjit as dr
import numpy as np
import pytest

import mitsuba as mi

import mitsdf

SCENES = sorted(glob.glob(os.path.join(os.path.dirname(__file__), "..", "scenes", "*.xml")))


def test00_the_gallery_is_complete():
    assert len(SCENES) >= 20


@pytest.mark.parametrize("path", SCENES, ids=[os.path.basename(p) for p in SCENES])
def test01_scene_renders_small_and_finite(path):
    scene = mi.load_file(path, width="48", height="27", spp="1")
    img = np.array(mi.render(scene, spp=1))
    assert img.shape[:2] == (27, 48)
    assert np.isfinite(img).all()
    assert img.max() > 0.01                       # not a black frame
    assert len(mitsdf.sdf_shapes(scene)) >= 1


@pytest.mark.parametrize("path", SCENES, ids=[os.path.basename(p) for p in SCENES])
def test01b_scene_renders_with_sdf_path(path):
    """Every gallery scene is also a valid path-tracing scene (its phong BSDFs and skies
    included), smoke-tested small."""
    scene = mi.load_file(path, width="32", height="18", spp="1")
    integrator = mi.load_dict({"type": "sdf_path", "max_depth": 3})
    img = np.array(mi.render(scene, spp=1, integrator=integrator))
    assert img.shape[:2] == (18, 32)
    assert np.isfinite(img).all()
    assert img.max() > 0.01


def test02_shapes_sharing_a_bsdf_all_survive_loading():
    """Mitsuba's loader merges meshes with the same BSDF; the carriers must not be merged."""
    spheres = "".join(f'<shape type="sdf_sphere"><point name="center" value="{i}, 0, 0"/>'
                      f'<bsdf type="diffuse"/></shape>' for i in range(4))
    scene = mi.load_string(f'<scene version="3.0.0">{spheres}</scene>')
    assert len(mitsdf.sdf_shapes(scene)) == 4


def test03_renders_are_bit_identical():
    path = os.path.join(os.path.dirname(__file__), "..", "scenes", "showcase.xml")
    a = np.array(mi.render(mi.load_file(path, width="64", height="36"), spp=2, seed=3))
    b = np.array(mi.render(mi.load_file(path, width="64", height="36"), spp=2, seed=3))
    assert np.array_equal(a, b)


def _sdf_gradient_keys(scene, params):
    """The differentiable parameters of the scene's SDF shapes, as ``mi.traverse`` names them."""
    ids = {s.id() for s in mitsdf.sdf_shapes(scene)}
    return [k for k in params.keys()
            if k.split(".")[0] in ids
            and not (params.flags(k) & int(mi.ParamFlags.NonDifferentiable))]


@pytest.mark.parametrize("path", SCENES, ids=[os.path.basename(p) for p in SCENES])
def test04_gradients_are_finite_on_every_gallery_scene(path):
    """Reverse mode through the scene's own integrator with every differentiable SDF
    parameter enabled: every gradient finite, and some nonzero."""
    scene = mi.load_file(path, width="24", height="14", spp="1")
    params = mi.traverse(scene)
    keys = _sdf_gradient_keys(scene, params)
    assert keys
    for k in keys:
        dr.enable_grad(params[k])
    params.update()
    img = mi.render(scene, params, spp=1, seed=1)
    dr.backward(dr.sum(img, axis=None))
    grads = [np.array(dr.grad(params[k]).matrix if isinstance(params[k], mi.Transform4f)
                      else dr.grad(params[k])).ravel() for k in keys]
    flat = np.concatenate(grads)
    assert np.isfinite(flat).all(), [k for k, g in zip(keys, grads) if not np.isfinite(g).all()]
    assert np.abs(flat).max() > 0
