"""sdf_plane: the infinite plane dot(normal, q) = offset, solid on the side opposite ``normal``.

============= ====== =============================================
``normal``    vector plane normal, not zero (0 1 0)
``offset``    float  the plane is dot(normal, q) = offset (0)
``uv_scale``  float  length of one unit of uv, > 0 (1)
============= ====== =============================================

Plus the common SDF parameters (see ``sdf_shape``). Distance: exact. Undistorted, the plane is
intersected in closed form (the tracer setting ``closed_form``, on by default); distorted, rays are clipped to the slab the
distortion can reach. Its carrier marks a single point of the plane in ``scene.bbox()``.

uv: coordinates in the plane, not wrapped (a bitmap with wrap mode ``repeat`` tiles it once
per ``uv_scale``): u = dot(q, s) / uv_scale and v = dot(q, t) / uv_scale, where (s, t) =
``mi.coordinate_system(n)`` for the unit normal n, so s x t = n and uv = (0, 0) at the plane's
point nearest the centre. For the normal +y, s = +x and t = -z: u = q_x / uv_scale, v =
-q_z / uv_scale. dp_du = to_world(uv_scale s), dp_dv = to_world(uv_scale t). Distorted, uv is
that of the hit point's projection onto the plane.

.. code-block:: xml

    <shape type="sdf_plane">
        <vector name="normal" value="0, 1, 0"/>
        <float name="offset" value="-1"/>
        <float name="uv_scale" value="0.5"/>
    </shape>
"""

import math

import drjit as dr
import mitsuba as mi

from mitsdf.platform.props import fail
from mitsdf.shapes import parameterisations, primitives
from mitsdf.shapes.model import Param, by_name, sdf_class
from mitsdf.trace import intersections


def _distance(q, normal, offset, uv_scale):
    inv_norm = dr.rsqrt(dr.squared_norm(normal))
    return primitives.plane(q, normal * inv_norm, offset * inv_norm)


def _uv(q, normal, offset, uv_scale):
    return parameterisations.plane(q, normal * dr.rsqrt(dr.squared_norm(normal)), uv_scale)


def _unit(n):
    norm = math.sqrt(sum(v * v for v in n))
    return [v / norm for v in n], norm


class SDFPlane(sdf_class(
        "sdf_plane", _distance,
        params=(Param("normal", "vector", [0.0, 1.0, 0.0]), Param("offset", "float", 0.0),
                Param("uv_scale", "float", 1.0, positive=True, differentiable=False)),
        bounds=None, exact=by_name(intersections.plane),  # undistorted: closed form
        uv=_uv)):
    # The plane has what a box-bounded primitive has not: a slab for bounds, a tighter
    # Lipschitz bound, and a check between parameters.
    __doc__ = __doc__

    def validate(self, values):
        if math.sqrt(sum(v * v for v in values["normal"])) == 0.0:
            fail(self.plugin, "normal", "must not be the zero vector")

    def lipschitz_bound(self, distortion, values):
        # The plane's distance is linear in q: a tighter bound than the map's (mitsdf.shapes.domain).
        return distortion.lipschitz(linear_normal=_unit(values["normal"])[0])

    def local_bounds(self, values):
        n, norm = _unit(values["normal"])
        return "slab", n, values["offset"] / norm


mi.register_shape("sdf_plane", SDFPlane)
