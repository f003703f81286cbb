"""SDFShape: the base of every mitsdf shape plugin (not a plugin itself).

Mitsuba 3.9.1 cannot subclass ``mi.Shape`` from Python, so an SDF shape is a ``mi.Mesh``
*carrier*: eight vertices at its world bounding-box corners and one degenerate face, which give
a correct ``scene.bbox()`` and are never hit. It carries the distance function, its bounds,
its Lipschitz bound and its BSDF; ``mitsdf.ray_intersect`` calls ``trace`` and ``interaction``,
shaped like a real shape's ``ray_intersect_preliminary`` and ``compute_surface_interaction``.

Parameters common to every SDF shape (the primitive's own are in its plugin's docstring):

================ ========= =========================================================
``center``       point     centre of the primitive in its object frame (0 0 0)
``to_world``     transform object-to-world (identity); any invertible affine map
``bsdf``         nested    surface material (diffuse)
``distort_alpha`` float    frequency alpha of the seed's sin/cos distortion (0)
``distort_beta`` float     amplitude beta (0: distortion off)
``distort_axes`` string    the axes the distortion is added to, a non-empty subset of "xyz"
``remap_gamma``, ``remap_delta``, ``remap_epsilon`` float  the seed's remap, applied after the
                 distortion on the same axes; off unless all three are given
================ ========= =========================================================

The distortion and remap act on q = (inverse of to_world)(p) - center.
"""

import math

import drjit as dr
import mitsuba as mi
import numpy as np

from mitsdf import bounds as bounds_mod
from mitsdf.domain import DomainMap
from mitsdf.props import (check_finite, check_value, fail, read_float, read_string,
                          read_transform, read_vector, reject_unknown)
from mitsdf.shadow import soft_shadow
from mitsdf.tracer import TraceResult, sphere_trace

BOUNDS_PAD = 1e-3  # relative padding of the bounding box
COMMON = ("center", "to_world", "bsdf", "distort_alpha", "distort_beta", "distort_axes",
          "remap_gamma", "remap_delta", "remap_epsilon")
REMAP = ("remap_gamma", "remap_delta", "remap_epsilon")


class Param:
    """A primitive parameter: ``kind`` is "float" or "vector"."""

    def __init__(self, name, kind, default, positive=False):
        self.name, self.kind, self.default, self.positive = name, kind, default, positive

    def read(self, props, plugin):
        reader = read_float if self.kind == "float" else read_vector
        return reader(props, plugin, self.name, self.default, self.positive)

    def opaque(self, value):
        return dr.opaque(mi.Float if self.kind == "float" else mi.Vector3f, value)


def _scalars(value):
    """A Python float or list of floats from a Dr.Jit value (one lane)."""
    if isinstance(value, mi.Float):
        return float(value[0])
    return [float(value.x[0]), float(value.y[0]), float(value.z[0])]


class SDFShape(mi.Mesh):
    PARAMS = ()   # the primitive's parameters (tuple of Param)

    # ---- what a primitive provides ---------------------------------------------------------
    def distance(self, q):
        """Signed distance (exact or bound, 1-Lipschitz) in the primitive's frame."""
        raise NotImplementedError

    def local_bounds(self):
        """("box", lo, hi) or ("slab", unit normal, offset): where the surface lies, in the
        primitive's frame, as Python floats."""
        raise NotImplementedError

    def validate(self, values):
        """Checks between parameters (each is already finite, and > 0 where declared)."""

    # ---- construction ---------------------------------------------------------------------
    def __init__(self, props):
        plugin = props.plugin_name()
        self.plugin = plugin
        self.values = {p.name: p.read(props, plugin) for p in self.PARAMS}
        self.validate(self.values)
        # The traversable values; the kernel reads its own copies, made by _update.
        self.params = {p.name: p.opaque(self.values[p.name]) for p in self.PARAMS}
        self.center = dr.opaque(mi.Point3f, read_vector(props, plugin, "center", [0, 0, 0]))

        self.to_world = read_transform(props, plugin)

        alpha = read_float(props, plugin, "distort_alpha", 0.0)
        beta = read_float(props, plugin, "distort_beta", 0.0)
        axes = read_string(props, plugin, "distort_axes", "xyz")
        given = [k for k in REMAP if k in props]
        if given and len(given) != 3:
            missing = [k for k in REMAP if k not in given]
            fail(plugin, missing[0], f"is missing: the remap needs all of {', '.join(REMAP)}")
        remap = tuple(read_float(props, plugin, k, 0.0) for k in REMAP) if given else None
        self._check_domain(alpha, beta, axes, remap)
        self.domain = DomainMap(alpha, beta, axes, remap)

        super().__init__(plugin, 8, 1, props)
        # The XML loader merges meshes that share a BSDF into one plain mesh, which would
        # drop the carrier; a mesh attribute exempts it from merging.
        self.add_attribute("face_mitsdf_carrier", 1, [1.0])
        reject_unknown(props, plugin, [p.name for p in self.PARAMS] + list(COMMON))
        self._carrier_view = False
        self._update()

    def _check_domain(self, alpha, beta, axes, remap):
        plugin = self.plugin
        check_finite(plugin, "distort_alpha", [alpha])
        check_finite(plugin, "distort_beta", [beta])
        for k, v in zip(REMAP, remap or ()):
            check_finite(plugin, k, [v])
        if not axes or any(a not in "xyz" for a in axes) or len(set(axes)) != len(axes):
            fail(plugin, "distort_axes", f"must be a non-empty subset of \"xyz\" (got {axes!r})")
        if remap is not None:
            gamma, delta, epsilon = remap
            if not gamma > 0:
                fail(plugin, "remap_gamma", f"must be > 0 (got {gamma})")
            if epsilon == delta:
                fail(plugin, "remap_epsilon", f"must differ from remap_delta (both {delta})")

    # ---- derived state, recomputed on every edit ------------------------------------------
    def _update(self):
        """Every value a kernel reads, re-made from the traversable ones in one fixed order:
        Dr.Jit orders a kernel's inputs by creation, so a different order would compile a new
        kernel for an edit that changed only values."""
        matrix = [[float(self.to_world.matrix[i][j][0]) for j in range(4)] for i in range(4)]
        check_finite(self.plugin, "to_world", [v for row in matrix for v in row])
        det = _det3([row[:3] for row in matrix])
        if not abs(det) > 1e-30:
            fail(self.plugin, "to_world", "must be invertible")
        self.domain.refresh()
        self.kp = {p.name: p.opaque(self.values[p.name]) for p in self.PARAMS}
        self.k_center = dr.opaque(mi.Point3f, _scalars(self.center))
        m = np.array(matrix, dtype=np.float64)
        self.k_to_world = mi.Transform4f(m.astype(np.float32))
        self.k_to_local = mi.Transform4f(np.linalg.inv(m).astype(np.float32))
        dr.make_opaque(self.k_to_world, self.k_to_local)
        self.lipschitz = self.domain.lipschitz()
        self._inv_lipschitz = dr.opaque(mi.Float, 1.0 / self.lipschitz)
        self._set_bounds(matrix)

    def _set_bounds(self, matrix):
        """Clipping bounds in the centred local frame; the carrier's box in world space."""
        kind, *data = self.local_bounds()
        c = _scalars(self.center)
        if kind == "box":
            lo, hi = self.domain.preimage_box(*data)
            # Pad so that a ray enters the bounds clearly outside a surface that touches them.
            pad = BOUNDS_PAD * max(max(abs(v) for v in lo), max(abs(v) for v in hi))
            lo, hi = [v - pad for v in lo], [v + pad for v in hi]
            self.bound = ("box", dr.opaque(mi.Point3f, lo), dr.opaque(mi.Point3f, hi))
            # Soft shadows see the shape from afar: outside a margin m its penumbra term
            # k h / t >= k m / t is 1 for t <= k m, so this box is exact out to that distance.
            m = 0.5 * math.sqrt(sum((b - a) ** 2 for a, b in zip(lo, hi)))
            self.shadow_bound = ("box", dr.opaque(mi.Point3f, [v - m for v in lo]),
                                 dr.opaque(mi.Point3f, [v + m for v in hi]))
            corners = [[(hi if (k >> i) & 1 else lo)[i] + c[i] for i in range(3)] for k in range(8)]
        else:
            n, h = data
            n, lo, hi = self.domain.preimage_slab(n, h, 0.0)
            pad = BOUNDS_PAD * (abs(lo) + abs(hi)) + 1e-6
            lo, hi = lo - pad, hi + pad
            self.bound = ("slab", dr.opaque(mi.Vector3f, n), dr.opaque(mi.Float, lo),
                          dr.opaque(mi.Float, hi))
            self.shadow_bound = self.bound   # a plane casts no penumbra on rays that miss it
            # An infinite plane has no finite box: the carrier marks its point nearest the centre.
            mid = 0.5 * (lo + hi)
            corners = [[ci + mid * ni for ci, ni in zip(c, n)]] * 8
        world = [[sum(matrix[i][j] * p[j] for j in range(3)) + matrix[i][3] for i in range(3)]
                 for p in corners]
        self._set_carrier([v for p in world for v in p])

    def _set_carrier(self, positions):
        self._carrier_view = True
        try:
            params = mi.traverse(self)
            params["vertex_positions"] = mi.Float(positions)
            params["faces"] = mi.UInt32([0, 0, 0])
            params.update()
        finally:
            self._carrier_view = False

    # ---- mi.traverse -----------------------------------------------------------------------
    def traverse(self, cb):
        if self._carrier_view:
            return super().traverse(cb)
        flags = mi.ParamFlags.NonDifferentiable
        for p in self.PARAMS:
            cb.put(p.name, self.params[p.name], flags)
        cb.put("center", self.center, flags)
        cb.put("to_world", self.to_world, flags)
        cb.put("distort_alpha", self.domain._alpha, flags)
        cb.put("distort_beta", self.domain._beta, flags)
        if self.domain.remap is not None:
            for k, v in zip(REMAP, self.domain._remap_values):
                cb.put(k, v, flags)
        cb.put("bsdf", self.bsdf(), mi.ParamFlags.Differentiable)

    def parameters_changed(self, keys=[]):
        if self._carrier_view:
            return super().parameters_changed(keys)
        values = {p.name: check_value(self.plugin, p.name, _scalars(self.params[p.name]),
                                      p.positive) for p in self.PARAMS}
        self.validate(values)
        self.values = values
        check_finite(self.plugin, "center", _scalars(self.center))
        alpha, beta, remap = self.domain.values()
        self._check_domain(alpha, beta, self.domain.axes, remap)
        self._update()

    # ---- the shape interface used by mitsdf.ray_intersect ---------------------------------
    def local_distance(self, q):
        """Distance bound at q, the local point relative to ``center``."""
        return self.distance(self.domain.apply(q))

    def local_ray(self, ray):
        """The ray in the centred local frame, where tracing keeps the most float precision."""
        return self.k_to_local @ ray.o - self.k_center, self.k_to_local @ ray.d

    def trace(self, ray, settings, tmax, active=True):
        """Nearest hit of ``ray`` in (0, tmax]; ``TraceResult`` with t in world units."""
        o, d = self.local_ray(ray)
        exact = self.exact_intersection(o, d) if self.domain.identity else None
        if exact is not None:
            t = exact
            hit = mi.Bool(active) & (t >= 0) & (t <= tmax) & dr.isfinite(t)
            zero = mi.UInt32(0)
            return TraceResult(dr.select(hit, t, dr.inf), hit, zero, mi.Bool(False))
        t0, t1 = _clip(self.bound, o, d)
        step_scale = self._inv_lipschitz / (dr.norm(d) * settings.lipschitz_scale)
        return sphere_trace(self.local_distance, o, d, t0, dr.minimum(t1, tmax), step_scale,
                            settings, active)

    def soft_shadow(self, ray, tmax, k, max_steps, settings, active=True):
        """Penumbra factor in [0, 1] (0: blocked) of this shape along a shadow ray."""
        o, d = self.local_ray(ray)
        t0, t1 = _clip(self.shadow_bound, o, d)
        step_scale = self._inv_lipschitz / (dr.norm(d) * settings.lipschitz_scale)
        return soft_shadow(self.local_distance, o, d, t0, dr.minimum(t1, tmax), step_scale, k,
                           max_steps, settings, active)

    def exact_intersection(self, o, d):
        """A closed form, where the undistorted primitive has one worth using (else None)."""
        return None

    def normal(self, ray, t, settings=None):
        """Unit world normal at o + t d, pointing out of the solid: the exact gradient by AD,
        or central differences when ``settings.normals == "fd"`` (measured in the benchmark)."""
        o, d = self.local_ray(ray)
        q = dr.detach(dr.fma(d, t, o))
        if settings is not None and settings.normals == "fd":
            h = settings.fd_step
            g = mi.Vector3f([self.local_distance(q + h * e) - self.local_distance(q - h * e)
                             for e in (mi.Vector3f(1, 0, 0), mi.Vector3f(0, 1, 0),
                                       mi.Vector3f(0, 0, 1))])
        else:
            with dr.resume_grad():
                dr.enable_grad(q)
                f = self.local_distance(q)
                dr.backward_from(f)
                g = dr.detach(dr.grad(q))
        return dr.normalize(mi.Vector3f(self.k_to_world @ mi.Normal3f(g)))

    def to_string(self):
        vals = ", ".join(f"{k}={v}" for k, v in self.values.items())
        d = self.domain
        extra = f", distort(alpha={d.alpha}, beta={d.beta}, axes={d.axes!r})" if d.distorted else ""
        if d.remap is not None:
            extra += f", remap(gamma, delta, epsilon={d.remap})"
        return f"{type(self).__name__}[{vals}, center={_scalars(self.center)}{extra}]"


def _clip(bound, o, d):
    if bound[0] == "box":
        return bounds_mod.clip_box(o, d, bound[1], bound[2])
    return bounds_mod.clip_slab(o, d, *bound[1:])


def _det3(a):
    return (a[0][0] * (a[1][1] * a[2][2] - a[1][2] * a[2][1])
            - a[0][1] * (a[1][0] * a[2][2] - a[1][2] * a[2][0])
            + a[0][2] * (a[1][0] * a[2][1] - a[1][1] * a[2][0]))
