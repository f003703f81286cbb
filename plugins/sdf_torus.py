"""sdf_torus: a ring in the object frame's xz-plane around the y axis, sphere-traced.

================= ===== ======================================
``major_radius``  float radius of the ring, > 0 (1)
``minor_radius``  float radius of the tube, > 0 (0.25)
================= ===== ======================================

Plus the common SDF parameters (see ``sdf_shape``). Distance: exact. A minor radius larger
than the major one (a spindle torus) is accepted; its distance stays exact.

.. code-block:: xml

    <shape type="sdf_torus">
        <float name="major_radius" value="1"/>
        <float name="minor_radius" value="0.3"/>
    </shape>
"""

import mitsuba as mi

from mitsdf import primitives
from mitsdf.plugins.sdf_shape import Param, SDFShape


class SDFTorus(SDFShape):
    # The module docstring is the plugin's reference; help() on the class shows it too.
    __doc__ = __doc__

    PARAMS = (Param("major_radius", "float", 1.0, positive=True),
              Param("minor_radius", "float", 0.25, positive=True))

    @staticmethod
    def distance(q, params):
        return primitives.torus(q, params["major_radius"], params["minor_radius"])

    def local_bounds(self, values):
        R, r = values["major_radius"], values["minor_radius"]
        return "box", [-(R + r), -r, -(R + r)], [R + r, r, R + r]


mi.register_shape("sdf_torus", SDFTorus)
