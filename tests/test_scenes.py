"""Every scene in scenes/ loads and renders small with finite values."""

import glob
import os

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
