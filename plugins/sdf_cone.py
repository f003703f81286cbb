"""sdf_cone: a capped cone (a frustum) along local y, sphere-traced.

=================== ====== ====================================================
``half_height``     float  half its length along y, > 0 (0.5)
``radius_bottom``   float  radius at y = -half_height, >= 0 (0.5)
``radius_top``      float  radius at y = +half_height, >= 0, not both 0 (0)
=================== ====== ====================================================

Plus the common SDF parameters (see ``sdf_shape``). Distance: exact (the meridian
trapezoid's, ``mitsdf.shapes.primitives.cone``). Always sphere-traced.

uv: as ``sdf_cylinder``'s: u the angle about y (0 along +z), v = (y + half_height) /
(2 half_height), caps at v = 0 and 1; dp_du = to_world(2 pi (y x r)), dp_dv =
to_world(2 half_height e_y).

.. code-block:: xml

    <shape type="sdf_cone">
        <float name="half_height" value="0.6"/>
        <float name="radius_bottom" value="0.5"/>
        <float name="radius_top" value="0.1"/>
    </shape>
"""

import mitsuba as mi

from mitsdf.platform.props import fail
from mitsdf.shapes import parameterisations, primitives
from mitsdf.shapes.model import Param, sdf_class


def _uv(q, half_height, radius_bottom, radius_top):
    return parameterisations.around_axis(q, mi.Vector3f(0.0, 1.0, 0.0),
                                         mi.Vector3f(0.0, -half_height, 0.0), 2.0 * half_height)


def _bounds(v):
    r = max(v["radius_bottom"], v["radius_top"])
    return [-r, -v["half_height"], -r], [r, v["half_height"], r]


class SDFCone(sdf_class(
        "sdf_cone", primitives.cone,
        params=(Param("half_height", "float", 0.5, positive=True),
                Param("radius_bottom", "float", 0.5), Param("radius_top", "float", 0.0)),
        bounds=_bounds, uv=_uv)):
    __doc__ = __doc__

    def validate(self, values):
        for name in ("radius_bottom", "radius_top"):
            if values[name] < 0.0:
                fail(self.plugin, name, f"must be >= 0 (got {values[name]})")
        if values["radius_bottom"] == 0.0 and values["radius_top"] == 0.0:
            fail(self.plugin, "radius_top", "must be > 0 where radius_bottom is 0 (a cone needs "
                 "a radius)")


mi.register_shape("sdf_cone", SDFCone)
