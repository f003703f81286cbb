"""sdf_phong's hard shadows toward an area light on a native rectangle match Mitsuba's own
``direct`` integrator (issue 8, item 5): the shadow ray is occluded by what lies between,
never by the light's own surface."""

import mitsuba as mi
import pytest

from montecarlo import assert_equal_within_noise, renders

LIGHT = {"type": "rectangle",
         "to_world": mi.ScalarTransform4f().translate([0.5, 3.0, 0.0]).rotate([1, 0, 0], 90)
         .scale(0.6),
         "emitter": {"type": "area", "radiance": {"type": "rgb", "value": [6.0, 6.0, 6.0]}}}
SENSOR = {"type": "perspective", "fov": 50,
          "to_world": mi.ScalarTransform4f().look_at([0, 4, -4.5], [0, 0, 0.5], [0, 1, 0]),
          "film": {"type": "hdrfilm", "width": 48, "height": 48, "rfilter": {"type": "box"}}}
WHITE = {"type": "diffuse", "reflectance": {"type": "rgb", "value": [0.7, 0.7, 0.7]}}


def scene(sdf, integrator):
    if sdf:
        ball = {"type": "sdf_sphere", "center": [0.2, 0.8, 0.3], "radius": 0.6, "bsdf": WHITE}
        floor = {"type": "sdf_plane", "bsdf": WHITE}
    else:
        ball = {"type": "sphere", "center": [0.2, 0.8, 0.3], "radius": 0.6, "bsdf": WHITE}
        floor = {"type": "rectangle", "bsdf": WHITE,
                 "to_world": mi.ScalarTransform4f().rotate([1, 0, 0], -90).scale(50)}
    return mi.load_dict({"type": "scene", "integrator": integrator, "sensor": SENSOR,
                         "light": LIGHT, "ball": ball, "floor": floor})


@pytest.mark.parametrize("sdf", [True, False], ids=["sdf_shapes", "native_shapes"])
def test01_hard_shadow_matches_direct(sdf):
    phong = scene(sdf, {"type": "sdf_phong", "shadows": "hard", "ambient": 0.0})
    direct = scene(False, {"type": "direct", "emitter_samples": 1, "bsdf_samples": 0})
    assert_equal_within_noise(renders(phong, 16, 8), renders(direct, 16, 8, seed0=7))
