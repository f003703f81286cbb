"""sdf_torus: a ring in the object frame's xz-plane around the y axis, sphere-traced.

================= ===== ======================================
``major_radius``  float radius of the ring, > 0 (1)
``minor_radius``  float radius of the tube, > 0 (0.25)
================= ===== ======================================

Plus the common SDF parameters (see ``sdf_shape``). Distance: exact. A minor radius larger
than the major one (a spindle torus) is accepted; its distance stays exact.

uv: the torus's two angles, each in [0, 1). u is the angle around the y axis, u =
atan2(q_z, q_x) / (2 pi) wrapped: 0 at +x, 1/4 at +z. v is the angle around the tube, v =
atan2(q_y, w) / (2 pi) wrapped, with w = sqrt(q_x^2 + q_z^2) - major_radius: 0 on the outer
equator, 1/4 on top (+y), 1/2 on the inner equator. dp_du = to_world(2 pi (-q_z, 0, q_x)) and
dp_dv = to_world(2 pi (w e_y - q_y e_r)), e_r the unit vector from the axis toward q in the
xz-plane. Distorted, uv is that of the torus of the same ring whose tube passes through q.

.. code-block:: xml

    <shape type="sdf_torus">
        <float name="major_radius" value="1"/>
        <float name="minor_radius" value="0.3"/>
    </shape>
"""

import mitsuba as mi

from mitsdf.shapes import parameterisations, primitives
from mitsdf.shapes.model import Param, sdf_class


def _bounds(v):
    R, r = v["major_radius"], v["minor_radius"]
    return [-(R + r), -r, -(R + r)], [R + r, r, R + r]


def _uv(q, major_radius, minor_radius):
    return parameterisations.torus(q, major_radius)


SDFTorus = sdf_class(
    "sdf_torus", primitives.torus,
    params=(Param("major_radius", "float", 1.0, positive=True),
            Param("minor_radius", "float", 0.25, positive=True)),
    bounds=_bounds, uv=_uv, doc=__doc__)

mi.register_shape("sdf_torus", SDFTorus)
