"""Shapes shipped with mitsdf and defined as a user would define them: ``register_sdf`` of a
Dr.Jit distance function, its parameters, bounds and Lipschitz bound. Read them as examples.

- ``sdf_menger``: the Menger sponge (a 1-Lipschitz bound);
- ``sdf_mandelbulb``: the power-8 Mandelbulb (a distance estimator, not a bound: see
  ``MANDELBULB_LIPSCHITZ`` for what was measured of its Lipschitz factor);
- ``sdf_gyroid``: a gyroid shell clipped to a box.

Each is registered when mitsdf registers its plugins (``import mitsdf``), and again on each
variant ``mitsdf.register`` switches to, like any ``register_sdf`` shape.
"""

import math

import drjit as dr
import mitsuba as mi

from mitsdf.shapes import primitives
from mitsdf.shapes.user_sdf import register_sdf


# ---- the Menger sponge ---------------------------------------------------------------------

def menger(q, size, iterations):
    """The Menger sponge of half-extent ``size`` after ``iterations`` levels of holes.

    In units of the sponge (u = q / size), level k cuts cells of half-size w = 3^-k, centred
    on the lattice 2 w Z^3, with a cross of three square bars of half-width w / 3. Folding
    space into one cell, |u_i - 2 w round(u_i / (2 w))| (a triangle wave: continuous and
    1-Lipschitz, as Quilez's box-fold), the distance from the cell's cross is the median of
    the folded coordinates minus w / 3: the union of the bars, each bar's distance taken in
    the max-norm of its two cross-section axes (1-Lipschitz, exact on the bars' faces). The
    sponge is the box minus the crosses: the max of the box's distance and minus each cross's.
    A 1-Lipschitz bound, zero exactly on the sponge's surface."""
    u = q / size
    d = primitives.box(u, 1.0)
    w = 1.0
    for _ in range(iterations):
        a = dr.abs(u - 2.0 * w * dr.round(u / (2.0 * w)))
        lo = dr.minimum(a.x, dr.minimum(a.y, a.z))
        hi = dr.maximum(a.x, dr.maximum(a.y, a.z))
        median = a.x + a.y + a.z - lo - hi
        d = dr.maximum(d, w / 3.0 - median)
        w /= 3.0
    return d * size


MENGER_DOC = """sdf_menger: the Menger sponge, centred on the origin (``mitsdf.shapes.fractals.menger``).

================ ======= ==============================================
``size``         float   half-extent of the sponge (1)
``iterations``   integer levels of holes, >= 0 (3); each value is its own kernel
================ ======= ==============================================

Plus the common SDF parameters (see ``sdf_shape``). Distance: a 1-Lipschitz bound, exact on
the surface. No uv (hits get uv = 0).

.. code-block:: xml

    <shape type="sdf_menger">
        <float name="size" value="1"/>
        <integer name="iterations" value="3"/>
    </shape>
"""

register_sdf("sdf_menger", menger, params={"size": 1.0, "iterations": 3},
             bounds=lambda v: ([-v["size"]] * 3, [v["size"]] * 3), lipschitz=1.0,
             doc=MENGER_DOC)


# ---- the Mandelbulb --------------------------------------------------------------------------

MANDELBULB_BAILOUT = 2.0   # |z| past which a point has escaped
# The power-8 set (8 iterations) lies within |q|_inf < 1.09 (2e6 random points of [-1.5,
# 1.5]^3, its largest non-escaping one: 1.086); the bounds leave a margin.
MANDELBULB_EXTENT = 1.2
# The estimator 0.5 log(r) r / dr is not a bound: its largest |grad| measured by AD
# (estimate_lipschitz) in the bounds is ~4e5, next to the set. Holes were measured
# (mitsdf_studies/user_sdf_bench.py, docs/bench/user_sdf.md) against a float64 escape-time
# reference of the 8-iteration surface, on 128^2 camera rays: at effective L 1, 2, 4 the hole
# rate is 2.8%, 4.2%, 5.9% at the tracer's default epsilon 1e-4, 0.058%, 0.18% at epsilon 1e-5,
# 0%, 0% at 1e-6. The holes are probes stepping over solid thinner than a few epsilon t,
# which a larger factor does not cure: L = 1 is the smallest and best factor tried, below the
# 0.1% threshold with epsilon 1e-5.
MANDELBULB_LIPSCHITZ = 1.0


def mandelbulb(q, power, iterations):
    """The Mandelbulb's distance estimator 0.5 log(r) r / dr (Hubbard-Douady potential).

    z -> z^power + q in spherical coordinates (White and Nylander's power), with the running
    derivative dr -> power r^(power - 1) dr + 1; a point stops iterating once |z| passes
    ``MANDELBULB_BAILOUT`` (masked: the loop is unrolled, ``iterations`` times). The polar
    angle is atan2(|z_xy|, z_z) with ``safe_norm``, so that the gradient stays finite on the
    z axis (acos would have an infinite derivative there)."""
    z = mi.Vector3f(q)
    dz = mi.Float(1.0)
    r = dr.norm(z)
    for _ in range(iterations):
        inside = r <= MANDELBULB_BAILOUT
        theta = dr.atan2(primitives.safe_norm(mi.Vector2f(z.x, z.y)), z.z) * power
        phi = dr.atan2(z.y, z.x) * power
        rp = dr.power(r, power - 1.0)
        dz = dr.select(inside, power * rp * dz + 1.0, dz)
        zr = rp * r
        step = zr * mi.Vector3f(dr.sin(theta) * dr.cos(phi), dr.sin(theta) * dr.sin(phi),
                                dr.cos(theta)) + q
        z = dr.select(inside, step, z)
        r = dr.select(inside, dr.norm(z), r)
    de = 0.5 * dr.log(r) * r / dz
    # A point that has not escaped is in the set (as far as these iterations tell): negative,
    # whatever the sign of log(r) there, so that the surface is the boundary of the points
    # that escape. |de| is small on both sides of it, so the step there is small.
    return dr.select(r > MANDELBULB_BAILOUT, de, -dr.abs(de))


MANDELBULB_DOC = f"""sdf_mandelbulb: the Mandelbulb, centred on the origin (``mitsdf.shapes.fractals``).

================ ======= ==============================================
``power``        float   the exponent of z -> z^power + q (8)
``iterations``   integer iterations of the map, >= 1 (8); each value is its own kernel
================ ======= ==============================================

Plus the common SDF parameters (see ``sdf_shape``). Distance: the estimator 0.5 log(r) r / dr,
not a bound; stepped with Lipschitz factor {MANDELBULB_LIPSCHITZ} (measured at power 8 against a
float64 escape-time reference, ``docs/bench/user_sdf.md``: 2.8% of hits are holes at the
integrators' default ``epsilon`` 1e-4, 0.06% at ``epsilon`` 1e-5, none at 1e-6; a larger
factor, i.e. ``lipschitz_scale`` > 1, leaves more holes, not fewer). Render it with
``epsilon`` 1e-5 or less.
Bounds: the cube of half-side {MANDELBULB_EXTENT} (the power-8 set; lower powers are larger).
No uv.

.. code-block:: xml

    <shape type="sdf_mandelbulb">
        <float name="power" value="8"/>
        <integer name="iterations" value="8"/>
        <bsdf type="roughconductor"/>
    </shape>
"""

register_sdf("sdf_mandelbulb", mandelbulb, params={"power": 8.0, "iterations": 8},
             bounds=([-MANDELBULB_EXTENT] * 3, [MANDELBULB_EXTENT] * 3),
             lipschitz=MANDELBULB_LIPSCHITZ, doc=MANDELBULB_DOC,
             # An estimator: its |grad| reaches ~4e5 next to the set (estimate_lipschitz),
             # so no factor that steps at a useful speed passes the check.
             check_lipschitz=False)


# ---- the gyroid ------------------------------------------------------------------------------

# |grad g| <= sqrt(3) for g = sin x cos y + sin y cos z + sin z cos x: by Cauchy-Schwarz,
# |dg/dx| = |cos x cos y - sin x sin z| <= sqrt(cos^2 y + sin^2 z), and the three squares
# sum to at most 3.
GYROID_LIPSCHITZ = math.sqrt(3.0)


def gyroid(q, scale, thickness, half_extents):
    """A gyroid shell, |g(scale q)| / scale <= thickness, intersected with a box.

    g / scale is sqrt(3)-Lipschitz (``GYROID_LIPSCHITZ``), the box's distance 1-Lipschitz, and
    their max (the intersection) the larger of the two."""
    p = q * scale
    g = (dr.sin(p.x) * dr.cos(p.y) + dr.sin(p.y) * dr.cos(p.z) + dr.sin(p.z) * dr.cos(p.x))
    shell = dr.abs(g) / scale - thickness
    return dr.maximum(shell, primitives.box(q, half_extents))


GYROID_DOC = """sdf_gyroid: a gyroid shell clipped to a box (``mitsdf.shapes.fractals.gyroid``).

================ ======= ==============================================
``scale``        float   spatial frequency: the gyroid's period is 2 pi / scale (6)
``thickness``    float   the shell is abs(g(scale q)) / scale <= thickness (0.05)
``half_extents`` vector  half side lengths of the clipping box (1 1 1)
================ ======= ==============================================

Plus the common SDF parameters (see ``sdf_shape``). Distance: a sqrt(3)-Lipschitz bound. No uv.

.. code-block:: xml

    <shape type="sdf_gyroid">
        <float name="scale" value="6"/>
        <float name="thickness" value="0.05"/>
        <vector name="half_extents" value="1, 1, 1"/>
    </shape>
"""

register_sdf("sdf_gyroid", gyroid,
             params={"scale": 6.0, "thickness": 0.05, "half_extents": [1.0, 1.0, 1.0]},
             bounds=lambda v: ([-x for x in v["half_extents"]], v["half_extents"]),
             lipschitz=GYROID_LIPSCHITZ, doc=GYROID_DOC)
