"""sdf_sphere: a sphere, sphere-traced.

============ ===== ======================
``radius``   float radius, > 0 (1)
============ ===== ======================

Plus the parameters every SDF shape takes (``center``, ``to_world``, ``bsdf``, the
distortion and the remap; see ``sdf_shape``). Distance: exact. Undistorted (no
distortion, no remap), it is intersected in closed form (``mitsdf.trace.intersections``), and its
soft shadow is the exact minimum of the penumbra term the march samples
(``mitsdf.trace.penumbras``), unless the tracer setting ``closed_form`` is false; its normals
are the distance's gradient in closed form, q / abs(q), equal to the AD gradient the other
shapes take (whatever ``closed_form``; ``normals`` "fd" keeps central differences).

uv: Mitsuba's ``sphere`` parameterisation, so that a texture maps onto ``sdf_sphere`` as onto a
``sphere`` of the same ``to_world``, ``center`` and ``radius``. With q = (inverse of
to_world)(p) - center, the object frame's z axis is the pole: u = phi / (2 pi), phi =
atan2(q_y, q_x) wrapped to [0, 2 pi), and v = theta / pi, theta = acos(q_z / abs(q)), so uv is
in [0, 1) x [0, 1] with the seam at +x. dp_du = to_world(2 pi (-q_y, q_x, 0)) and dp_dv =
to_world(pi (q_z cos phi, q_z sin phi, -sin(theta) abs(q))), as Mitsuba's (at a pole dp_du is
zero and dp_dv is along the object's +x). Distorted, uv is that of the direction of q (the
undistorted sphere's angles at the hit point).

.. code-block:: xml

    <shape type="sdf_sphere">
        <point name="center" value="0, 1, 0"/>
        <float name="radius" value="0.5"/>
        <bsdf type="diffuse"/>
    </shape>
"""

import mitsuba as mi

from mitsdf.shapes import parameterisations, primitives
from mitsdf.shapes.model import Param, by_name, sdf_class
from mitsdf.trace import intersections, penumbras

SDFSphere = sdf_class(
    "sdf_sphere", primitives.sphere,
    params=(Param("radius", "float", 1.0, positive=True),),
    bounds=lambda v: ([-v["radius"]] * 3, [v["radius"]] * 3),
    exact=by_name(intersections.sphere),  # undistorted: closed forms
    penumbra=by_name(penumbras.sphere), gradient=primitives.sphere_gradient,
    uv=parameterisations.sphere, doc=__doc__)

mi.register_shape("sdf_sphere", SDFSphere)
