"""Grids in and out of ``sdf_grid`` (issue 28, items 2 and 3): grids from shapes and meshes,
and the helpers a reconstruction needs (re-distancing, resampling, regularisers).

What ``sdf_grid`` reads (``mitsdf.shapes.grid``): a vertex-centred array ``data[z, y, x]`` over the
unit cube of its object frame, placed by ``to_world``. ``grid_from_shape`` and
``grid_from_mesh`` return a dict that ``mi.load_dict`` takes as such a shape, placed where the
source was::

    {"type": "sdf_grid", "data": mi.TensorXf (Z, Y, X), "to_world": translate(lo) scale(extent)}

**The box.** The source's world bounding box, grown on every side by ``padding`` times its
longest side. ``resolution`` is the number of samples along that longest side; the cells are
cubes of side h = longest / (resolution - 1), and every other axis gets the whole number of
cells that covers it (the box grown about its centre to fit): extent = (n - 1) h per axis.
With ``cube=True`` the box is a cube (``resolution`` samples on every axis, a uniform scale).

**The values.** The world distance d at each vertex divided by the longest extent: in a cube
box these are the object frame's distances exactly (to_world a uniform scale S: the
object-frame distance is d / S), elsewhere distances in units of the longest side. The
surface ``sdf_grid`` traces does not depend on that unit (it divides the interpolant by its
measured Lipschitz factor), only the step does: ``sdf_grid``'s world step is its value times
the smallest singular value of ``to_world``, so in a non-cubic box it marches with steps
shortened by about (shortest extent / longest extent); pass ``cube=True`` for full steps at
the price of the samples over the cube.

**The field of a shape** is ``mitsdf.mesh.extract.Field``, the one the mesher meshes: each
shape's record distance at the centred local point, cut to its bounding box, times s_min(to_world)
/ L (1-Lipschitz in world units, the zero set unchanged), the minimum over the shapes.

**Meshes: the library.** ``grid_from_mesh`` uses Open3D's raycasting scene
(``o3d.t.geometry.RaycastingScene.compute_signed_distance``, the sign by ``nsamples`` = 3
rays' parity, a majority). Compared by ``mitsdf_studies.mesh_sdf_compare`` (an icosphere of
radius 1, 20,480 triangles, a 64^3 grid over [-1.2, 1.2]^3 = 262,144 samples; the faces lie
up to 2.85e-4 inside the sphere, the chord depth; 2 shared cores, medians of 3 calls):

=================== ========== ====================== =============================================
library             time       max |d - analytic|     notes
=================== ========== ====================== =============================================
pysdf 0.1.9          564 ms    2.85e-4 (the chord)    no wheel for Python 3.11: built from source,
                                                      needs Eigen's headers (libeigen3-dev); last
                                                      release 2023
Open3D 0.20.0       2930 ms    2.85e-4 (the chord)    wheels; 907 MB installed; needs the system's
                                                      libusb-1.0 to import; nsamples 3 vs 1 on one
                                                      scene: 2.6 s vs 2.4-3.5 s (noise)
point-cloud-utils   3540 ms    1.71e-3                distances too small by up to 1.7e-3 (0.5976
0.34.0                                                at a point 0.5994 from the mesh by Open3D)
trimesh 5.2.5       (chunks    2.85e-4 (the chord)    all 262,144 points in one call: MemoryError
                    of 16,384)                        (78,701,262 candidate faces over its limit);
                    see below
=================== ========== ====================== =============================================

No sign errors in any (points further than the chord from the sphere). Open3D is chosen: exact
distances, a maintained library with wheels, a robust sign (several rays); pysdf is 5x faster
but cannot be installed by pip alone. A mesh that is not watertight (an edge not in exactly
two faces, after welding vertices at identical positions) is refused, naming it: the sign of a
raycast parity is meaningless for it.

**Helpers** (each takes ``sdf_grid``'s ``data``, an ``mi.TensorXf`` or NumPy array of shape
(Z, Y, X) or (Z, Y, X, 1), and gives an ``mi.TensorXf`` of the same shape; ``spacing`` is the
grid spacing, a number or (h_x, h_y, h_z), by default the unit cube's, 1 / (res - 1) per axis):

- ``redistance(data)``: the signed distance to the zero set of the data (its crossings
  along the grid edges, linearly interpolated), by fast marching (scikit-fmm, ``skfmm.distance``,
  second order): the same zero set (to the accuracy of the crossings along grid edges), |grad|
  1 away from the medial axis.
- ``resample(data, resolution)``: the trilinear interpolant (``sdf_grid``'s) sampled on a
  vertex-centred grid of another resolution over the same box; at the old vertices' positions
  (resolution (n - 1) k + 1) it gives the old values exactly.
- ``eikonal_loss(data)``: mean over the cells of (|grad f| - 1)^2, grad f the interpolant's
  gradient at the cell's centre (the mean of the four edge differences along each axis over
  the spacing); ``laplacian_loss(data)``: the mean squared discrete Laplacian over the interior
  vertices. Both in Dr.Jit (gathers from the tensor's array): differentiable in ``data``, an
  ``mi.Float`` of one lane to add to a loss.
"""

import math
import os

import drjit as dr
import mitsuba as mi
import numpy as np

EXTRA = "pip install 'mitsdf[grids]'"
NSAMPLES = 3              # Open3D's rays per point for the sign (odd: a majority)


def _require(module, package, what):
    import importlib
    try:
        return importlib.import_module(module)
    except ImportError as e:
        raise ImportError(f"mitsdf.{what} needs {package} (the 'grids' extra): {EXTRA} "
                          f"({e})") from None


# ---- the box and the placed grid -------------------------------------------------------------

def _check_resolution(resolution):
    if isinstance(resolution, bool) or not isinstance(resolution, (int, np.integer)) \
            or resolution < 2:
        raise ValueError(f"resolution must be an integer >= 2, the samples along the longest "
                         f"side (got {resolution!r})")
    return int(resolution)


def _box(lo, hi, resolution, padding, cube):
    """(lo, extent (3,), samples (X, Y, Z)) of the grid over [lo, hi] grown by ``padding``."""
    resolution = _check_resolution(resolution)
    if not (isinstance(padding, (int, float)) and math.isfinite(padding) and padding >= 0):
        raise ValueError(f"padding must be a finite number >= 0 (got {padding!r})")
    lo, hi = np.asarray(lo, np.float64), np.asarray(hi, np.float64)
    size = float((hi - lo).max())
    if not (np.all(np.isfinite(lo)) and np.all(np.isfinite(hi)) and size > 0):
        raise ValueError(f"the bounding box is empty or not finite ({lo.tolist()}, "
                         f"{hi.tolist()})")
    lo, hi = lo - padding * size, hi + padding * size
    size = float((hi - lo).max())
    h = size / (resolution - 1)
    if cube:
        n = np.full(3, resolution, np.int64)
    else:
        n = np.maximum(2, np.ceil((hi - lo) / h - 1e-9).astype(np.int64) + 1)
    extent = (n - 1) * h
    lo = 0.5 * (lo + hi) - 0.5 * extent
    return lo, extent, n


def _vertices(lo, extent, n):
    """The world points of the vertices, float64 (Z, Y, X, 3) (x, y, z)."""
    axes = [lo[a] + extent[a] * np.arange(n[a]) / (n[a] - 1) for a in range(3)]
    z, y, x = np.meshgrid(axes[2], axes[1], axes[0], indexing="ij")
    return np.stack([x, y, z], -1)


def _placed(world, lo, extent, source):
    data = np.asarray(world, np.float64) / float(extent.max())
    if not (data.min() <= 0.0 <= data.max()):
        side = "outside" if data.min() > 0 else "inside"
        raise ValueError(f"the grid of {source} has no zero crossing (every vertex is "
                         f"{side}): a larger resolution")
    return {"type": "sdf_grid", "data": mi.TensorXf(data.astype(np.float32)),
            "to_world": mi.ScalarTransform4f().translate(lo.tolist()).scale(extent.tolist())}


def grid_from_shape(shape, resolution, padding=0.05, cube=False, shape_id=None, box=None):
    """The ``sdf_grid`` dict of a mitsdf shape (or a scene's SDF shapes, or a list of shapes:
    their union; ``shape_id``: only that one) sampled at ``resolution`` samples along the
    longest side of its world bounding box grown by ``padding`` (relative to that side);
    ``box`` = (lo, hi): the region instead (required for an unbounded shape, as for
    ``mitsdf.mesh``). See the module docstring for the box and the values."""
    from mitsdf.mesh import extract
    f = extract.field(shape, shape_id, box)
    lo, hi = f.bbox
    lo, extent, n = _box(lo, hi, resolution, padding, cube)
    p = _vertices(lo, extent, n)
    world = f.evaluate(p.reshape(-1, 3)).astype(np.float64).reshape(p.shape[:3])
    names = ", ".join(extract._name(s) for s in f.shapes)
    return _placed(world, lo, extent, names)


# ---- meshes ----------------------------------------------------------------------------------

def _read_stl(path):
    with open(path, "rb") as fh:
        raw = fh.read()
    if raw[:5].lower() == b"solid" and b"facet" in raw[:1000]:
        tri = np.array([line.split()[1:4] for line in raw.decode("ascii", "replace").splitlines()
                        if line.strip().startswith("vertex")], np.float64).reshape(-1, 3, 3)
    else:
        count = int(np.frombuffer(raw, "<u4", 1, 80)[0])
        rec = np.frombuffer(raw, dtype=[("n", "<f4", (3,)), ("v", "<f4", (3, 3)),
                                        ("a", "<u2")], count=count, offset=84)
        tri = rec["v"].astype(np.float64)
    return tri.reshape(-1, 3), np.arange(3 * len(tri), dtype=np.int64).reshape(-1, 3)


def read_mesh(path):
    """(vertices float64 (N, 3), faces int64 (M, 3)) of a .ply or .obj (read by Mitsuba's own
    loaders) or .stl (binary or ASCII) file."""
    path = os.fspath(path)
    ext = os.path.splitext(path)[1].lower()
    if ext not in (".ply", ".obj", ".stl"):
        raise ValueError(f"cannot read the mesh {path!r}: .ply, .obj or .stl")
    if not os.path.isfile(path):
        raise ValueError(f"the mesh {path!r} names no file")
    if ext == ".stl":
        return _read_stl(path)
    m = mi.load_dict({"type": ext[1:], "filename": path})
    v = np.array(m.vertex_positions_buffer(), np.float64).reshape(-1, 3)
    f = np.array(m.faces_buffer(), np.int64).reshape(-1, 3)
    return v, f


def weld(vertices, faces):
    """Vertices at identical positions made one (a file's corners split by normals or uv, an
    STL's per-face corners): (vertices, faces)."""
    v = np.asarray(vertices, np.float64)
    unique, inverse = np.unique(v, axis=0, return_inverse=True)
    return unique, inverse.reshape(-1)[np.asarray(faces, np.int64)]


def check_watertight(vertices, faces, name="the mesh"):
    """Refuse (ValueError naming ``name``) a mesh with an edge that is not in exactly two
    faces, or a face with a repeated vertex; ``vertices`` welded first (``weld``)."""
    v, f = weld(vertices, faces)
    if len(f) == 0:
        raise ValueError(f"{name} has no faces")
    bad_faces = (f[:, 0] == f[:, 1]) | (f[:, 1] == f[:, 2]) | (f[:, 2] == f[:, 0])
    if bad_faces.any():
        raise ValueError(f"{name} is not watertight: {int(bad_faces.sum())} of its {len(f)} "
                         "faces repeat a vertex (degenerate)")
    e = np.sort(np.concatenate([f[:, [0, 1]], f[:, [1, 2]], f[:, [2, 0]]]), axis=1)
    edges, counts = np.unique(e, axis=0, return_counts=True)
    wrong = counts != 2
    if wrong.any():
        open_, many = int((counts == 1).sum()), int((counts > 2).sum())
        a, b = edges[np.argmax(wrong)]
        raise ValueError(
            f"{name} is not watertight: {int(wrong.sum())} of its {len(edges)} edges are not "
            f"in exactly two faces ({open_} in one: a hole or a border, {many} in more than "
            f"two); the first from {v[a].tolist()} to {v[b].tolist()}. Its inside is not "
            "defined: close it first")
    return v, f


def grid_from_mesh(source, resolution, padding=0.05, cube=False, nsamples=NSAMPLES):
    """The ``sdf_grid`` dict of a watertight triangle mesh: ``source`` a .ply, .obj or .stl
    file, or (vertices (N, 3), faces (M, 3)); the signed distance (negative inside) by Open3D
    at ``resolution`` samples along the longest side of its bounding box grown by
    ``padding`` (see the module docstring). Refuses a mesh that is not watertight, naming
    it."""
    if isinstance(source, (str, os.PathLike)):
        name = f"the mesh {os.fspath(source)!r}"
        v, f = read_mesh(source)
    else:
        try:
            v, f = source
        except (TypeError, ValueError):
            raise ValueError("source must be a mesh file or (vertices, faces) (got "
                             f"{type(source).__name__})") from None
        name = "the mesh given as (vertices, faces)"
        v, f = np.asarray(v, np.float64), np.asarray(f)
        if v.ndim != 2 or v.shape[1] != 3 or f.ndim != 2 or f.shape[1] != 3 or (
                f.size and (f.min() < 0 or f.max() >= len(v))):
            raise ValueError(f"{name}: vertices must be (N, 3) and faces (M, 3) indices into "
                             f"them (got {v.shape}, {f.shape})")
    if not np.all(np.isfinite(v)):
        raise ValueError(f"{name} has vertices that are not finite")
    v, f = check_watertight(v, f, name)
    if not (isinstance(nsamples, int) and nsamples >= 1 and nsamples % 2 == 1):
        raise ValueError(f"nsamples must be an odd integer >= 1 (got {nsamples!r})")
    o3d = _require("open3d", "Open3D", "grid_from_mesh")
    lo, extent, n = _box(v.min(0), v.max(0), resolution, padding, cube)
    p = _vertices(lo, extent, n)
    scene = o3d.t.geometry.RaycastingScene()
    scene.add_triangles(o3d.core.Tensor(np.ascontiguousarray(v, np.float32)),
                        o3d.core.Tensor(np.ascontiguousarray(f, np.uint32)))
    world = scene.compute_signed_distance(
        o3d.core.Tensor(np.ascontiguousarray(p, np.float32)), nsamples=nsamples).numpy()
    return _placed(world, lo, extent, name)


# ---- helpers on sdf_grid's data --------------------------------------------------------------

def _as_numpy(data, what):
    if dr.is_tensor_v(data) or dr.is_array_v(data):
        arr = np.array(dr.detach(data), np.float64)
    else:
        arr = np.array(data, np.float64)
    if not (arr.ndim == 3 or (arr.ndim == 4 and arr.shape[3] == 1)) or min(arr.shape[:3]) < 2:
        raise ValueError(f"mitsdf.{what}: data must be of shape (Z, Y, X) or (Z, Y, X, 1) with "
                         f"at least 2 samples per axis (got {arr.shape})")
    if not np.all(np.isfinite(arr)):
        raise ValueError(f"mitsdf.{what}: data must be finite")
    return arr


def _spacing(spacing, shape, what):
    """(h_z, h_y, h_x): array order."""
    nz, ny, nx = shape[:3]
    if spacing is None:
        return (1.0 / (nz - 1), 1.0 / (ny - 1), 1.0 / (nx - 1))
    s = np.broadcast_to(np.asarray(spacing, np.float64), (3,)) if np.ndim(spacing) else \
        np.full(3, float(spacing))
    if not (np.all(np.isfinite(s)) and np.all(s > 0)):
        raise ValueError(f"mitsdf.{what}: spacing must be > 0 (a number or (h_x, h_y, h_z); "
                         f"got {spacing!r})")
    return (float(s[2]), float(s[1]), float(s[0]))


def _tensor(arr, like_shape):
    return mi.TensorXf(np.ascontiguousarray(arr, np.float32).reshape(like_shape))


def redistance(data, spacing=None):
    """A signed distance field with the zero set of ``data``, by fast marching (scikit-fmm's
    ``skfmm.distance``, second order), in the units of ``spacing`` (default: the unit cube's,
    1 / (res - 1) per axis, the object frame of ``sdf_grid``). Same shape, an
    ``mi.TensorXf``."""
    arr = _as_numpy(data, "redistance")
    if not (arr.min() < 0.0 < arr.max()):
        raise ValueError("mitsdf.redistance: data must have values of both signs (no zero set "
                         f"to measure from: values in [{arr.min():g}, {arr.max():g}])")
    skfmm = _require("skfmm", "scikit-fmm", "redistance")
    phi = arr.reshape(arr.shape[:3])
    d = np.asarray(skfmm.distance(phi, dx=_spacing(spacing, arr.shape, "redistance"), order=2))
    return _tensor(d, arr.shape)


def _axis_linear(a, axis, m):
    """Linear interpolation along ``axis`` from its n vertices to m over the same interval:
    index j at j (n - 1) / (m - 1), the weight exact (integer arithmetic), so a new vertex on
    an old one takes its value unchanged."""
    n = a.shape[axis]
    j = np.arange(m, dtype=np.int64)
    num = j * (n - 1)
    i = np.minimum(num // (m - 1), n - 2)
    t = (num - i * (m - 1)) / float(m - 1)
    a0 = np.take(a, i, axis=axis)
    a1 = np.take(a, i + 1, axis=axis)
    shape = [1] * a.ndim
    shape[axis] = m
    t = t.reshape(shape)
    return np.where(t == 0.0, a0, a0 + t * (a1 - a0))


def resample(data, resolution):
    """``sdf_grid``'s trilinear interpolant of ``data`` on a vertex-centred grid of
    ``resolution`` samples per axis (an int, or (X, Y, Z)) over the same unit cube: finer or
    coarser. The tensor product of linear interpolations along the three axes (float64), which
    is the trilinear interpolant; at a new vertex that sits on an old one the old value exactly.
    An ``mi.TensorXf`` of shape (Z', Y', X') (or (Z', Y', X', 1) for a 4-D ``data``)."""
    arr = _as_numpy(data, "resample")
    if isinstance(resolution, (int, np.integer)) and not isinstance(resolution, bool):
        res = (int(resolution),) * 3
    else:
        try:
            res = tuple(int(r) for r in resolution)
        except TypeError:
            res = ()
    if len(res) != 3 or min(res) < 2:
        raise ValueError(f"mitsdf.resample: resolution must be an integer >= 2 or (X, Y, Z) "
                         f"(got {resolution!r})")
    out = arr.reshape(arr.shape[:3])
    for axis, m in zip((2, 1, 0), res):          # x, y, z
        out = _axis_linear(out, axis, m)
    shape = out.shape + ((1,) if arr.ndim == 4 else ())
    return _tensor(out, shape)


def _flat(data, what):
    """(the flat mi.Float, shape (Z, Y, X)) of a tensor (its AD variable kept) or array."""
    if dr.is_tensor_v(data):
        shape = tuple(data.shape)
        flat = data.array
    else:
        arr = _as_numpy(data, what)
        shape = arr.shape
        flat = mi.Float(np.ascontiguousarray(arr, np.float32).ravel())
    if not (len(shape) == 3 or (len(shape) == 4 and shape[3] == 1)) or min(shape[:3]) < 2:
        raise ValueError(f"mitsdf.{what}: data must be of shape (Z, Y, X) or (Z, Y, X, 1) with "
                         f"at least 2 samples per axis (got {shape})")
    return flat, shape[:3]


def _index(shape, z, y, x):
    nz, ny, nx = shape
    return mi.UInt32(np.ascontiguousarray(((z * ny + y) * nx + x).ravel(), np.uint32))


def eikonal_loss(data, spacing=None):
    """Mean over the cells of (|grad f| - 1)^2, grad f the trilinear interpolant's gradient at
    each cell's centre, in the units of ``spacing`` (default the unit cube's). Dr.Jit,
    differentiable in ``data`` (an ``mi.TensorXf``; NumPy too, as a constant): an ``mi.Float``
    of one lane."""
    flat, shape = _flat(data, "eikonal_loss")
    hz, hy, hx = _spacing(spacing, shape, "eikonal_loss")
    nz, ny, nx = shape
    z, y, x = np.meshgrid(np.arange(nz - 1), np.arange(ny - 1), np.arange(nx - 1), indexing="ij")
    c = {}
    for dz in (0, 1):
        for dy in (0, 1):
            for dx in (0, 1):
                c[dz, dy, dx] = dr.gather(mi.Float, flat, _index(shape, z + dz, y + dy, x + dx))
    gx = sum(c[a, b, 1] - c[a, b, 0] for a in (0, 1) for b in (0, 1)) * (0.25 / hx)
    gy = sum(c[a, 1, b] - c[a, 0, b] for a in (0, 1) for b in (0, 1)) * (0.25 / hy)
    gz = sum(c[1, a, b] - c[0, a, b] for a in (0, 1) for b in (0, 1)) * (0.25 / hz)
    norm = dr.sqrt(gx * gx + gy * gy + gz * gz + 1e-12)
    return dr.mean(dr.square(norm - 1.0))


def laplacian_loss(data, spacing=None):
    """Mean over the interior vertices of the squared discrete Laplacian (the 7-point
    stencil, in the units of ``spacing``): a smoothness term. Dr.Jit, differentiable in
    ``data``: an ``mi.Float`` of one lane. Needs 3 samples per axis."""
    flat, shape = _flat(data, "laplacian_loss")
    if min(shape) < 3:
        raise ValueError(f"mitsdf.laplacian_loss: data needs 3 samples per axis (got {shape})")
    hz, hy, hx = _spacing(spacing, shape, "laplacian_loss")
    nz, ny, nx = shape
    z, y, x = np.meshgrid(np.arange(1, nz - 1), np.arange(1, ny - 1), np.arange(1, nx - 1),
                          indexing="ij")

    def at(dz, dy, dx):
        return dr.gather(mi.Float, flat, _index(shape, z + dz, y + dy, x + dx))

    centre = at(0, 0, 0)
    lap = ((at(0, 0, 1) + at(0, 0, -1) - 2.0 * centre) / (hx * hx)
           + (at(0, 1, 0) + at(0, -1, 0) - 2.0 * centre) / (hy * hy)
           + (at(1, 0, 0) + at(-1, 0, 0) - 2.0 * centre) / (hz * hz))
    return dr.mean(dr.square(lap))
