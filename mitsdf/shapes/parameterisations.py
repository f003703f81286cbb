"""Surface parameterisations of the seed's primitives: uv and its derivatives, pure Dr.Jit.

Conventions, once for the module: each function takes ``q``, the centred local point (as in
``mitsdf.shapes.primitives``), and the primitive's parameters, and returns ``(uv, dp_du, dp_dv)``:
``uv`` a ``mi.Point2f``, and ``dp_du``, ``dp_dv`` the derivatives of the local surface point
with respect to u and v (``mi.Vector3f``, local frame; ``mitsdf.trace.shape_trace.surface_uv`` maps
them with to_world, as Mitsuba's shapes do). Each is the parameterisation of the *undistorted*
primitive, evaluated on the copy of its surface through q:

- **scaled copy** (sphere, ellipsoid, box): the primitive scaled about its centre until it
  passes through q; its uv depends on the direction of q only;
- **tube through q** (torus): the torus of the same ring whose tube passes through q;
- **parallel plane** (plane): the plane through q parallel to the primitive.

On the surface of an undistorted primitive the copy is the primitive itself. On a distorted
shape q lies on the distorted surface: uv is that of the undistorted primitive's copy through
the hit point, and dp_du, dp_dv are tangent to the copy, not necessarily to the distorted
surface (the shading frame is orthogonalised against the true normal).

Angles wrap to [0, 1): u = 1 - 1e-8 and u = 0 are the same seam.
"""

import math

import drjit as dr
import mitsuba as mi

TWO_PI = 2.0 * math.pi


def _turns(angle):
    """An angle in (-pi, pi] as a fraction of a turn in [0, 1)."""
    u = angle * (1.0 / TWO_PI)
    u = dr.select(u < 0.0, u + 1.0, u)
    return dr.select(u >= 1.0, u - 1.0, u)   # -tiny + 1 rounds to 1


def _angles(l):
    """Mitsuba's sphere parameterisation of the point l (any length; z is the pole):
    uv = (phi / 2 pi, theta / pi), phi = atan2(y, x) in [0, 2 pi), theta = acos(z / |l|),
    and the derivatives of |l| * (sin theta cos phi, sin theta sin phi, cos theta)."""
    rd = dr.sqrt(dr.fma(l.x, l.x, l.y * l.y))
    pole = rd == 0.0
    inv_rd = dr.rcp(dr.select(pole, 1.0, rd))
    uv = mi.Point2f(_turns(dr.atan2(l.y, l.x)), dr.atan2(rd, l.z) * (1.0 / math.pi))
    dp_du = mi.Vector3f(-l.y, l.x, 0.0) * TWO_PI
    dp_dv = mi.Vector3f(l.z * l.x * inv_rd, l.z * l.y * inv_rd, -rd) * math.pi
    # At a pole, Mitsuba's sphere takes dp_dv along +x.
    dp_dv = dr.select(pole, mi.Vector3f(math.pi * dr.abs(l.z), 0.0, 0.0), dp_dv)
    return uv, dp_du, dp_dv


def sphere(q, radius):
    """Mitsuba's ``sphere`` exactly: the spherical angles of q, local z the pole (v = 0 at +z,
    v = 1 at -z), u = 0 on the +x side of the seam, increasing toward +y."""
    return _angles(q)


def ellipsoid(q, radii):
    """The sphere's angles of q / radii: the ellipsoid is the unit sphere scaled by radii."""
    uv, du, dv = _angles(q / radii)
    return uv, du * radii, dv * radii


def torus(q, major_radius):
    """u: the angle around the y axis, 0 at +x, increasing toward +z; v: the angle around the
    tube, 0 on the outer equator, 1/4 on top (+y), 1/2 on the inner equator."""
    rxz = dr.sqrt(dr.fma(q.x, q.x, q.z * q.z))
    axis = rxz == 0.0
    inv = dr.rcp(dr.select(axis, 1.0, rxz))
    er = mi.Vector3f(dr.select(axis, 1.0, q.x * inv), 0.0, q.z * inv)   # toward q from the axis
    w = rxz - major_radius                                               # radial offset from the ring
    uv = mi.Point2f(_turns(dr.atan2(q.z, q.x)), _turns(dr.atan2(q.y, w)))
    dp_du = mi.Vector3f(-q.z, 0.0, q.x) * TWO_PI
    dp_dv = (mi.Vector3f(0.0, w, 0.0) - er * q.y) * TWO_PI
    return uv, dp_du, dp_dv


# Mitsuba's ``cube`` (src/shapes/cube.cpp): every face onto [0, 1]^2; per face (+x, -x, +y,
# -y, +z, -z), the axis and sign of u, then of v, in u = (1 + sign a) / 2 with a the face
# coordinate in [-1, 1].
BOX_FACES = {"+x": ((1, 1), (2, -1)), "-x": ((1, 1), (2, 1)),
             "+y": ((0, -1), (2, -1)), "-y": ((2, 1), (0, 1)),
             "+z": ((1, 1), (0, 1)), "-z": ((1, -1), (0, 1))}


def box(q, half_extents):
    """Mitsuba's ``cube`` scaled by half_extents: each face maps onto the whole [0, 1]^2 with
    the orientation of ``BOX_FACES``. The face is that of the largest |q_i| / half_extents_i."""
    b = half_extents
    a = mi.Vector3f(q.x / b.x, q.y / b.y, q.z / b.z)
    s = dr.maximum(dr.abs(a.x), dr.maximum(dr.abs(a.y), dr.abs(a.z)))
    s = dr.select(s > 0.0, s, 1.0)
    a = a / s                                    # on the scaled box: the face coordinate is +-1
    on_x = (dr.abs(a.x) >= dr.abs(a.y)) & (dr.abs(a.x) >= dr.abs(a.z))
    on_y = ~on_x & (dr.abs(a.y) >= dr.abs(a.z))
    uv, dp_du, dp_dv = mi.Point2f(0.0), mi.Vector3f(0.0), mi.Vector3f(0.0)
    for name, (u_axis, v_axis) in BOX_FACES.items():
        i = "xyz".index(name[1])
        face = (on_x if i == 0 else on_y if i == 1 else ~on_x & ~on_y) & (
            (a[i] > 0.0) if name[0] == "+" else (a[i] <= 0.0))
        coords, derivs = [], []
        for axis, sign in (u_axis, v_axis):
            coords.append(0.5 + 0.5 * sign * a[axis])
            e = [0.0, 0.0, 0.0]
            e[axis] = 1.0
            derivs.append(mi.Vector3f(e) * (2.0 * sign * s * b[axis]))
        uv = dr.select(face, mi.Point2f(*coords), uv)
        dp_du = dr.select(face, derivs[0], dp_du)
        dp_dv = dr.select(face, derivs[1], dp_dv)
    return uv, dp_du, dp_dv


def plane(q, unit_normal, uv_scale):
    """(dot(q, s), dot(q, t)) / uv_scale, not wrapped, where (s, t) =
    ``mi.coordinate_system(unit_normal)``: the origin is the plane's point nearest the centre,
    and for the normal +y, s = +x and t = -z (s x t = the normal)."""
    s, t = mi.coordinate_system(unit_normal)
    inv = dr.rcp(uv_scale)
    return mi.Point2f(dr.dot(q, s) * inv, dr.dot(q, t) * inv), s * uv_scale, t * uv_scale


def around_axis(q, axis, origin, length):
    """uv of a solid of revolution about the segment from ``origin`` along the unit ``axis``
    of ``length`` (capsule, cylinder, cone): u the angle about the axis (0 along s of
    ``mi.coordinate_system(axis)``, increasing toward its t), v = the point's position along
    the axis clamped to [0, 1] (the caps and a capsule's ends take v = 0 or 1);
    dp_du = 2 pi (axis x r), r the radial part, dp_dv = length * axis."""
    s, t = mi.coordinate_system(axis)
    rel = q - origin
    along = dr.dot(rel, axis)
    radial = rel - along * axis
    u = _turns(dr.atan2(dr.dot(radial, t), dr.dot(radial, s)))
    v = dr.clip(along / length, 0.0, 1.0)
    return mi.Point2f(u, v), dr.cross(axis, radial) * TWO_PI, axis * length
