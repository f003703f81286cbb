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
3. Triangles, with ``creases=True`` (the default): dual contouring. Each grid edge whose
   ends differ in sign is a crossing, found along the edge by Illinois false position
   (``CROSSING_STEPS``) with the field's normal there (central differences, half-width
   ``HERMITE_FD`` steps). Each cell crossed holds one vertex per surface patch (the patches
   of Nielson's dual marching cubes: the cell's crossings joined face by face; on an
   ambiguous face each inside corner is cut off alone, a rule of the face, so both of its
   cells agree): the minimiser of the quadratic error sum (n . (v - x))^2 over the patch's
   crossings (Ju et al. 2002), solved about their mass point with eigenvalues below
   ``QEF_CUT`` of the largest dropped (Lindstrom's truncated pseudo-inverse: a flat patch
   gives a point on its plane, two planes a point on their crease, three the corner), and
   clamped to the cell. Each crossing edge gives a quad of the four cells' vertices, wound
   with the outward normal, split into two triangles along the diagonal whose midpoint lies
   nearer the surface (along a crease, the crease). The mesh is closed and every edge in two
   faces once each way, unless two cells' patches would meet twice across their shared face
   (a non-manifold edge): then, and with ``creases=False``, scikit-image's
   ``measure.marching_cubes`` (Lewiner) on the same grid, whose winding with
   ``gradient_direction="descent"`` (indexed x, y, z; F < 0 inside) is outward. Marching
   cubes cuts a crease by up to 0.75 step; dual contouring keeps it (docs/bench/meshes.md).
4. Vertices moved onto the zero set by Newton steps along the gradient (central differences,
   half-width ``FD`` steps, evaluated in the same batch as the field), each move at most one
   step and kept only where it lowers |F| (else halved), until |F| <= ``NEWTON_TOL`` * step.
   A vertex on a crease has F = 0 already. At a kink (a fractal's inner corners) Newton may
   not settle: such a vertex of a dual-contouring cell is bisected towards the cell's nearest
   corner of the other sign, which brackets a zero.

The grid is dense (float32): about 4 bytes per sample of the bounding box; above
``MAX_SAMPLES`` samples a step is refused.
"""

import math
import time

import drjit as dr
import mitsuba as mi
import numpy as np

from mitsdf.shapes.shape_record import is_sdf_shape

BLOCK = 8                    # cells per block edge
BATCH = 1 << 21              # points per Dr.Jit evaluation
DEFAULT_RESOLUTION = 128     # cells along the longest side when neither step nor resolution
NEWTON_TOL = 1e-4            # |F| <= NEWTON_TOL * step after projection (the goal: 1e-3)
NEWTON_STEPS = 10
BACKTRACK = 4                # halvings of a Newton step that does not lower |F|
BISECTIONS = 30              # halvings of a cell corner's segment (2^-30 of a step)
FD = 0.05                    # central differences' half-width, in steps
GRID_OFFSET = 1.0 / math.pi  # of a step: the grid's samples avoid round coordinates
MARGIN = 2                   # steps of grid outside the bounding box
MAX_SAMPLES = 400_000_000    # 1.6 GB of float32 grid
CROSSING_STEPS = 3           # Illinois steps along a grid edge to its crossing (creases)
HERMITE_FD = 0.01            # the crossings' normals: central differences, in steps
QEF_CUT = 0.01               # eigenvalues of the quadratic error below this fraction dropped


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

    def has_uv(self):
        return any(r.uv is not None for r, _, _, _ in self.parts)

    def uv(self, points):
        """The parameterisation's uv (float64 (N, 2)) at ``points`` on the surface: that of
        the shape whose field is the smallest there (its record's uv at the centred local
        point, as ``mitsdf.trace.shape_trace.surface_uv`` at a hit; a composite's is its nearest
        child's); (0, 0) where that shape has none. None where no shape has one."""
        if not self.has_uv():
            return None
        pts = np.ascontiguousarray(points, dtype=np.float32)
        out = np.zeros((len(pts), 2))
        with dr.suspend_grad():
            for s in range(0, len(pts), BATCH):
                p = pts[s:s + BATCH]
                x = mi.Point3f(mi.Float(p[:, 0]), mi.Float(p[:, 1]), mi.Float(p[:, 2]))
                best, uv = None, mi.Point2f(0.0)
                for r, unit, lo, hi in self.parts:
                    q = mi.Vector3f(r.values["to_local"] @ x - r.values["center"])
                    d = dr.abs(r.local_distance(q) * unit)
                    here = mi.Point2f(0.0) if r.uv is None else mi.Point2f(r.uv(q, r.params)[0])
                    if best is None:
                        best, uv = d, here
                    else:
                        nearer = d < best
                        best, uv = dr.select(nearer, d, best), dr.select(nearer, here, uv)
                dr.eval(uv)
                out[s:s + BATCH] = np.stack([uv.x.numpy(), uv.y.numpy()], 1)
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
        from mitsdf.trace.query import sdf_shapes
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


def uv(shape_or_scene, vertices, shape_id=None, box=None):
    """uv (float64 (N, 2)) of the parameterisation at mesh vertices (``Field.uv``; the same
    arguments as ``mesh``), or None where no shape meshed has one. A triangle across a seam
    (u wrapping from 1 to 0) interpolates across the whole range: vertices are not split."""
    return field(shape_or_scene, shape_id, box).uv(vertices)


def mesh(shape_or_scene, step=None, resolution=None, shape_id=None, box=None, progress=None,
         normals=False, creases=True):
    """Triangles of every SDF shape of a loaded scene (or one shape, or the one with id
    ``shape_id``) in world space: (vertices float64 (N, 3), faces int64 (M, 3)), watertight,
    outward-oriented, vertices within ``NEWTON_TOL`` step of the zero set.

    ``step``: the grid spacing (world units); or ``resolution``: cells along the longest side
    of the bounding box (default ``DEFAULT_RESOLUTION``). ``box`` = (lo, hi): the region
    meshed, the solid cut to it (required for an unbounded shape such as ``sdf_plane``).
    ``progress``: called as progress(fraction, stage) as the work goes. ``normals``: also
    return the unit gradient at each vertex (N, 3), the third item. ``creases``: dual
    contouring, vertices on creases and corners (False: marching cubes, which rounds them)."""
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
    if vol.min() >= 0.0 or vol.max() <= 0.0:
        raise ValueError(f"no surface found at step {h:g}: the shapes miss the box, or are "
                         "thinner than the step")
    report(0.0, "surface")
    dual = _dual_contour(f, vol, origin, h) if creases else None
    if dual is None:
        verts, faces = _triangles(vol, origin, h)
        verts, n = _project(f, verts, h)
    else:
        verts, quads, mass, corners = dual
        verts, n = _project(f, verts, h, corners)
        # Two vertices may land on one point (two cells' vertices on the same point of a
        # crease): distinct in the mesh, one once a file's corners are welded by position.
        # Those after the first start again from their crossings' mass point instead.
        for _ in range(2):
            again = _coincident(verts)
            if len(again) == 0:
                break
            verts[again], n[again] = _project(f, mass[again], h, (corners[0][again], corners[1][again]))
        if len(_coincident(verts)):
            verts, faces = _triangles(vol, origin, h)
            verts, n = _project(f, verts, h)
        else:
            faces = _split(f, verts, quads)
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


def _project(f, verts, h, corners=None):
    """Vertices moved onto F = 0; (vertices, unit normals). Newton steps along the gradient
    (each move at most h), each accepted only where it lowers |F| (else halved, up to
    ``BACKTRACK`` times): at a kink of the field (the Menger sponge's inner corners, a
    medial plane) a full step overshoots and the plain iteration cycles (it left vertices
    0.58 step off). ``corners``: where given, the (N, 3) points of opposite sign (a corner of
    each vertex's cell) for the vertices Newton leaves above ``NEWTON_TOL`` step: those are
    bisected along the segment to that point, which brackets a zero."""
    if len(verts) == 0:
        return verts, np.zeros((0, 3))
    v = verts.copy()
    eps = FD * h
    F, g = f.value_and_gradient(v, eps)
    for _ in range(NEWTON_STEPS):
        todo = np.flatnonzero(np.abs(F) > NEWTON_TOL * h)
        if len(todo) == 0:
            break
        g2 = np.maximum((g[todo] ** 2).sum(1), 1e-12)
        move = (F[todo] / g2)[:, None] * g[todo]
        move *= np.minimum(1.0, h / np.maximum(np.linalg.norm(move, axis=1), 1e-300))[:, None]
        for _ in range(BACKTRACK):
            c = v[todo] - move
            Fc, gc = f.value_and_gradient(c, eps)
            ok = np.abs(Fc) < np.abs(F[todo])
            v[todo[ok]], F[todo[ok]], g[todo[ok]] = c[ok], Fc[ok], gc[ok]
            todo, move = todo[~ok], 0.5 * move[~ok]
            if len(todo) == 0:
                break
    left = np.flatnonzero(np.abs(F) > NEWTON_TOL * h)
    if corners is not None and len(left):
        other = np.where((F[left] < 0)[:, None], corners[1][left], corners[0][left])
        v[left] = _bisect(f, v[left], F[left], other, h)
    # What Dr.Jit evaluates is the float32 point: keep that one.
    v = v.astype(np.float32).astype(np.float64)
    _, g = f.value_and_gradient(v, eps)
    n = g / np.maximum(np.linalg.norm(g, axis=1), 1e-30)[:, None]
    return v, n


def _bisect(f, a, fa, b, h):
    """Points of |F| <= NEWTON_TOL * h on the segments from a (F = fa) to b (F of the other
    sign), by bisection: each halving keeps the half whose ends differ in sign."""
    a, b = a.copy(), b.copy()
    for _ in range(BISECTIONS):
        m = 0.5 * (a + b)
        fm = f.evaluate(m).astype(np.float64)
        same = np.sign(fm) == np.sign(fa)
        a[same], fa[same] = m[same], fm[same]
        b[~same] = m[~same]
        if np.all(np.abs(fm) <= NEWTON_TOL * h):
            return m
    return np.where((np.abs(fa) <= NEWTON_TOL * h)[:, None], a, 0.5 * (a + b))


# ---- dual contouring: one vertex per surface patch of a cell, on the crease ----------------

def _others(a):
    return [x for x in range(3) if x != a]


def _cube():
    """The cube's 12 edges (corner pairs; corner c = x + 2 y + 4 z, edge a * 4 + b1 + 2 b2
    with b1, b2 the bits of the other two axes, ascending) and its 6 faces (4 corners in a
    cycle, the 4 edges between consecutive ones)."""
    edges = []
    for a in range(3):
        o = _others(a)
        for k in range(4):
            c0 = [0, 0, 0]
            c0[o[0]], c0[o[1]] = k & 1, k >> 1
            c1 = list(c0)
            c1[a] = 1
            edges.append((c0[0] + 2 * c0[1] + 4 * c0[2], c1[0] + 2 * c1[1] + 4 * c1[2]))
    index = {frozenset(e): i for i, e in enumerate(edges)}
    faces = []
    for a in range(3):
        o = _others(a)
        for s in range(2):
            cs = []
            for u, v in ((0, 0), (1, 0), (1, 1), (0, 1)):
                c = [0, 0, 0]
                c[a], c[o[0]], c[o[1]] = s, u, v
                cs.append(c[0] + 2 * c[1] + 4 * c[2])
            faces.append((cs, [index[frozenset((cs[i], cs[(i + 1) % 4]))] for i in range(4)]))
    return edges, faces


def _patch_table():
    """For each of the 256 inside/outside cases of a cell's corners: which surface patch
    (0, 1, ...) each of its 12 edges belongs to (-1: no crossing), the count of patches, and
    the faces a patch crosses twice (bit f set). On a face the crossings are paired by the
    contour there: the unique pair, or on an ambiguous face (diagonal corners inside) each
    inside corner cut off on its own, a rule of the face alone, so the two cells that share
    it agree. A patch is a cycle of crossings joined through the faces (Nielson's dual
    marching cubes)."""
    edges, faces = _cube()
    table = -np.ones((256, 12), np.int64)
    count = np.zeros(256, np.int64)
    twice = np.zeros(256, np.int64)
    for case in range(256):
        inside = [(case >> c) & 1 for c in range(8)]
        changing = [inside[a] != inside[b] for a, b in edges]
        parent = list(range(12))

        def find(x):
            while parent[x] != x:
                x = parent[x]
            return x
        pairs_of = []
        for cs, es in faces:
            sc = [e for e in es if changing[e]]
            if len(sc) == 2:
                pairs = [tuple(sc)]
            elif len(sc) == 4:
                pairs = [(es[(i - 1) % 4], es[i]) for i in range(4) if inside[cs[i]]]
            else:
                pairs = []
            pairs_of.append(pairs)
            for p, q in pairs:
                parent[find(p)] = find(q)
        roots = {}
        for e in range(12):
            if changing[e]:
                table[case, e] = roots.setdefault(find(e), len(roots))
        count[case] = len(roots)
        for fi, pairs in enumerate(pairs_of):
            if len(pairs) == 2 and table[case, pairs[0][0]] == table[case, pairs[1][0]]:
                twice[case] |= 1 << fi
    return table, count, twice


_PATCHES = None


def _dual_contour(f, vol, origin, h):
    """Vertices (one per surface patch of each cell crossed, the minimiser of the quadratic
    error of its crossings' tangent planes, clamped to the cell) and quads (one per grid edge
    whose ends differ in sign, joining the patches of the four cells around it, wound with
    the outward normal), or None where two cells' patches would share a face twice (a
    non-manifold edge; the caller falls back to marching cubes)."""
    global _PATCHES
    if _PATCHES is None:
        _PATCHES = _patch_table()
    table, count, twice = _PATCHES
    inside = vol < 0.0
    n = np.array(vol.shape)
    cells = tuple(n - 1)
    case = np.zeros(cells, np.uint8)
    for c in range(8):
        x, y, z = c & 1, (c >> 1) & 1, c >> 2
        case |= inside[x:x + cells[0], y:y + cells[1], z:z + cells[2]].astype(np.uint8) << c
    flat = case.reshape(-1)
    active = np.flatnonzero((flat != 0) & (flat != 255))
    acase = flat[active].astype(np.int64)
    del case, flat
    # Non-manifold where a patch crosses a face twice from both of its cells.
    bad = np.flatnonzero(twice[acase])
    for a in range(3):
        for side in (0, 1):
            mine = bad[(twice[acase[bad]] >> (2 * a + side)) & 1 == 1]
            if len(mine) == 0:
                continue
            cell = np.stack(np.unravel_index(active[mine], cells), 1)
            cell[:, a] += 2 * side - 1
            ok = (cell[:, a] >= 0) & (cell[:, a] < cells[a])
            nb = np.ravel_multi_index(cell[ok].T, cells)
            pos = np.clip(np.searchsorted(active, nb), 0, len(active) - 1)
            hit = active[pos] == nb
            if np.any(hit & ((twice[acase[pos]] >> (2 * a + 1 - side)) & 1 == 1)):
                return None
    per = count[acase]
    base = np.concatenate([[0], np.cumsum(per)[:-1]])
    vcell = np.repeat(active, per)
    nv = int(per.sum())

    quads, points, normals_at = [], [], []
    for a in range(3):
        o = _others(a)
        lo_sl = [slice(None)] * 3
        hi_sl = [slice(None)] * 3
        lo_sl[a], hi_sl[a] = slice(0, -1), slice(1, None)
        p = np.stack(np.nonzero(inside[tuple(lo_sl)] != inside[tuple(hi_sl)]), 1)
        if len(p) == 0:
            continue
        q = p.copy()
        q[:, a] += 1
        f0 = vol[tuple(p.T)].astype(np.float64)
        f1 = vol[tuple(q.T)].astype(np.float64)
        # The crossing along the edge: Illinois false position from the grid's values.
        ta, fa, tb, fb = np.zeros(len(p)), f0, np.ones(len(p)), f1
        for _ in range(CROSSING_STEPS):
            t = tb - fb * (tb - ta) / (fb - fa)
            x = origin + p * h
            x[:, a] += t * h
            ft = f.evaluate(x).astype(np.float64)
            flip = ft * fb < 0
            ta, fa = np.where(flip, tb, ta), np.where(flip, fb, 0.5 * fa)
            tb, fb = t, ft
        x = origin + p * h
        x[:, a] += np.clip(tb, 0.0, 1.0) * h
        g = f.gradient(x, HERMITE_FD * h)
        g /= np.maximum(np.linalg.norm(g, axis=1), 1e-30)[:, None]
        vid = np.empty((len(p), 4), np.int64)
        for k, (db, dc) in enumerate(((0, 0), (1, 0), (1, 1), (0, 1))):
            cell = p.copy()
            cell[:, o[0]] -= db
            cell[:, o[1]] -= dc
            pos = np.searchsorted(active, np.ravel_multi_index(cell.T, cells))
            vid[:, k] = base[pos] + table[acase[pos], 4 * a + db + 2 * dc]
        # (0,0), (1,0), (1,1), (0,1) turn about +a for a = x, z and about -a for a = y; the
        # outward normal is +a where the edge's lower end is inside.
        reverse = inside[tuple(p.T)] != (a != 1)
        vid[reverse] = vid[reverse][:, ::-1]
        quads.append(vid)
        points.append(x)
        normals_at.append(g)
    quads = np.concatenate(quads)
    x = np.concatenate(points)
    g = np.concatenate(normals_at)
    # The quadratic error of each vertex: sum over its crossings of (n . (v - x))^2.
    owner = quads.reshape(-1)
    xs, gs = np.repeat(x, 4, axis=0), np.repeat(g, 4, axis=0)
    ata = np.empty((nv, 3, 3))
    for i in range(3):
        for j in range(i, 3):
            ata[:, i, j] = ata[:, j, i] = np.bincount(owner, gs[:, i] * gs[:, j], nv)
    d = np.einsum("ij,ij->i", gs, xs)
    atb = np.stack([np.bincount(owner, gs[:, i] * d, nv) for i in range(3)], 1)
    m = np.stack([np.bincount(owner, xs[:, i], nv) for i in range(3)], 1)
    m /= np.maximum(np.bincount(owner, None, nv), 1)[:, None]
    w, u = np.linalg.eigh(ata)
    keep = w > QEF_CUT * w[:, -1:]
    inv = np.where(keep, 1.0 / np.where(keep, w, 1.0), 0.0)
    r = atb - np.einsum("nij,nj->ni", ata, m)
    v = m + np.einsum("nij,nj->ni", u, inv * np.einsum("nji,nj->ni", u, r))
    corner = np.stack(np.unravel_index(vcell, cells), 1)
    lo = origin + corner * h
    v = np.clip(v, lo, lo + h)
    return v, quads, m, _nearest_corners(inside, corner, origin, h, v)


def _nearest_corners(inside, corner, origin, h, v):
    """For each vertex (its cell's lowest corner ``corner``), the nearest of its cell's corners
    inside and the nearest outside: (inside (N, 3), outside (N, 3)) points. Every crossed cell
    has both."""
    best_in = np.full((len(v), 3), np.nan)
    best_out = np.full((len(v), 3), np.nan)
    d_in = np.full(len(v), np.inf)
    d_out = np.full(len(v), np.inf)
    for c in range(8):
        off = np.array([c & 1, (c >> 1) & 1, c >> 2])
        idx = corner + off
        p = origin + idx * h
        d = np.linalg.norm(p - v, axis=1)
        ins = inside[tuple(idx.T)]
        take_in = ins & (d < d_in)
        take_out = ~ins & (d < d_out)
        best_in[take_in], d_in[take_in] = p[take_in], d[take_in]
        best_out[take_out], d_out[take_out] = p[take_out], d[take_out]
    return best_in, best_out


def _coincident(v):
    """The vertices whose float32 position an earlier vertex already has."""
    _, first = np.unique(np.asarray(v, np.float32), axis=0, return_index=True)
    keep = np.zeros(len(v), bool)
    keep[first] = True
    return np.flatnonzero(~keep)


def _split(f, v, quads):
    """Each quad as two triangles, split along the diagonal whose midpoint lies nearer the
    surface (|F| there: along a crease, the crease), unless that gives a triangle of no
    area."""
    q = quads
    mid = np.concatenate([0.5 * (v[q[:, 0]] + v[q[:, 2]]), 0.5 * (v[q[:, 1]] + v[q[:, 3]])])
    fm = np.abs(f.evaluate(mid)).reshape(2, -1)
    t02 = [q[:, [0, 1, 2]], q[:, [0, 2, 3]]]
    t13 = [q[:, [0, 1, 3]], q[:, [1, 2, 3]]]

    def flat(tris):
        out = np.zeros(len(q), bool)
        for t in tris:
            a, b, c = v[t[:, 0]], v[t[:, 1]], v[t[:, 2]]
            out |= np.linalg.norm(np.cross(b - a, c - a), axis=1) == 0.0
        return out
    use02 = fm[0] <= fm[1]
    f02, f13 = flat(t02), flat(t13)
    use02 = np.where(f02 & ~f13, False, np.where(f13 & ~f02, True, use02))
    first = np.where(use02[:, None], t02[0], t13[0])
    second = np.where(use02[:, None], t02[1], t13[1])
    return np.concatenate([first, second])
