"""Distance functions of the seed's primitives: pure Dr.Jit kernels.

Conventions, once for the module: ``q`` is the point in the primitive's own frame (the
primitive is centred on the origin, y is up), sizes are radii and half-extents, and every
function returns a signed value that is negative inside the solid. Each is labelled:

- **exact**: the Euclidean signed distance (1-Lipschitz, |grad| = 1 almost everywhere);
- **bound**: a 1-Lipschitz lower bound of the distance that vanishes exactly on the surface.

Either is safe to sphere-trace with: a step of the returned value never crosses the surface.
Formulas from Inigo Quilez, "distance functions" (iquilezles.org), unless noted.
"""

import drjit as dr
import mitsuba as mi


def safe_norm(v):
    """|v| with a finite, nonzero AD gradient down to v = 0 (box faces, torus axis, centre).

    sqrt's derivative is infinite at 0 and squares of tiny components flush to zero, which
    would give NaN or zero normals right on a box face. Below 1e-15 the max-norm stands in: it
    differs from |v| by at most sqrt(3) there, far below any tolerance, and keeps a direction.
    """
    n2 = dr.squared_norm(v)
    small = n2 < 1e-30
    inf_norm = dr.abs(v[0])
    for i in range(1, len(v)):
        inf_norm = dr.maximum(inf_norm, dr.abs(v[i]))
    return dr.select(small, inf_norm, dr.sqrt(dr.select(small, 1.0, n2)))


def sphere(q, radius):
    """exact."""
    return safe_norm(q) - radius


def sphere_gradient(q, radius):
    """The gradient of ``sphere``: q / |q| (0 at q = 0, where AD of ``safe_norm``'s max-norm
    gives an axis: no surface point is there)."""
    n2 = dr.squared_norm(q)
    return q * dr.select(n2 > 0.0, dr.rsqrt(n2), 0.0)


def box(q, half_extents):
    """exact (Quilez sdBox): outside distance plus the inside distance to the nearest face."""
    d = dr.abs(q) - half_extents
    outside = safe_norm(dr.maximum(d, 0.0))
    inside = dr.minimum(dr.maximum(d.x, dr.maximum(d.y, d.z)), 0.0)
    return outside + inside


def torus(q, major_radius, minor_radius):
    """exact: distance to the ring of radius ``major_radius`` in the xz-plane, minus the tube."""
    ring = safe_norm(mi.Vector2f(q.x, q.z)) - major_radius
    return safe_norm(mi.Vector2f(ring, q.y)) - minor_radius


def ellipsoid(q, radii):
    """bound: max of two 1-Lipschitz lower bounds.

    Quilez's approximation k0 (k0 - 1) / k1 is *not* a bound: its gradient reaches ~3000 for an
    axis ratio of 1:100 (measured), so stepping by it overshoots. Instead:
    (|q / radii| - 1) * min(radii) is 1-Lipschitz because q -> q / radii is 1/min(radii)-Lipschitz,
    and the box of the radii contains the ellipsoid, so its distance is a lower bound outside
    and never the larger one inside. The box term makes the bound exact at the three tips.
    """
    scaled = (safe_norm(q / radii) - 1.0) * dr.minimum(radii.x, dr.minimum(radii.y, radii.z))
    return dr.maximum(scaled, box(q, radii))


def plane(q, unit_normal, offset):
    """exact: solid on the side opposite the normal."""
    return dr.dot(unit_normal, q) - offset


def capsule(q, a, b, radius):
    """exact: distance to the segment [a, b] minus the radius (a != b)."""
    pa, ba = q - a, b - a
    h = dr.clip(dr.dot(pa, ba) / dr.squared_norm(ba), 0.0, 1.0)
    return safe_norm(pa - ba * h) - radius


def cylinder(q, radius, half_height):
    """exact (Quilez's capped cylinder, along y): in the (radial, axial) half-plane, the
    distance to the rectangle [0, radius] x [-half_height, half_height]."""
    d = mi.Vector2f(safe_norm(mi.Vector2f(q.x, q.z)) - radius, dr.abs(q.y) - half_height)
    return dr.minimum(dr.maximum(d.x, d.y), 0.0) + safe_norm(dr.maximum(d, 0.0))


def cone(q, half_height, radius_bottom, radius_top):
    """exact (capped cone along y): radius ``radius_bottom`` at y = -half_height,
    ``radius_top`` at +half_height. A solid of revolution: its distance is that of the point
    (radial, y) to the trapezoid (0, -h), (r1, -h), (r2, h), (0, h) in the meridian half-plane.
    The solid is convex, so inside (and on the surface) the distance is the largest of the
    signed distances to the three boundary lines, the caps' planes and the side's line (the
    mirror side, across the axis, is never the larger for radial >= 0); outside it is the
    distance to the nearest of the three segments, each written in its own frame (the offset
    along it past its ends, the signed offset across it).

    Written so that its gradient is the unit normal on and near the surface: the polish
    evaluates the distance and its slope where regula falsi lands, often exactly on a flat
    cap (``mitsdf.trace.tracer._polish``), and |v| of a vector that vanishes there has a zero
    derivative (|y - h| at y = h) or, a hair away, the direction of v's rounding."""
    x, y = safe_norm(mi.Vector2f(q.x, q.z)), q.y
    h, r1, r2 = half_height, radius_bottom, radius_top
    # The side from (r1, -h) to (r2, h): length L, unit direction k / L, k = (r2 - r1, 2 h),
    # outward normal (2 h, r1 - r2) / L.
    kx, ky = r2 - r1, 2.0 * h
    px, py = x - r1, y + h
    length = dr.sqrt(kx * kx + ky * ky)
    across = (px * ky - py * kx) / length
    along = (px * kx + py * ky) / length
    signed = dr.maximum(dr.maximum(-py, y - h), across)
    bottom = safe_norm(mi.Vector2f(x - dr.minimum(x, r1), py))
    top = safe_norm(mi.Vector2f(x - dr.minimum(x, r2), y - h))
    side = safe_norm(mi.Vector2f(along - dr.clip(along, 0.0, length), across))
    return dr.select(signed <= 0.0, signed, dr.minimum(dr.minimum(bottom, top), side))


def _edge(a, b, c, size):
    """Distance from (a, b, c) to the edge from size e_a to size e_b: the nearest point
    (size - u) e_a + u e_b has u = (b - a + size) / 2, clamped to the edge."""
    u = dr.clip(0.5 * (b - a + size), 0.0, size)
    return safe_norm(mi.Vector3f(a - size + u, b - u, c))


def octahedron(q, size):
    """exact (vertices at distance ``size`` on the axes, |x| + |y| + |z| <= size). In the
    first octant (by symmetry), m = x + y + z - size: where the point's projection onto the
    face plane, p - m / 3, lies in the face (every coordinate >= 0; always so inside), the
    distance is m / sqrt(3); else the nearest point is on one of the face's three edges."""
    p = dr.abs(q)
    m = p.x + p.y + p.z - size
    third = m * (1.0 / 3.0)
    on_face = (p.x >= third) & (p.y >= third) & (p.z >= third)
    edge = dr.minimum(dr.minimum(_edge(p.x, p.y, p.z, size), _edge(p.y, p.z, p.x, size)),
                      _edge(p.z, p.x, p.y, size))
    return dr.select(on_face, m * 0.5773502691896258, edge)
