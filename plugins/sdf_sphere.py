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
    # The module docstring is the plugin's reference; help() on the class shows it too.
    __doc__ = __doc__

    PARAMS = (Param("radius", "float", 1.0, positive=True),)

    @staticmethod
    def distance(q, params):
        return primitives.sphere(q, params["radius"])

    def local_bounds(self, values):
        r = values["radius"]
        return "box", [-r] * 3, [r] * 3


mi.register_shape("sdf_sphere", SDFSphere)
