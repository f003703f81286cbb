"""sdf_cylinder: a capped cylinder along local y, sphere-traced.

================ ====== ==================================
``radius``       float  radius, > 0 (0.5)
``half_height``  float  half its length along y, > 0 (0.5)
================ ====== ==================================

Plus the common SDF parameters (see ``sdf_shape``). Distance: exact. Undistorted and
unmodified, it is intersected in closed form (``mitsdf.trace.intersections.cylinder``, float64)
unless the tracer setting ``closed_form`` is false.

uv: about the y axis (``mitsdf.shapes.parameterisations.around_axis``): u the angle about y, 0 along
+z (s of ``mi.coordinate_system(+y)``), v = (y + half_height) / (2 half_height); the caps take
v = 0 (bottom) and 1 (top) and the angle of the point; dp_du = to_world(2 pi (y x r)), r the
radial part of q, dp_dv = to_world(2 half_height e_y).

.. code-block:: xml

    <shape type="sdf_cylinder">
        <float name="radius" value="0.3"/>
        <float name="half_height" value="0.8"/>
    </shape>
"""

import mitsuba as mi

from mitsdf.shapes import parameterisations, primitives
from mitsdf.shapes.model import Param, by_name, sdf_class
from mitsdf.trace import intersections


def _uv(q, radius, half_height):
    return parameterisations.around_axis(q, mi.Vector3f(0.0, 1.0, 0.0),
                                         mi.Vector3f(0.0, -half_height, 0.0), 2.0 * half_height)


SDFCylinder = sdf_class(
    "sdf_cylinder", primitives.cylinder,
    params=(Param("radius", "float", 0.5, positive=True),
            Param("half_height", "float", 0.5, positive=True)),
    bounds=lambda v: ([-v["radius"], -v["half_height"], -v["radius"]],
                      [v["radius"], v["half_height"], v["radius"]]),
    exact=by_name(intersections.cylinder), uv=_uv, doc=__doc__)

mi.register_shape("sdf_cylinder", SDFCylinder)
