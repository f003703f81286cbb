"""sdf_ellipsoid: an axis-aligned ellipsoid (in its object frame), sphere-traced.

========== ====== ==================================
``radii``  vector semi-axes, each > 0 (1 1 1)
========== ====== ==================================

Plus the common SDF parameters (see ``sdf_shape``). Distance: a 1-Lipschitz *bound*, not the
seed's (Quilez's) approximation, which overestimates the distance by up to ~3000x at an axis
ratio of 1:100 and so lets rays step through the surface (see ``mitsdf.primitives``). The price
is slower convergence on very elongated ellipsoids. Undistorted (no
distortion, no remap), it is intersected in closed form (``mitsdf.intersections``) unless
the tracer setting ``closed_form`` is false.

uv: the angles of ``sdf_sphere`` (Mitsuba's ``sphere``) of q / radii, the ellipsoid being the
unit sphere scaled by ``radii``: u = atan2(q_y / r_y, q_x / r_x) / (2 pi) in [0, 1), seam at
+x, and v = theta / pi in [0, 1], v = 0 at +z. dp_du and dp_dv are the sphere's (of the unit
sphere at q / radii) scaled by ``radii`` per axis, then mapped by to_world. Distorted, uv is
that of the direction of q / radii.

.. code-block:: xml

    <shape type="sdf_ellipsoid">
        <vector name="radii" value="1, 0.5, 0.25"/>
    </shape>
"""

import mitsuba as mi

from mitsdf import intersections, parameterisations, primitives
from mitsdf.plugins.sdf_shape import Param, SDFShape


class SDFEllipsoid(SDFShape):
    # The module docstring is the plugin's reference; help() on the class shows it too.
    __doc__ = __doc__

    PARAMS = (Param("radii", "vector", [1.0, 1.0, 1.0], positive=True),)

    @staticmethod
    def distance(q, params):
        return primitives.ellipsoid(q, params["radii"])

    exact_intersection = staticmethod(intersections.ellipsoid)  # undistorted: closed form

    @staticmethod
    def uv(q, params):
        return parameterisations.ellipsoid(q, params["radii"])

    def local_bounds(self, values):
        r = values["radii"]
        return "box", [-v for v in r], list(r)


mi.register_shape("sdf_ellipsoid", SDFEllipsoid)
