"""sdf_box: an axis-aligned box (in its object frame), sphere-traced.

================= ====== ===========================
``half_extents``  vector half side lengths, each > 0 (1 1 1)
================= ====== ===========================

Plus the common SDF parameters (see ``sdf_shape``). Distance: exact. Undistorted (no
distortion, no remap), it is intersected in closed form (``mitsdf.trace.intersections``) unless
the tracer setting ``closed_form`` is false.

uv: Mitsuba's ``cube`` layout, so that a texture maps onto ``sdf_box`` as onto a ``cube``
whose ``to_world`` is this one's times a scale by ``half_extents``: every face maps onto the
whole square [0, 1]^2 (the six faces share it, each showing the whole texture). With a =
q / half_extents in [-1, 1]^3 and the face that of the largest abs(a_i):

====== ============== ==============
face   u              v
====== ============== ==============
+x     (1 + a_y) / 2  (1 - a_z) / 2
-x     (1 + a_y) / 2  (1 + a_z) / 2
+y     (1 - a_x) / 2  (1 - a_z) / 2
-y     (1 + a_z) / 2  (1 + a_x) / 2
+z     (1 + a_y) / 2  (1 + a_x) / 2
-z     (1 - a_y) / 2  (1 + a_x) / 2
====== ============== ==============

dp_du and dp_dv are constant on a face: e.g. on +x, dp_du = to_world(2 b_y e_y) and dp_dv =
to_world(-2 b_z e_z), b = ``half_extents``. Distorted, a is first divided by its largest
abs(a_i) (the box scaled about its centre through the hit point), so uv stays in [0, 1]^2.

.. code-block:: xml

    <shape type="sdf_box">
        <vector name="half_extents" value="1, 0.5, 0.5"/>
    </shape>
"""

import mitsuba as mi

from mitsdf.shapes import parameterisations, primitives
from mitsdf.shapes.model import Param, by_name, sdf_class
from mitsdf.trace import intersections

SDFBox = sdf_class(
    "sdf_box", primitives.box,
    params=(Param("half_extents", "vector", [1.0, 1.0, 1.0], positive=True),),
    bounds=lambda v: ([-x for x in v["half_extents"]], v["half_extents"]),
    exact=by_name(intersections.box),  # undistorted: closed form
    uv=parameterisations.box, doc=__doc__)

mi.register_shape("sdf_box", SDFBox)
