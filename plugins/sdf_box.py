"""sdf_box: an axis-aligned box (in its object frame), sphere-traced.

================= ====== ===========================
``half_extents``  vector half side lengths, each > 0 (1 1 1)
================= ====== ===========================

Plus the common SDF parameters (see ``sdf_shape``). Distance: exact.

.. code-block:: xml

    <shape type="sdf_box">
        <vector name="half_extents" value="1, 0.5, 0.5"/>
    </shape>
"""

import mitsuba as mi

from mitsdf import primitives
from mitsdf.plugins.sdf_shape import Param, SDFShape


class SDFBox(SDFShape):
    # The module docstring is the plugin's reference; help() on the class shows it too.
    __doc__ = __doc__

    PARAMS = (Param("half_extents", "vector", [1.0, 1.0, 1.0], positive=True),)

    @staticmethod
    def distance(q, params):
        return primitives.box(q, params["half_extents"])

    def local_bounds(self, values):
        b = values["half_extents"]
        return "box", [-v for v in b], list(b)


mi.register_shape("sdf_box", SDFBox)
