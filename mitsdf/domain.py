"""The seed's domain distortions, as a map from a shape's local point to the primitive's frame.

Conventions: ``q`` is the local point (after the inverse of ``to_world`` and minus ``center``).
The sin/cos distortion adds s(q) = beta sin(alpha x) cos(alpha y) sin(alpha z) to each named
axis; the remap then sends each named axis through the affine
    q_i -> (q_i + gamma) / (2 gamma) (epsilon - delta) + delta = k q_i + c.
Only the enabled stages reach a kernel: with beta = 0 and no remap, ``apply`` is the identity
and traces no instruction.

The tracer steps by distance / L, so L must bound the map's Lipschitz constant:
|grad s| <= |alpha beta| (the squared gradient is multilinear in sin^2 of the three angles, so
its maximum, 1 after scaling, sits at a vertex), hence the distortion's Jacobian I + e grad(s)^T
has norm <= 1 + sqrt(k) |alpha beta| for k distorted axes; the remap scales by |k| on its axes.
"""

import math

import drjit as dr
import mitsuba as mi

AXES = "xyz"


class DomainMap:
    """The traversable values (``_alpha``, ``_beta``, ``_remap_values``) are edited in place
    by ``mi.traverse``; ``refresh`` re-derives the kernel's own copies from them, always in the
    same order, so that an edit changes values, never the kernel (Dr.Jit orders a kernel's
    inputs by their creation)."""

    def __init__(self, alpha=0.0, beta=0.0, axes="xyz", remap=None):
        # Opaque: editing a value through mi.traverse must not recompile the kernel.
        self._alpha = dr.opaque(mi.Float, alpha)
        self._beta = dr.opaque(mi.Float, beta)
        self._remap_values = None if remap is None else [dr.opaque(mi.Float, v) for v in remap]
        self.axes = axes
        self.index = [AXES.index(a) for a in axes]

    def values(self):
        """(alpha, beta, remap or None) as Python floats."""
        remap = None
        if self._remap_values is not None:
            remap = tuple(float(v[0]) for v in self._remap_values)
        return float(self._alpha[0]), float(self._beta[0]), remap

    def refresh(self):
        self.alpha, self.beta, self.remap = self.values()
        self.distorted = self.beta != 0.0
        self._k_alpha = dr.opaque(mi.Float, self.alpha)
        self._k_beta = dr.opaque(mi.Float, self.beta)
        if self.remap is not None:
            gamma, delta, epsilon = self.remap
            self.scale = (epsilon - delta) / (2.0 * gamma)   # k
            self.shift = self.scale * gamma + delta          # c
            self._scale = dr.opaque(mi.Float, self.scale)
            self._shift = dr.opaque(mi.Float, self.shift)

    @property
    def identity(self):
        return not self.distorted and self.remap is None

    def lipschitz(self):
        L = 1.0
        if self.distorted:
            L *= 1.0 + math.sqrt(len(self.index)) * abs(self.alpha * self.beta)
        if self.remap is not None:
            # Axes left out of the remap keep scale 1.
            L *= abs(self.scale) if len(self.index) == 3 else max(1.0, abs(self.scale))
        return L

    def apply(self, q):
        if self.identity:
            return q
        c = [q.x, q.y, q.z]
        if self.distorted:
            a = self._k_alpha
            s = self._k_beta * dr.sin(a * q.x) * dr.cos(a * q.y) * dr.sin(a * q.z)
            for i in self.index:
                c[i] = c[i] + s
        if self.remap is not None:
            for i in self.index:
                c[i] = dr.fma(c[i], self._scale, self._shift)
        return mi.Point3f(c[0], c[1], c[2])

    # ---- bounds: where in q can the mapped point land inside a given region -------------

    def preimage_box(self, lo, hi):
        """A box in q containing every q whose image lies in the box [lo, hi]."""
        lo, hi = list(lo), list(hi)
        if self.remap is not None:
            for i in self.index:
                a, b = (lo[i] - self.shift) / self.scale, (hi[i] - self.shift) / self.scale
                lo[i], hi[i] = min(a, b), max(a, b)
        if self.distorted:  # each named axis moved by s, |s| <= |beta|
            for i in self.index:
                lo[i] -= abs(self.beta)
                hi[i] += abs(self.beta)
        return lo, hi

    def preimage_slab(self, normal, offset, half_width):
        """Slab {q : lo <= n'.q <= hi} (n' unit) containing every q whose image lies within
        ``half_width`` of the plane n.q = offset (n unit)."""
        n, h = list(normal), float(offset)
        if self.remap is not None:  # n.(k q + c) on the remapped axes: still a plane
            for i in self.index:
                h -= n[i] * self.shift
                n[i] *= self.scale
        norm = math.sqrt(sum(v * v for v in n))
        n = [v / norm for v in n]
        h, w = h / norm, half_width / norm
        if self.distorted:
            w += abs(self.beta) * sum(abs(n[i]) for i in self.index)
        return n, h - w, h + w
