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


class Distortion:
    """One shape's distortion and remap as Python floats: what its bounds and Lipschitz
    factor are worked out from. ``kernel_spec`` lists the values its kernel reads (only the
    enabled stages'); ``apply`` maps a point with those values."""

    def __init__(self, alpha=0.0, beta=0.0, axes="xyz", remap=None, distorted=False):
        """``distorted=True`` keeps the sin/cos stage in the kernels at beta = 0 too (a shape
        whose alpha or beta has gradients enabled: the derivative in beta is not 0 there)."""
        self.alpha, self.beta, self.axes = float(alpha), float(beta), axes
        self.remap = None if remap is None else tuple(float(v) for v in remap)
        self.index = [AXES.index(a) for a in axes]
        self.distorted = self.beta != 0.0 or distorted
        if self.remap is not None:
            gamma, delta, epsilon = self.remap
            self.scale = (epsilon - delta) / (2.0 * gamma)   # k
            self.shift = self.scale * gamma + delta          # c

    @property
    def identity(self):
        return not self.distorted and self.remap is None

    def lipschitz(self, linear_normal=None):
        """L of the map, or, with ``linear_normal`` (the unit normal n of a primitive that is
        the linear function n.q), of the primitive after the map: its gradient is
        n + (e.n) grad s, e the distorted axes' indicator, so 1 + |e.n| |alpha beta| bounds it
        (1 + |alpha beta| for the seed's rippled floor, against 1 + sqrt(3) |alpha beta|)."""
        L = 1.0
        if self.distorted and linear_normal is not None and self.remap is None:
            return 1.0 + abs(sum(linear_normal[i] for i in self.index)) * abs(self.alpha * self.beta)
        if self.distorted:
            L *= 1.0 + math.sqrt(len(self.index)) * abs(self.alpha * self.beta)
        if self.remap is not None:
            # Axes left out of the remap keep scale 1.
            L *= abs(self.scale) if len(self.index) == 3 else max(1.0, abs(self.scale))
        return L

    def kernel_spec(self):
        spec = []
        if self.distorted:
            spec += [("distort_alpha", mi.Float, self.alpha), ("distort_beta", mi.Float, self.beta)]
        if self.remap is not None:
            spec += [("remap_scale", mi.Float, self.scale), ("remap_shift", mi.Float, self.shift)]
        return spec

    def attached_values(self, source):
        """The kernel values of ``kernel_spec``, computed with Dr.Jit ops from the traversable
        values ``source`` (name -> Dr.Jit value, possibly attached): the same formulas as
        ``__init__``, so their derivatives are right (1/L has none that matters: only the
        detached march reads it).
        Returns name -> a function making the value (made only where it is needed)."""
        out = {}
        if self.distorted:
            out["distort_alpha"] = lambda: source["distort_alpha"]
            out["distort_beta"] = lambda: source["distort_beta"]
        if self.remap is not None:
            def scale():
                return ((source["remap_epsilon"] - source["remap_delta"])
                        / (2.0 * source["remap_gamma"]))
            out["remap_scale"] = scale
            out["remap_shift"] = lambda: scale() * source["remap_gamma"] + source["remap_delta"]

        return out

    def apply(self, q, k):
        """The mapped point; ``k`` holds the opaque values of ``kernel_spec``."""
        if self.identity:
            return q
        c = [q.x, q.y, q.z]
        if self.distorted:
            a = k["distort_alpha"]
            s = k["distort_beta"] * dr.sin(a * q.x) * dr.cos(a * q.y) * dr.sin(a * q.z)
            for i in self.index:
                c[i] = c[i] + s
        if self.remap is not None:
            for i in self.index:
                c[i] = dr.fma(c[i], k["remap_scale"], k["remap_shift"])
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
