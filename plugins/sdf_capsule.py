"""sdf_capsule: the points within ``radius`` of the segment [a, b], sphere-traced.

============ ====== ================================================
``a``        point  one end of the segment (0 -0.5 0)
``b``        point  the other end, not equal to ``a`` (0 0.5 0)
``radius``   float  radius, > 0 (0.25)
============ ====== ================================================

Plus the common SDF parameters (see ``sdf_shape``). Distance: exact. Undistorted and
unmodified, it is intersected in closed form (``mitsdf.trace.intersections.capsule``: a tube and two
balls, in float64) unless the tracer setting ``closed_form`` is false.

uv: about the axis a -> b (``mitsdf.shapes.parameterisations.around_axis``): u the angle about it, 0
along s of ``mi.coordinate_system(axis)``, v the position along the segment in [0, 1] (the
hemispherical ends take v = 0 at a and 1 at b); dp_du = to_world(2 pi (axis x r)), r the
radial part of q, dp_dv = to_world(b - a).

.. code-block:: xml

    <shape type="sdf_capsule">
        <point name="a" value="-0.5, 0, 0"/>
        <point name="b" value="0.5, 0.2, 0"/>
        <float name="radius" value="0.2"/>
    </shape>
"""

import drjit as dr
import mitsuba as mi

from mitsdf.platform.props import fail
from mitsdf.shapes import parameterisations, primitives
from mitsdf.shapes.model import Param, by_name, sdf_class
from mitsdf.trace import intersections


def _bounds(v):
    a, b, r = v["a"], v["b"], v["radius"]
    return [min(x, y) - r for x, y in zip(a, b)], [max(x, y) + r for x, y in zip(a, b)]


def _uv(q, a, b, radius):
    axis = b - a
    length = dr.norm(axis)
    return parameterisations.around_axis(q, axis / length, a, length)


class SDFCapsule(sdf_class(
        "sdf_capsule", primitives.capsule,
        params=(Param("a", "vector", [0.0, -0.5, 0.0]), Param("b", "vector", [0.0, 0.5, 0.0]),
                Param("radius", "float", 0.25, positive=True)),
        bounds=_bounds, exact=by_name(intersections.capsule), uv=_uv)):
    __doc__ = __doc__

    def validate(self, values):
        if values["a"] == values["b"]:
            fail(self.plugin, "b", f"must differ from a (both {values['a']}): a capsule needs "
                 "a segment")


mi.register_shape("sdf_capsule", SDFCapsule)
