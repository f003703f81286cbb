"""sdf_octahedron: the regular octahedron abs(x) + abs(y) + abs(z) <= size, sphere-traced.

=========== ====== ==========================================
``size``    float  distance of its vertices from the centre, > 0 (1)
=========== ====== ==========================================

Plus the common SDF parameters (see ``sdf_shape``). Distance: exact
(``mitsdf.shapes.primitives.octahedron``). Always sphere-traced.

uv: Mitsuba's sphere parameterisation of the direction of q (as ``sdf_sphere``'s, local z
the pole): u = phi / (2 pi), v = theta / pi.

.. code-block:: xml

    <shape type="sdf_octahedron">
        <float name="size" value="0.7"/>
    </shape>
"""

import mitsuba as mi

from mitsdf.shapes import parameterisations, primitives
from mitsdf.shapes.model import Param, sdf_class


def _uv(q, size):
    return parameterisations.sphere(q, size)


SDFOctahedron = sdf_class(
    "sdf_octahedron", primitives.octahedron,
    params=(Param("size", "float", 1.0, positive=True),),
    bounds=lambda v: ([-v["size"]] * 3, [v["size"]] * 3), uv=_uv, doc=__doc__)

mi.register_shape("sdf_octahedron", SDFOctahedron)
