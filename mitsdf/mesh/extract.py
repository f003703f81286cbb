"""The mesher: the world field of SDF shapes, evaluated near its surface only, to triangles.

``mesh(scene or shape, step=h)``:

1. The field. Each shape's record gives its distance bound f(q) at the centred local point
   q = to_local x - center; ``f(q) * unit``, unit = s_min(to_world) / L (s_min: to_world's
   smallest singular value, L: the record's Lipschitz factor), is 1-Lipschitz in world units
   and has the same zero set. The shape is cut to its bounding box, as the renderer clips its
   rays to it (max with the box's distance, also 1-Lipschitz: no spurious zeros, the surface
   lies inside the padded box). The scene's field is the minimum over its shapes; with
   ``box`` it is cut to that box too (max with the box's distance: a closed solid, so an
   unbounded plane becomes a slab).
2. Blocks. The grid (spacing h, offset by h / pi so that samples avoid round coordinates)
   is cut into blocks of ``BLOCK``^3 cells. The field is evaluated at each block's centre;
   a block whose |F(centre)| exceeds its half-diagonal cannot hold the surface (F is
   1-Lipschitz) and is filled with that constant (its sign is the block's). Only the other
   blocks' samples are evaluated, with Dr.Jit, in batches of ``BATCH`` points (one kernel,
   compiled once and reused).
3. Triangles: scikit-image's ``measure.marching_cubes`` (Lewiner) on that assembled grid, in
   one call, so vertices on shared cell edges are one vertex: the mesh is watertight where
   the surface lies inside the grid (it always does: the grid has two steps of margin
   outside every box). Its winding, with ``gradient_direction="descent"`` on this grid
   (indexed x, y, z; F < 0 inside), is counter-clockwise seen from outside: outward normals
   (checked by the signed volume in tests/test_mesh.py).
4. Vertices moved onto the zero set by Newton steps along the gradient (central differences,
   half-width ``FD`` steps, evaluated in the same batch as the field), each move at most one
   step, until |F| <= ``NEWTON_TOL`` * step.

Creases (box edges, CSG edges) are not placed on the crease: a vertex lies on the surface,
but a triangle across a crease cuts it (see docs/bench/meshes.md for the distance).

The grid is dense (float32): about 4 bytes per sample of the bounding box; above
``MAX_SAMPLES`` samples a step is refused.
"""

import math
import time

import drjit as dr
import mitsuba as mi
import numpy as np

from mitsdf.shape_record import is_sdf_shape

BLOCK = 8                    # cells per block edge
BATCH = 1 << 21              # points per Dr.Jit evaluation
DEFAULT_RESOLUTION = 128     # cells along the longest side when neither step nor resolution
NEWTON_TOL = 1e-4            # |F| <= NEWTON_TOL * step after projection (the goal: 1e-3)
NEWTON_STEPS = 10
FD = 0.05                    # central differences' half-width, in steps
GRID_OFFSET = 1.0 / math.pi  # of a step: the grid's samples avoid round coordinates
MARGIN = 2                   # steps of grid outside the bounding box
MAX_SAMPLES = 400_000_000    # 1.6 GB of float32 grid


def _name(shape):
    return f"{shape.record.kind} '{shape.id()}'"


def _vec(v):
    return mi.Vector3f(*[float(x) for x in v])


def _box_distance(q, lo, hi):
    """Exact signed distance to the box [lo, hi] (Dr.Jit, the box's own frame)."""
    mid, half = 0.5 * (lo + hi), 0.5 * (hi - lo)
    d = dr.abs(q - mid) - half
    outside = dr.norm(dr.maximum(d, 0.0))
    return outside + dr.minimum(dr.maximum(d.x, dr.maximum(d.y, d.z)), 0.0)


class Field:
    """The world field of ``shapes`` (mitsdf shapes), 1-Lipschitz, negative inside; cut to
    ``box`` = (lo, hi) (world) where given. ``__call__`` is the Dr.Jit function of a
    ``mi.Point3f``; ``evaluate`` and ``gradient`` take and give NumPy arrays."""

    def __init__(self, shapes, box=None):
        self.shapes = list(shapes)
        self.box = None if box is None else tuple(np.asarray(b, np.float64) for b in box)
        self.parts = []   # (record, unit, local box lo, hi or None)
        boxes = []
        for s in self.shapes:
            r = s.record
            m = r.host["to_world"][1][0].astype(np.float64)
            s_min = float(np.linalg.svd(m[:3, :3], compute_uv=False).min())
            unit = s_min * float(r.host["inv_lipschitz"][1])
            if r.bound[0] == "box":
                lo, hi, c = (r.host[k][1].astype(np.float64).reshape(3)
                             for k in ("bound_lo", "bound_hi", "center"))
                corners = np.array([[(hi if (k >> i) & 1 else lo)[i] for i in range(3)]
                                    for k in range(8)]) + c
                world = corners @ m[:3, :3].T + m[:3, 3]
                boxes.append((world.min(0), world.max(0)))
                self.parts.append((r, unit, _vec(lo), _vec(hi)))
            else:
                self.parts.append((r, unit, None, None))
        if self.box is not None:
            lo, hi = self.box
            if boxes:
                lo = np.maximum(lo, np.min([b[0] for b in boxes], 0)) if all(
                    p[2] is not None for p in self.parts) else lo
                hi = np.minimum(hi, np.max([b[1] for b in boxes], 0)) if all(
                    p[2] is not None for p in self.parts) else hi
            self.bbox = (lo, hi)
            self._box = (_vec(self.box[0]), _vec(self.box[1]))
        else:
            self.bbox = (np.min([b[0] for b in boxes], 0), np.max([b[1] for b in boxes], 0))
            self._box = None

    def __call__(self, x):
        out = None
        for r, unit, lo, hi in self.parts:
            q = mi.Vector3f(r.values["to_local"] @ x - r.values["center"])
            d = r.local_distance(q)
            if lo is not None:
                d = dr.maximum(d, _box_distance(q, lo, hi))
            d = d * unit
            out = d if out is None else dr.minimum(out, d)
        if self._box is not None:
            out = dr.maximum(out, _box_distance(mi.Vector3f(x), *self._box))
        return out

    def evaluate(self, points):
        """F at ``points`` (N, 3): float32 (N,)."""
        pts = np.ascontiguousarray(points, dtype=np.float32)
        out = np.empty(len(pts), np.float32)
        with dr.suspend_grad():
            for s in range(0, len(pts), BATCH):
                p = pts[s:s + BATCH]
                x = mi.Point3f(mi.Float(p[:, 0]), mi.Float(p[:, 1]), mi.Float(p[:, 2]))
                f = self(x)
                dr.eval(f)
                out[s:s + BATCH] = f.numpy()
        return out

    def value_and_gradient(self, points, eps):
        """F and its gradient (central differences of half-width ``eps``) at ``points``,
        in one batch of 7 N points."""
        p = np.asarray(points, np.float64)
        n = len(p)
        stack = [p]
        for axis in range(3):
            e = np.zeros(3)
            e[axis] = eps
            stack += [p + e, p - e]
        f = self.evaluate(np.concatenate(stack)).astype(np.float64).reshape(7, n)
        g = np.stack([(f[1 + 2 * a] - f[2 + 2 * a]) / (2 * eps) for a in range(3)], axis=1)
        return f[0], g

    def gradient(self, points, eps):
        return self.value_and_gradient(points, eps)[1]


def _select(shape_or_scene, shape_id):
    if isinstance(shape_or_scene, mi.Scene):
        from mitsdf.query import sdf_shapes
        shapes = sdf_shapes(shape_or_scene)
        if not shapes:
            raise ValueError("the scene has no SDF shape to mesh")
    elif is_sdf_shape(shape_or_scene):
        shapes = [shape_or_scene]
    elif isinstance(shape_or_scene, (list, tuple)) and shape_or_scene and all(
            is_sdf_shape(s) for s in shape_or_scene):
        shapes = list(shape_or_scene)
    else:
        raise ValueError(f"not a scene nor an SDF shape: {type(shape_or_scene).__name__}")
    if shape_id is not None:
        chosen = [s for s in shapes if s.id() == shape_id]
        if not chosen:
            ids = ", ".join(repr(s.id()) for s in shapes)
            raise ValueError(f"no SDF shape with id {shape_id!r} (the SDF shapes: {ids})")
        shapes = chosen
    return shapes


def _check_box(box):
    try:
        lo, hi = (np.asarray(b, np.float64).reshape(3) for b in box)
    except (TypeError, ValueError):
        raise ValueError(f"box must be (lo, hi), two points of 3 numbers (got {box!r})") \
            from None
    if not (np.all(np.isfinite(lo)) and np.all(np.isfinite(hi)) and np.all(lo < hi)):
        raise ValueError(f"box must be finite with lo < hi on every axis (got {lo.tolist()}, "
                         f"{hi.tolist()})")
    return lo, hi


def field(shape_or_scene, shape_id=None, box=None):
    """The ``Field`` that ``mesh`` meshes (same arguments); refuses unbounded shapes without
    a box."""
    shapes = _select(shape_or_scene, shape_id)
    if box is None:
        unbounded = [s for s in shapes if s.record.bound[0] != "box"]
        if unbounded:
            names = ", ".join(_name(s) for s in unbounded)
            raise ValueError(f"{names} is unbounded: give a box to mesh it in "
                             "(box=(lo, hi), --box x0,y0,z0,x1,y1,z1)")
    else:
        box = _check_box(box)
    return Field(shapes, box)


def mesh(shape_or_scene, step=None, resolution=None, shape_id=None, box=None, progress=None,
         normals=False):
    """Triangles of every SDF shape of a loaded scene (or one shape, or the one with id
    ``shape_id``) in world space: (vertices float64 (N, 3), faces int64 (M, 3)), watertight,
    outward-oriented, vertices within ``NEWTON_TOL`` step of the zero set.

    ``step``: the grid spacing (world units); or ``resolution``: cells along the longest side
    of the bounding box (default ``DEFAULT_RESOLUTION``). ``box`` = (lo, hi): the region
    meshed, the solid cut to it (required for an unbounded shape such as ``sdf_plane``).
    ``progress``: called as progress(fraction, stage) as the work goes. ``normals``: also
    return the unit gradient at each vertex (N, 3), the third item."""
    if step is not None and resolution is not None:
        raise ValueError("give step or resolution, not both")
    if step is not None and not (isinstance(step, (int, float)) and math.isfinite(step)
                                 and step > 0):
        raise ValueError(f"step must be a finite number > 0 (got {step!r})")
    if resolution is not None and not (isinstance(resolution, int) and resolution >= 2):
        raise ValueError(f"resolution must be an integer >= 2 (got {resolution!r})")
    f = field(shape_or_scene, shape_id, box)
    report = progress if progress is not None else (lambda fraction, stage: None)
    lo, hi = f.bbox
    if np.any(hi <= lo):
        raise ValueError("the region to mesh is empty (the box does not meet the shapes)")
    h = float(step) if step is not None else float(
        (hi - lo).max() / (resolution or DEFAULT_RESOLUTION))
    vol, origin = _grid(f, lo, hi, h, report)
    verts, faces = _triangles(vol, origin, h)
    if len(faces) == 0:
        raise ValueError(f"no surface found at step {h:g}: the shapes miss the box, or are "
                         "thinner than the step")
    report(0.0, "surface")
    verts, n = _project(f, verts, h)
    report(1.0, "surface")
    faces = faces.astype(np.int64)
    return (verts, faces, n) if normals else (verts, faces)


def _grid(f, lo, hi, h, report):
    """The assembled grid (float32, F where a block may hold the surface, elsewhere its
    block centre's value) and its origin."""
    B = BLOCK
    lo = lo - MARGIN * h - GRID_OFFSET * h
    cells = np.ceil((hi + MARGIN * h - lo) / h).astype(np.int64)
    nb = np.maximum(1, -(-cells // B))
    n = nb * B + 1
    if int(np.prod(n)) > MAX_SAMPLES:
        raise ValueError(f"step {h:g} needs a grid of {n[0]}x{n[1]}x{n[2]} samples (over "
                         f"{MAX_SAMPLES:,}): give a larger step")
    origin = lo
    bi = np.stack(np.meshgrid(*[np.arange(k) for k in nb], indexing="ij"), -1).reshape(-1, 3)
    centres = origin + (bi * B + 0.5 * B) * h
    fc = f.evaluate(centres)
    half_diag = 0.5 * math.sqrt(3.0) * B * h
    active = np.abs(fc) <= half_diag * (1.0 + 1e-4) + 1e-6 * h
    fc = fc.reshape(tuple(nb))
    ix = [np.minimum(np.arange(k) // B, m - 1) for k, m in zip(n, nb)]
    vol = fc[np.ix_(*ix)]
    blocks = bi[active]
    off = np.stack(np.meshgrid(*[np.arange(B + 1)] * 3, indexing="ij"), -1).reshape(-1, 3)
    per = max(1, BATCH // len(off))
    flat = vol.reshape(-1)
    for s in range(0, len(blocks), per):
        idx = (blocks[s:s + per, None, :] * B + off[None]).reshape(-1, 3)
        values = f.evaluate(origin + idx * h)
        values[values == 0.0] = np.float32(1e-7 * h)   # no sample exactly on the surface
        flat[np.ravel_multi_index(idx.T, tuple(n))] = values
        report(min(1.0, (s + per) / max(1, len(blocks))), "field")
    return vol, origin


def _triangles(vol, origin, h):
    try:
        from skimage import measure
    except ImportError:
        raise ImportError("mitsdf.mesh needs scikit-image: pip install 'mitsdf[mesh]'") \
            from None
    if vol.min() >= 0.0 or vol.max() <= 0.0:
        return np.zeros((0, 3)), np.zeros((0, 3), np.int64)
    verts, faces, _, _ = measure.marching_cubes(
        vol, level=0.0, spacing=(h, h, h), gradient_direction="descent",
        allow_degenerate=False)
    return verts.astype(np.float64) + origin, faces


def _project(f, verts, h):
    """Newton steps along the gradient onto F = 0 (each move at most h); the unit normals."""
    if len(verts) == 0:
        return verts, np.zeros((0, 3))
    v = verts.copy()
    eps = FD * h
    for _ in range(NEWTON_STEPS):
        F, g = f.value_and_gradient(v, eps)
        todo = np.abs(F) > NEWTON_TOL * h
        if not todo.any():
            break
        g2 = np.maximum((g * g).sum(1), 1e-12)
        move = (F / g2)[:, None] * g
        length = np.linalg.norm(move, axis=1)
        move *= np.minimum(1.0, h / np.maximum(length, 1e-300))[:, None]
        v[todo] -= move[todo]
    # What Dr.Jit evaluates is the float32 point: keep that one.
    v = v.astype(np.float32).astype(np.float64)
    _, g = f.value_and_gradient(v, eps)
    n = g / np.maximum(np.linalg.norm(g, axis=1), 1e-30)[:, None]
    return v, n
