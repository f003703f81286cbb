"""sdf_ellipsoid: an axis-aligned ellipsoid (in its object frame), sphere-traced.

========== ====== ==================================
``radii``  vector semi-axes, each > 0 (1 1 1)
========== ====== ==================================

Plus the common SDF parameters (see ``sdf_shape``). Distance: a 1-Lipschitz *bound*, not the
seed's (Quilez's) approximation, which overestimates the distance by up to ~3000x at an axis
ratio of 1:100 and so lets rays step through the surface (see ``mitsdf.shapes.primitives``). The price
is slower convergence on very elongated ellipsoids. Undistorted (no
distortion, no remap), it is intersected in closed form (``mitsdf.trace.intersections``) unless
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

from mitsdf.shapes import parameterisations, primitives
from mitsdf.shapes.model import Param, by_name, sdf_class
from mitsdf.trace import intersections

SDFEllipsoid = sdf_class(
    "sdf_ellipsoid", primitives.ellipsoid,
    params=(Param("radii", "vector", [1.0, 1.0, 1.0], positive=True),),
    bounds=lambda v: ([-x for x in v["radii"]], v["radii"]),
    exact=by_name(intersections.ellipsoid),  # undistorted: closed form
    uv=parameterisations.ellipsoid, doc=__doc__)

mi.register_shape("sdf_ellipsoid", SDFEllipsoid)
