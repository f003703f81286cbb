"""Grids of distance values: the library part of the ``sdf_grid`` shape plugin.

A grid is what Mitsuba's ``sdfgrid`` reads: a vertex-centred array ``data[z, y, x]`` of shape
(Z, Y, X) (or (Z, Y, X, 1)) over the unit cube [0, 1]^3 of the shape's frame, the value at
index i along an axis sitting at i / (res - 1) on that axis. Its field is the trilinear
interpolant of those values (``trilinear``), the same function whose zeros ``sdfgrid``
intersects exactly.

**Lipschitz factor** (``lipschitz``). In a cell of spacing (h_x, h_y, h_z) with local
coordinates (u, v, w) in [0, 1]^3 the interpolant's x-derivative is g_x = (1 / h_x) times the
bilinear interpolation in (v, w) of the cell's four x-edge differences f(1, v, w) - f(0, v, w),
so it does not depend on u, and likewise g_y (not on v) and g_z (not on w). Along a line
parallel to the u axis g_x is then constant and g_y, g_z are linear, so |grad f|^2 is a convex
function of u there, and of v and of w likewise: its maximum over the cell is at one of the
8 corners, where grad f is (the difference along the x-edge through that corner / h_x, the
y-edge's / h_y, the z-edge's / h_z). The largest of these over all corners of all cells is
the exact maximum of |grad f|, and, the interpolant being continuous and piecewise smooth, its
Lipschitz factor L (in the units of the unit cube). It is measured from the data (float64),
so a grid that is not a distance field (values scaled, or a sharp step) is still
sphere-traced safely, with proportionally shorter steps. For a sampled exact distance field L
is about 1 away from its medial axis (a corner's edge differences are close to the
gradient's components), more at a kink of the distance (see below).

**By sign** (``lipschitz(arr, by_sign=True)``). The tracer marches from outside on f > 0 (and
from inside on |f|), so what a step needs is the factor of the region it is in: L+ over the
cells with a corner value >= 0, L- over those with one <= 0 (each at most L). The field
divides f by L+ where f >= 0 and by L- where f < 0: g is continuous with the zeros of f, and
1-Lipschitz (each piece is, and a segment crossing the zero set is split there), so the
record's factor is 1. It matters: a sampled sphere's interpolant has a kink at the centre
(a 32^3 grid: L 1.37, there), while L+ is 1.06.

**Outside the cube** (``field``). The tracer only marches inside the bounds, but a composite
(``sdf_union``, ...) and the warp's quadrature evaluate a child's field anywhere. With c the
point of the cube nearest q, b = |q - c| and a = g(c):

- inside the cube: G = max(g(q), sdbox(q)) (sdbox: the cube's signed distance, < 0 inside),
  which equals g where g >= 0 and clips the solid at the cube's faces (a grid whose values
  are negative on a face is closed there by the face, as the intersection of its solid with
  the cube);
- outside: G = sqrt(max(a, 0)^2 + b^2).

G is continuous, 1-Lipschitz (inside: a max of two 1-Lipschitz functions; outside: a varies
with c only, along the directions of the face, edge or corner region, b with the other
directions, so |grad G|^2 = (a^2 |grad a|^2 + b^2) / (a^2 + b^2) <= 1) and at most the
distance to the solid (for a surface point s, |q - s|^2 >= b^2 + |c - s|^2 and |c - s| >= a),
so it is a safe bound everywhere, with the same zeros as f in the cube.

Why gathers, not ``mi.Texture3f``: with linear filtering (``use_accel=False``) the texture is
differentiable in its tensor too, but it is cell-centred (a vertex-centred value needs u = (q
(res - 1) + 0.5) / res, whose rounding moved values by up to 7.9e-6 on a random 64^3 grid)
and no faster: 2,000,000 random points of a 64^3 grid, medians of 5 interleaved, 55.6 ms by
the 8 gathers here against 56.0 ms by ``Texture3f.eval`` (llvm_ad_rgb, 2 shared cores).

Gradients: the values are gathered from a flat opaque ``mi.Float`` (``dr.gather``, whose
adjoint is a scatter-add), so the field is differentiable in every value, and in q through
the interpolation weights (normals are the interpolant's gradient).
"""

import math
import os

import drjit as dr
import mitsuba as mi
import numpy as np

from mitsdf.platform.props import fail

MIN_SAMPLES = 2     # per axis


def as_array(plugin, value, part="data"):
    """``value`` (a NumPy array, an ``mi.TensorXf`` or anything ``np.array`` takes) as a
    float32 array of shape (Z, Y, X) or (Z, Y, X, 1), checked (``check``)."""
    try:
        if dr.is_tensor_v(value) or dr.is_array_v(value):
            arr = np.array(dr.detach(value), dtype=np.float32)
        else:
            arr = np.array(value, dtype=np.float32)
    except Exception as e:
        fail(plugin, part, f"must be an array of shape (Z, Y, X) or (Z, Y, X, 1) "
             f"(got {type(value).__name__}: {e})")
    return check(plugin, arr, part)


def check(plugin, arr, part="data"):
    """The refusals, each naming the plugin and ``part``: a shape other than (Z, Y, X) or
    (Z, Y, X, 1), fewer than ``MIN_SAMPLES`` samples on an axis, non-finite values, and no
    zero crossing (every value > 0, nothing to hit, or every value < 0: ``sdfgrid`` needs a
    voxel with both signs too)."""
    if arr.ndim == 4 and arr.shape[3] != 1:
        fail(plugin, part, f"must have one channel: shape (Z, Y, X) or (Z, Y, X, 1) "
             f"(got {arr.shape})")
    if arr.ndim not in (3, 4):
        fail(plugin, part, f"must have 3 dimensions (Z, Y, X) or 4 with one channel "
             f"(Z, Y, X, 1) (got {arr.ndim}: shape {arr.shape})")
    if min(arr.shape[:3]) < MIN_SAMPLES:
        fail(plugin, part, f"must have at least {MIN_SAMPLES} samples on every axis (got shape "
             f"{arr.shape}, z, y, x)")
    finite = np.isfinite(arr)
    if not finite.all():
        bad = np.argwhere(~finite.reshape(arr.shape[:3]))[0]
        fail(plugin, part, f"must be finite ({int((~finite).sum())} values are not; the first "
             f"at [z, y, x] = {bad.tolist()}: {float(arr.reshape(arr.shape[:3])[tuple(bad)])})")
    lo, hi = float(arr.min()), float(arr.max())
    if not (lo <= 0.0 <= hi):
        side = "positive (the shape is empty)" if lo > 0 else "negative (the cube is solid)"
        fail(plugin, part, f"has no zero crossing: every value is {side}; values in "
             f"[{lo:g}, {hi:g}] (a surface needs values of both signs)")
    return arr


def load(plugin, filename):
    """The grid in ``filename``: Mitsuba's grid volume ``.vol`` (read by ``mi.VolumeGrid``,
    as ``sdfgrid`` reads it: shape (Z, Y, X, channels)) or a NumPy ``.npy``."""
    ext = os.path.splitext(filename)[1].lower()
    if ext not in (".vol", ".npy"):
        fail(plugin, "filename", f"must be a .vol (Mitsuba's grid volume) or .npy file "
             f"(got {filename!r})")
    if not os.path.isfile(filename):
        resolved = mi.Thread.thread().file_resolver().resolve(filename)
        if not os.path.isfile(str(resolved)):
            fail(plugin, "filename", f"names no file ({filename!r})")
        filename = str(resolved)
    try:
        arr = (np.array(mi.VolumeGrid(filename)) if ext == ".vol"
               else np.load(filename, allow_pickle=False))
    except Exception as e:
        fail(plugin, "filename", f"could not be read ({filename!r}: {type(e).__name__}: {e})")
    return check(plugin, np.asarray(arr, dtype=np.float32), "filename")


def resolution(arr):
    """(X, Y, Z) of a grid array."""
    return int(arr.shape[2]), int(arr.shape[1]), int(arr.shape[0])


def lipschitz(arr, by_sign=False):
    """The Lipschitz factor of the trilinear interpolant of ``arr`` over the unit cube (see
    the module docstring): the largest |grad f| at the corners of the cells, grad f at a
    corner being the differences along the cell's three edges through it over the spacings
    1 / (res_a - 1). ``by_sign``: (L+, L-), the largest over the cells with a corner value
    >= 0 and over those with one <= 0. Float64; at least a tiny positive value (a constant
    grid has none)."""
    v = np.asarray(arr, np.float64).reshape(arr.shape[:3])        # [z, y, x]
    nz, ny, nx = v.shape
    dx = np.diff(v, axis=2) * (nx - 1)                            # (Z, Y, X-1)
    dy = np.diff(v, axis=1) * (ny - 1)                            # (Z, Y-1, X)
    dz = np.diff(v, axis=0) * (nz - 1)                            # (Z-1, Y, X)
    g2 = np.zeros((nz - 1, ny - 1, nx - 1))
    hi = np.full(g2.shape, -np.inf)
    lo = np.full(g2.shape, np.inf)
    for w in (0, 1):
        for t in (0, 1):
            for u in (0, 1):
                # the corner (u, t, w) of every cell: its x-edge at (y + t, z + w), its
                # y-edge at (x + u, z + w), its z-edge at (x + u, y + t)
                gx = dx[w:nz - 1 + w, t:ny - 1 + t, :]
                gy = dy[w:nz - 1 + w, :, u:nx - 1 + u]
                gz = dz[:, t:ny - 1 + t, u:nx - 1 + u]
                g2 = np.maximum(g2, gx * gx + gy * gy + gz * gz)
                corner = v[w:nz - 1 + w, t:ny - 1 + t, u:nx - 1 + u]
                hi, lo = np.maximum(hi, corner), np.minimum(lo, corner)
    g = np.sqrt(g2)

    def top(mask):
        return max(float(g[mask].max()) if mask.any() else 0.0, 1e-12)

    if by_sign:
        return top(hi >= 0.0), top(lo <= 0.0)
    return top(np.ones(g.shape, bool))


def trilinear(q, data, res):
    """The trilinear interpolant at q (clamped to the unit cube) of the flat values ``data``
    (x fastest) of a grid of resolution ``res`` = (X, Y, Z), Python ints."""
    nx, ny, nz = res
    cell = []
    frac = []
    for k, n in enumerate(res):
        x = dr.clip(q[k], 0.0, 1.0) * float(n - 1)
        i = dr.minimum(mi.UInt32(dr.floor(dr.detach(x))), n - 2)
        cell.append(i)
        frac.append(x - mi.Float(i))
    base = cell[0] + nx * (cell[1] + ny * cell[2])
    sy, sz = nx, nx * ny

    def at(offset):
        return dr.gather(mi.Float, data, base + offset)

    fx, fy, fz = frac
    c00 = dr.lerp(at(0), at(1), fx)
    c10 = dr.lerp(at(sy), at(sy + 1), fx)
    c01 = dr.lerp(at(sz), at(sz + 1), fx)
    c11 = dr.lerp(at(sz + sy), at(sz + sy + 1), fx)
    return dr.lerp(dr.lerp(c00, c10, fy), dr.lerp(c01, c11, fy), fz)


def field(res):
    """The distance function f(q, P) of a grid of resolution ``res`` (X, Y, Z): the
    interpolant of ``P["data"]`` divided by L+ where >= 0 and by L- where < 0 (1 / L+ and
    1 / L- are ``P["grid_inv_lipschitz"]``), in the cube, extended outside as in the module
    docstring: 1-Lipschitz."""
    def distance(q, P):
        inv = P["grid_inv_lipschitz"]
        c = dr.clip(q, 0.0, 1.0)
        f = trilinear(c, P["data"], res)
        g = f * dr.select(f >= 0.0, inv.x, inv.y)
        d = dr.abs(q - 0.5) - 0.5
        inside = dr.all(d <= 0.0)
        box_in = dr.maximum(d.x, dr.maximum(d.y, d.z))            # <= 0 inside
        a = dr.maximum(g, 0.0)
        outside = dr.sqrt(dr.maximum(a * a + dr.squared_norm(q - c), 1e-30))
        return dr.select(inside, dr.maximum(g, box_in), outside)
    return distance


def uv(q, P):
    """The box's parameterisation (``mitsdf.shapes.parameterisations.box``) of the unit cube."""
    from mitsdf.shapes import parameterisations
    return parameterisations.box(q - 0.5, mi.Vector3f(0.5))
