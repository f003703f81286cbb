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
