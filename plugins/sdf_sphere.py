"""sdf_sphere: a sphere, sphere-traced.

============ ===== ======================
``radius``   float radius, > 0 (1)
============ ===== ======================

Plus the parameters every SDF shape takes (``center``, ``to_world``, ``bsdf``, the
distortion and the remap; see ``sdf_shape``). Distance: exact.

.. code-block:: xml

    <shape type="sdf_sphere">
        <point name="center" value="0, 1, 0"/>
        <float name="radius" value="0.5"/>
        <bsdf type="diffuse"/>
    </shape>
"""

import mitsuba as mi

from mitsdf import primitives
from mitsdf.plugins.sdf_shape import Param, SDFShape


class SDFSphere(SDFShape):
    PARAMS = (Param("radius", "float", 1.0, positive=True),)

    def distance(self, q):
        return primitives.sphere(q, self.kp["radius"])

    def local_bounds(self):
        r = self.values["radius"]
        return "box", [-r] * 3, [r] * 3


mi.register_shape("sdf_sphere", SDFSphere)
