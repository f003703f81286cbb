"""The broad phase: Mitsuba's own acceleration structure over one box proxy per shape, so a
ray visits only the shapes whose bounds it enters, nearest first, in O(log N) per visit.

The proxies are ``cube`` meshes of a private ``mi.Scene``: each is a shape's clipping box
(or its soft-shadow box) carried to the world by the shape's ``to_world``, an oriented box
that holds exactly the region the shape's march is clipped to. A query walks the proxies'
faces along the ray: ``ray_intersect_preliminary`` from a cursor gives the next face and so
the next shape, which is marched over its own interval when the face is its entry face, and
the cursor moves past the face (the walk starts behind the origin, outside every box, so that
boxes around the origin are entered too). The walk ends when no face lies before the nearest
hit found so far, as an intersection program's traversal does.

Faces nearer to each other than ``FACE_STEP`` (relative) are one face to the walk, so two
shapes with exactly coincident boxes may hide one another (touching boxes are handled: a
shape whose entry lies within two steps behind the cursor is marched).

Shapes bounded by slabs (distorted planes) have no box: the query traces them for every ray.
"""

import functools

import drjit as dr
import mitsuba as mi
import numpy as np

from mitsdf import bounds, shape_trace

FACE_STEP = 1e-5      # the cursor moves this far past a face, relative to t (and absolute)
MAX_VISITS = 4096     # faces visited per ray at most (a safety bound; a visit moves on)


def _matrix(record):
    return record.host["to_world"][1][0].astype(np.float64)


@functools.lru_cache(maxsize=None)
def _unit_cube(variant):
    """The vertices of Mitsuba's ``cube`` ([-1, 1]^3), as (n, 3) float64 (loaded once)."""
    cube = mi.load_dict({"type": "scene", "c": {"type": "cube"}})
    return np.array(mi.traverse(cube)["c.vertex_positions"], np.float64).reshape(-1, 3)


def _cube(record, world, lo_key, hi_key):
    """The world transform of the unit cube onto a record's (centred, local) box."""
    lo, hi, c = (record.host[k][1].astype(np.float64) for k in (lo_key, hi_key, "center"))
    m = np.array(world, np.float64)
    box = np.diag([*(0.5 * (hi - lo)), 1.0])
    box[:3, 3] = c + 0.5 * (lo + hi)
    return mi.ScalarTransform4f(m @ box)


class Proxies:
    """Box proxies of ``table``'s box-bounded shapes; ``shadow``: their soft-shadow boxes.
    ``update`` moves them in place after an edit: a new proxy scene would compile anew."""

    def __init__(self, table, shadow=False):
        self.keys = ("shadow_lo", "shadow_hi") if shadow else ("bound_lo", "bound_hi")
        scene = {"type": "scene"}
        for i, record in enumerate(table.records):
            if record.bound[0] == "box":
                scene[f"p{i}"] = {"type": "cube", "to_world": self._box(record)}
        self.scene = mi.load_dict(scene)
        # pi.shape_index indexes scene.shapes(), which is not in the order given.
        order = [int(s.id()[1:]) for s in self.scene.shapes()]
        self._around()
        self.order = np.array(order, np.uint32)   # made a Dr.Jit array at each walk: see
        #                                          mitsdf.shape_table on the inputs' order
        self.unit = _unit_cube(mi.variant())

    def _box(self, record):
        return _cube(record, _matrix(record), *self.keys)

    def update(self, table, changed):
        """Move the proxies of the shapes ``changed`` (global indices) to their new boxes (and
        the box around them all)."""
        params = mi.traverse(self.scene)
        for i in changed:
            if table.records[i].bound[0] != "box":
                continue
            m = np.array(self._box(table.records[i]).matrix, np.float64)
            world = self.unit @ m[:3, :3].T + m[:3, 3]
            params[f"p{i}.vertex_positions"] = mi.Float(world.ravel().astype(np.float32))
        params.update()
        self._around()

    def _around(self):
        """The box around every proxy, padded so that a walk starts clearly outside them (as
        NumPy: made a Dr.Jit value at each walk, see mitsdf.shape_table)."""
        box = self.scene.bbox()
        lo, hi = np.array(box.min, np.float64), np.array(box.max, np.float64)
        pad = 1e-4 * (np.linalg.norm(hi - lo) + 1.0)
        self.around = (lo - pad).astype(np.float32), (hi + pad).astype(np.float32)

    def walk(self, ray, t_max, visit, state, active):
        """Call ``visit(k, cursor, state, lanes)`` for each shape k (global index, per lane)
        whose box the ray meets before ``t_max(state)``, nearest face first; ``visit``
        returns the new state. A shape is visited at its box's entry face (``first_face``).

        A ray that starts inside boxes would meet no entry face of theirs: the walk starts
        where the ray, followed backwards, leaves the box of all proxies (at t <= 0), so that
        every box it meets is entered through a face; boxes wholly behind the origin are
        passed without a march (their interval ends before t = 0)."""
        global_index = mi.UInt32(self.order)
        lo, hi = (dr.opaque(mi.Point3f, [float(c) for c in v]) for v in self.around)
        cursor = dr.minimum(bounds.clip_box(ray.o, ray.d, lo, hi)[0], 0.0)
        cursor = dr.select(dr.isfinite(cursor), cursor, 0.0)
        visits = mi.UInt32(0)
        active = mi.Bool(active)

        def cond(cursor, visits, active, *state):
            return active

        def body(cursor, visits, active, *state):
            local = mi.Ray3f(dr.fma(ray.d, cursor, ray.o), ray.d, ray.time, ray.wavelengths)
            local.maxt = t_max(state) - cursor
            pi = self.scene.ray_intersect_preliminary(local, active=active & (local.maxt > 0))
            found = active & pi.is_valid()
            k = dr.gather(mi.UInt32, global_index, pi.shape_index, found)
            state = visit(k, cursor, state, found)
            face = cursor + pi.t
            cursor = dr.select(found, dr.fma(dr.maximum(dr.abs(face), 1.0), FACE_STEP, face),
                               cursor)
            visits += 1
            active = found & (visits < MAX_VISITS)
            return (cursor, visits, active, *state)

        out = dr.while_loop((cursor, visits, active, *state), cond, body,
                            label="mitsdf.broad_phase")
        return out[3:]


def first_face(bound, record, ray, cursor):
    """Whether the face just found from ``cursor`` is the entry face of the box ``bound`` of
    ``record``: the entry lies at or beyond the cursor (two steps of slack: see the module
    docstring)."""
    o, d = shape_trace.local_ray(record, ray)
    t0, _ = shape_trace.clip(bound, o, d)
    slack = 2.0 * FACE_STEP * dr.maximum(dr.abs(cursor), 1.0)
    return t0 >= cursor - slack


class BroadPhase:
    """Many shapes: ``table``'s families traced through box proxies (``Proxies``)."""

    def __init__(self, table):
        self.table = table
        self.proxies = Proxies(table)
        self._shadow_proxies = None
        self.slabs = [i for i, r in enumerate(table.records) if r.bound[0] == "slab"]
        self.boxed = [f for f, fam in enumerate(table.families) if fam.record.bound[0] == "box"]

    @property
    def shadow_proxies(self):
        if self._shadow_proxies is None:   # made on the first soft shadow only
            self._shadow_proxies = Proxies(self.table, shadow=True)
        return self._shadow_proxies

    def refresh(self):
        """Follow edits of the shapes' records: new values in the same arrays' places, the
        proxies moved. Returns False where an edit changed a shape's family (a new
        ``BroadPhase`` is needed)."""
        changed = self.table.refresh()
        if changed is None:
            return False
        if changed:
            self.proxies.update(self.table, changed)
            if self._shadow_proxies is not None:
                self._shadow_proxies.update(self.table, changed)
        return True

    def _records(self, k, lanes, families=None):
        """(lanes of the family, its record gathered at k) per family (default: the boxed)."""
        family_of, local_of = self.table.indices()
        fam = dr.gather(mi.UInt32, family_of, k, lanes)
        loc = dr.gather(mi.UInt32, local_of, k, lanes)
        for f in self.boxed if families is None else families:
            mine = lanes & (fam == f)
            yield mine, self.table.families[f].gather(loc, mine)

    def nearest(self, ray, settings, t_best, winner, steps, active):
        """The nearest hit over the table's shapes before ``t_best``: (t, winner, steps),
        ``winner`` a global index (unchanged where no shape is nearer)."""
        for i in self.slabs:
            res = shape_trace.trace(self.table.records[i], ray, settings, t_best, active)
            closer = res.hit & (res.t < t_best)
            t_best = dr.select(closer, res.t, t_best)
            winner = dr.select(closer, i, winner)
            steps += res.steps

        def visit(k, cursor, state, lanes):
            t_best, winner, steps = state
            for mine, rec in self._records(k, lanes):
                mine &= first_face(rec.bound, rec, ray, cursor)
                res = shape_trace.trace(rec, ray, settings, t_best, mine)
                closer = res.hit & (res.t < t_best)
                t_best = dr.select(closer, res.t, t_best)
                winner = dr.select(closer, k, winner)
                steps += res.steps
            return t_best, winner, steps

        return self.proxies.walk(ray, lambda s: s[0], visit, (t_best, winner, steps), active)

    def blocked(self, ray, settings, blocked, active):
        """Whether a shape of the table blocks ``ray`` within (0, ray.maxt)."""
        for i in self.slabs:
            res = shape_trace.trace(self.table.records[i], ray, settings, ray.maxt,
                                    active & ~blocked)
            blocked |= res.hit

        def visit(k, cursor, state, lanes):
            blocked, = state
            for mine, rec in self._records(k, lanes):
                mine &= first_face(rec.bound, rec, ray, cursor) & ~blocked
                blocked |= shape_trace.trace(rec, ray, settings, ray.maxt, mine).hit
            return (blocked,)

        return self.proxies.walk(ray, lambda s: dr.select(s[0], 0.0, ray.maxt), visit,
                                 (blocked,), active & ~blocked)[0]

    def soft_shadow(self, ray, k_sharp, max_steps, settings, factor, active):
        """The darkest penumbra factor of the table's shapes along ``ray`` (0: blocked)."""
        for i in self.slabs:
            f, _ = shape_trace.soft_shadow(self.table.records[i], ray, ray.maxt, k_sharp,
                                           max_steps, settings, active & (factor > 0))
            factor = dr.minimum(factor, f)

        def visit(k, cursor, state, lanes):
            factor, = state
            for mine, rec in self._records(k, lanes):
                mine &= first_face(rec.shadow_bound, rec, ray, cursor) & (factor > 0)
                f, _ = shape_trace.soft_shadow(rec, ray, ray.maxt, k_sharp, max_steps, settings,
                                               mine)
                factor = dr.minimum(factor, f)
            return (factor,)

        return self.shadow_proxies.walk(ray, lambda s: dr.select(s[0] > 0, ray.maxt, 0.0),
                                        visit, (factor,), active & (factor > 0))[0]

    def geometry(self, winner, hit, fill, geometry):
        """``geometry`` (normal, uv, dp_du, dp_dv) where ``hit``, computed by
        ``fill(record, geometry)`` per family on the lanes its shapes won."""
        for mine, rec in self._records(winner, hit, range(len(self.table.families))):
            geometry = fill(mine, rec, geometry)
        return geometry
