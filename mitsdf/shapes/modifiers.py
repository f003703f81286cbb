"""Modifiers of an SDF shape's field, the nodes of a shape's tree that are not leaves or CSG.

Every mitsdf shape (primitive, ``register_sdf`` shape, composite) takes them. In the shape's
centred local frame q, in this order:

1. ``repeat`` s (vector, 0 on an axis: not repeated) with ``repeat_count`` n (vector of
   non-negative integers; absent: infinite): the union of copies at the lattice points s c,
   |c_i| <= n_i. Evaluated exactly also when a copy is wider than its cell (see
   ``repetition``).
2. ``elongate`` h (vector >= 0): q -> q - clamp(q, -h, h).
3. ``twist`` k (rad per unit y): rotate (x, z) by a = k y.
4. ``bend`` k (rad per unit x): rotate (x, y) by a = k x.
5. then the seed's distortion and remap (``mitsdf.shapes.domain``), then the distance;
6. on the value: ``round`` r >= 0 (d - r), then ``onion`` t >= 0 (|d| - t).

A modifier at its default adds no instruction: ``Modifiers`` holds the values as Python
floats, and only the enabled stages are written into the kernel (and read from it). A stage
whose value has gradients enabled stays in the kernel at its default too (its derivative
there is not 0).

Lipschitz factors (the tracer divides its steps by their product with the distortion's and
the primitive's): repetition (a min), elongation (a 1-Lipschitz map: its Jacobian is diagonal
with entries 0 or 1) and the value operators are 1-Lipschitz. Twist and bend are not: each is
a rotation by an angle k * (one coordinate), whose Jacobian is R + k w e^T with |w| = rho the
distance from the rotation axis; its largest singular value is (m + sqrt(m^2 + 4)) / 2, m =
|k| rho. Rho is bounded over the region the field is evaluated in (the shape's box carried
through the stages, ``Modifiers.bounds``), so the factor holds there. Outside it the field
is *guarded*: a shape with twist or bend returns there the larger of L * (distance to that
box) + r + t and its own field divided by how much larger the factor is on the way back to
the box (both lower bounds of L times the distance to the surface, positive after the value
operators, the second zero only on the surface), so the factor holds for every point a
march, a soft shadow, a repetition's neighbour or a parent composite evaluates, and a parent
that reads the value (round, onion, a smooth blend) sees no false surface at the box.
"""

import math

import drjit as dr
import mitsuba as mi

NAMES = ("repeat", "repeat_count", "elongate", "twist", "bend", "round", "onion")
VECTORS = ("repeat", "repeat_count", "elongate")


def spread(m):
    """Largest singular value of the Jacobian of a rotation by k * coordinate at m = |k| rho."""
    return 0.5 * (m + math.sqrt(m * m + 4.0))


class Modifiers:
    """One shape's modifiers as Python values: what decides its kernel code, its bounds and
    its Lipschitz factor. ``values``: name -> float or 3-list (``repeat_count`` None:
    infinite); ``grads``: the names whose traversable values have gradients enabled."""

    def __init__(self, values, grads=()):
        v = {n: values.get(n) for n in NAMES}
        self.values = v
        s = v["repeat"] or [0.0, 0.0, 0.0]
        self.axes = tuple(i for i in range(3) if s[i] > 0.0)   # the repeated axes
        self.limited = v["repeat_count"] is not None
        # A modifier whose value has gradients enabled stays in the kernel at its default
        # (its derivative there is not 0), except onion: at thickness 0 the solid would become
        # a shell of no thickness, which no ray crosses (its derivative there is undefined).
        self.on = {n: (n in grads and n != "onion") or (v[n] is not None and any(
            x != 0.0 for x in (v[n] if isinstance(v[n], list) else [v[n]])))
            for n in ("elongate", "twist", "bend", "round", "onion")}
        self.window = ()          # cells per repeated axis minus one (set by ``bounds``)
        self.lipschitz = 1.0      # twist and bend's factor (set by ``bounds``)
        self.cell = None          # the box one copy lies in (set by ``bounds``)
        self.total_lipschitz = 1.0  # the shape's whole factor (set by the shape): ``far``
        self.rhos = {}            # twist's and bend's rho over the cell (set by ``bounds``)

    @property
    def guarded(self):
        return self.on["twist"] or self.on["bend"]

    @property
    def domain_on(self):
        return bool(self.axes) or self.on["elongate"] or self.guarded

    @property
    def identity(self):
        return not self.domain_on and not self.on["round"] and not self.on["onion"]

    def key(self):
        """What of the kernel code the modifiers decide (a family's key)."""
        return (self.axes, self.limited if self.axes else None, self.window,
                tuple(n for n, on in self.on.items() if on))

    def kernel_spec(self):
        """(name, Dr.Jit type, value) of the values the enabled stages read."""
        v, spec = self.values, []
        if self.axes:
            spec += [("repeat", mi.Vector3f, v["repeat"]),
                     ("cell_lo", mi.Vector3f, self.cell[0]), ("cell_hi", mi.Vector3f, self.cell[1])]
            if self.limited:
                spec.append(("repeat_count", mi.Vector3f, v["repeat_count"]))
        for n in ("elongate", "twist", "bend", "round", "onion"):
            if self.on[n]:
                kind = mi.Vector3f if n in VECTORS else mi.Float
                spec.append((n, kind, v[n] if v[n] is not None else
                             ([0.0] * 3 if kind is mi.Vector3f else 0.0)))
        if self.guarded and not self.axes:
            spec += [("cell_lo", mi.Vector3f, self.cell[0]), ("cell_hi", mi.Vector3f, self.cell[1])]
        if self.guarded or self.axes:
            spec.append(("lipschitz", mi.Float, self.total_lipschitz))
        spec += [(f"{n}_rho", mi.Float, rho) for n, rho in self.rhos.items()]
        return spec

    # ---- bounds and the Lipschitz factor ------------------------------------------------
    def bounds(self, box, distortion):
        """The shape's bounds in q from the primitive's box (lo, hi) in its own frame, or None
        (unbounded): ("box", lo, hi), ("slab", axis normal, lo, hi) or ("all",). Sets the
        copy's box (``cell``), the repetition's window and twist and bend's Lipschitz factor."""
        pad = sum(float(self.values[n]) for n in ("round", "onion") if self.on[n])
        if box is None:
            return None
        lo, hi = [a - pad for a in box[0]], [b + pad for b in box[1]]
        lo, hi = distortion.preimage_box(lo, hi)
        if self.on["bend"]:     # bend keeps z and rho = |(x, y)|
            r = _rho(lo, hi, (0, 1))
            lo, hi = [-r, -r, lo[2]], [r, r, hi[2]]
        if self.on["twist"]:    # twist keeps y and rho = |(x, z)|
            r = _rho(lo, hi, (0, 2))
            lo, hi = [-r, lo[1], -r], [r, hi[1], r]
        if self.on["elongate"]:
            h = self.values["elongate"]
            # e(x) = x - clamp(x, -h, h) is monotone: the preimage of [a, b] is [a - h, b + h]
            # where it holds 0, else the interval shifted away from 0 by h.
            lo, hi = ([a + e if a > 0.0 else a - e for a, e in zip(lo, h)],
                      [b - e if b < 0.0 else b + e for b, e in zip(hi, h)])
        self.cell = (lo, hi)
        self.lipschitz = self._twist_bend_factor(lo, hi)
        if not self.axes:
            return "box", lo, hi
        s = self.values["repeat"]
        self.window = tuple(int(math.floor((hi[i] - lo[i]) / s[i])) + 1 for i in self.axes)
        lo, hi = list(lo), list(hi)
        free = [i for i in range(3) if i not in self.axes]
        for i in self.axes:
            if self.limited:
                n = self.values["repeat_count"][i]
                lo[i], hi[i] = lo[i] - s[i] * n, hi[i] + s[i] * n
        if not self.limited:
            if not free:
                return ("all",)
            i = free[0]
            e = [1.0 if j == i else 0.0 for j in range(3)]
            return "slab", e, lo[i], hi[i]
        return "box", lo, hi

    def _twist_bend_factor(self, lo, hi):
        """Twist's and bend's factor over the region the field is evaluated in: the copy's
        box, carried forward through elongation and twist (a box of what they can reach)."""
        if not self.guarded:
            return 1.0
        lo, hi = list(lo), list(hi)
        if self.on["elongate"]:
            h = self.values["elongate"]
            lo = [a - min(max(a, -e), e) for a, e in zip(lo, h)]
            hi = [b - min(max(b, -e), e) for b, e in zip(hi, h)]
        L = 1.0
        self.rhos = {}
        if self.on["twist"]:
            r = _rho(lo, hi, (0, 2))
            L *= spread(abs(self.values["twist"]) * r)
            self.rhos["twist"] = r
            lo, hi = [-r, lo[1], -r], [r, hi[1], r]
        if self.on["bend"]:
            self.rhos["bend"] = _rho(lo, hi, (0, 1))
            L *= spread(abs(self.values["bend"]) * self.rhos["bend"])
        return L

    def _spread_beyond(self, q, P):
        """How much larger than over the cell twist's and bend's factor is on the segments
        from q to the cell (a product of spread(|k| max(rho(q), rho_cell)) / spread(|k|
        rho_cell)): rho of the elongated point (|(x, z)| for twist, convex in q, and for bend
        |(x, y)|, or |q| behind a twist, which keeps the norm) is at most the larger of its
        values at the segment's ends, one of them in the cell."""
        e = q - dr.clip(q, -P["elongate"], P["elongate"]) if self.on["elongate"] else q
        rho = {"twist": dr.norm(mi.Vector2f(e.x, e.z)),
               "bend": dr.norm(e) if self.on["twist"] else dr.norm(mi.Vector2f(e.x, e.y))}
        ratio = mi.Float(1.0)
        for n in self.rhos:
            k = dr.abs(P[n])
            m, m0 = k * dr.maximum(rho[n], P[f"{n}_rho"]), k * P[f"{n}_rho"]
            ratio *= (m + dr.sqrt(dr.fma(m, m, 4.0))) / (m0 + dr.sqrt(dr.fma(m0, m0, 4.0)))
        return ratio

    # ---- the kernel ---------------------------------------------------------------------
    def domain(self, q, P):
        """Elongate, twist, bend (the enabled ones) of the point q."""
        if self.on["elongate"]:
            h = P["elongate"]
            q = q - dr.clip(q, -h, h)
        if self.on["twist"]:
            a = P["twist"] * q.y
            c, s = dr.cos(a), dr.sin(a)
            q = mi.Vector3f(c * q.x - s * q.z, q.y, s * q.x + c * q.z)
        if self.on["bend"]:
            a = P["bend"] * q.x
            c, s = dr.cos(a), dr.sin(a)
            q = mi.Vector3f(c * q.x - s * q.y, s * q.x + c * q.y, q.z)
        return q

    def value(self, d, P):
        if self.on["round"]:
            d = d - P["round"]
        if self.on["onion"]:
            d = dr.abs(d) - P["onion"]
        return d

    def far(self, b, P):
        """The field's value at distance b (local units, >= 0) outside every copy's box:
        L b + r + t, so that the value operators leave it positive and it stays a lower
        bound (see the module docstring)."""
        v = b * P["lipschitz"]
        for n in ("round", "onion"):
            if self.on[n]:
                v = v + P[n]
        return v

    def guard(self, inner):
        """``inner(q) -> (d, *payload)`` where q lies in the copy's box, ``far`` outside."""
        if not self.guarded:
            return inner

        def guarded(q, P):
            lo, hi = P["cell_lo"], P["cell_hi"]
            out = dr.maximum(dr.maximum(lo - q, q - hi), 0.0)
            b = dr.norm(out)
            d, *payload = inner(q, P)
            # Outside the cell also the field itself, divided by how much larger the factor
            # is on the way back to the cell (a lower bound too, zero only on the surface):
            # far(b) alone is 0 at the cell after round and onion, and a parent reading the
            # value (round, onion, a smooth blend) made a flat surface of the cell's box
            # (tests/test_properties_composition.py, test07). d - r - t >= 0 out there: the
            # cell holds the padded surface.
            pad = self.far(mi.Float(0.0), P)
            scaled = (d - pad) / self._spread_beyond(q, P) + pad
            return (dr.select(b > 0.0, dr.maximum(self.far(b, P), scaled), d), *payload)
        return guarded

    def repetition(self, inner):
        """The union of the copies of ``inner(q) -> (d, *payload)`` (payload: that of the
        nearest copy).

        Per repeated axis i, the copies whose box [lo + s c, hi + s c] can hold q are the
        K_i = floor((hi - lo) / s) + 1 cells up to m = floor((q - lo) / s); one more cell, on
        the side whose next box is nearer, makes the value exact near cell walls (Quilez's
        two cells per axis where K = 1). Copies outside that window are farther than the gap
        g to the nearest box left out, on some axis: the value is min(window, far(g)), a lower
        bound of the true distance everywhere, the true one wherever a copy in the window is
        the nearest. ``repeat_count``: cells clamped to |c| <= n (a clamped repeat evaluates
        the edge copy again), and no gap beyond the lattice's last copy."""
        if not self.axes:
            return inner
        axes, window = self.axes, self.window

        def repeated(q, P):
            s, lo, hi = P["repeat"], P["cell_lo"], P["cell_hi"]
            comps = [q.x, q.y, q.z]
            starts, gap = [], mi.Float(dr.inf)
            for i, K in zip(axes, window):
                m = dr.floor((comps[i] - lo[i]) / s[i])
                g_plus = lo[i] + s[i] * (m + 1.0) - comps[i]
                g_minus = comps[i] - (hi[i] + s[i] * (m - K))
                start = m - K + dr.select(g_plus < g_minus, 1.0, 0.0)
                first, last = start, start + K
                if self.limited:
                    n = P["repeat_count"][i]
                    first, last = dr.clip(first, -n, n), dr.clip(last, -n, n)
                below = comps[i] - (hi[i] + s[i] * (first - 1.0))
                above = lo[i] + s[i] * (last + 1.0) - comps[i]
                if self.limited:
                    below = dr.select(first - 1.0 >= -n, below, dr.inf)
                    above = dr.select(last + 1.0 <= n, above, dr.inf)
                gap = dr.minimum(gap, dr.minimum(below, above))
                starts.append((i, first, last))
            best = None
            for offsets in _grid([K + 1 for K in window]):
                c = list(comps)
                for (i, first, last), j in zip(starts, offsets):
                    cell = dr.minimum(first + j, last)
                    c[i] = comps[i] - s[i] * cell
                out = inner(mi.Vector3f(c[0], c[1], c[2]), P)
                if best is None:
                    best = list(out)
                else:
                    closer = out[0] < best[0]
                    best = [dr.select(closer, a, b) for a, b in zip(out, best)]
            far = self.far(gap, P)
            nearer_far = far < best[0]
            best[0] = dr.select(nearer_far, far, best[0])
            return tuple(best)
        return repeated


def _rho(lo, hi, axes):
    a, b = axes
    return math.sqrt(max(lo[a] ** 2, hi[a] ** 2) + max(lo[b] ** 2, hi[b] ** 2))


def _grid(sizes):
    if not sizes:
        yield ()
        return
    for rest in _grid(sizes[1:]):
        for j in range(sizes[0]):
            yield (j,) + rest


def compose(core, distortion, mods, payload=None):
    """The field q -> value of a shape whose distance in its own frame is ``core(q, P)``,
    through the modifiers and the distortion (``P``: every kernel value the field reads).
    With ``payload(q_modified, q_distorted, P) -> tuple``: the function q -> that tuple at
    the nearest copy instead (a composite's material, a modified shape's uv)."""
    def inner(q, P):
        qm = mods.domain(q, P)
        qd = distortion.apply(qm, P)
        d = core(qd, P)
        return (d,) if payload is None else (d, *payload(qm, qd, P))
    field = mods.repetition(mods.guard(inner))
    if payload is None:
        if field is inner and mods.identity:
            return lambda q, P: core(distortion.apply(q, P), P)
        return lambda q, P: mods.value(field(q, P)[0], P)
    return lambda q, P: field(q, P)[1:]
