"""sdf_ellipsoid: an axis-aligned ellipsoid (in its object frame), sphere-traced.

========== ====== ==================================
``radii``  vector semi-axes, each > 0 (1 1 1)
========== ====== ==================================

Plus the common SDF parameters (see ``sdf_shape``). Distance: a 1-Lipschitz *bound*, not the
seed's (Quilez's) approximation, which overestimates the distance by up to ~3000x at an axis
ratio of 1:100 and so lets rays step through the surface (see ``mitsdf.primitives``). The price
is slower convergence on very elongated ellipsoids.

.. code-block:: xml

    <shape type="sdf_ellipsoid">
        <vector name="radii" value="1, 0.5, 0.25"/>
    </shape>
"""

import mitsuba as mi

from mitsdf import primitives
from mitsdf.plugins.sdf_shape import Param, SDFShape


class SDFEllipsoid(SDFShape):
    PARAMS = (Param("radii", "vector", [1.0, 1.0, 1.0], positive=True),)

    def distance(self, q):
        return primitives.ellipsoid(q, self.kp["radii"])

    def local_bounds(self):
        r = self.values["radii"]
        return "box", [-v for v in r], list(r)


mi.register_shape("sdf_ellipsoid", SDFEllipsoid)
