"""sdf_phong: the seed's look. Sphere-traced primary hits (SDF and native shapes alike), an
ambient term, every light's BSDF-weighted radiance times a hard or soft shadow, and fog.

========================= ======= ===========================================================
``ambient``               rgb     ambient light, scaled by the surface's diffuse albedo (0.05)
``shadows``               string  "none", "hard" or "soft" ("soft")
``shadow_k``              float   penumbra sharpness k, > 0: larger is harder (8)
``shadow_max_steps``      integer step cap of the shadow march, >= 1 (96)
``fog_density``           float   fog factor exp(-density t^exponent), >= 0; 0 is off (0)
``fog_exponent``          float   exponent of t in the fog factor, > 0 (3)
``fog_color``             rgb     colour fog fades to (default: the background along the
                                  ray; black reproduces the seed)
{tracer_settings}
``hide_emitters``         boolean environment emitters are not seen as the background (false)
``warp``                  boolean differentiate the silhouettes seen by primary rays, by a
                                  warp field of the SDFs (``mitsdf.diff.warp``); needs a smooth
                                  film filter (e.g. gaussian) and a pinhole sensor (false)
``aovs``                  string  comma-separated extra channels: "depth", "normal", "steps"
                                  ("")
========================= ======= ===========================================================

``ambient`` and ``fog_color`` are light, and are upsampled as Mitsuba upsamples an emitter's
``<rgb>``: in spectral variants the sRGB model times the D65 illuminant, at each ray's
wavelengths; in mono variants their luminance.

The tracer settings are those of ``mitsdf.TracerSettings``. Lights are Mitsuba's own emitters read through ``sample_direction`` (``directional``, ``point``,
``spot``, ``area`` on native shapes, ...); environment emitters are the background instead.
Native occluders cast hard shadows. The shadow ray leaves the surface offset along the normal
by ten hit tolerances, which keeps the receiver from shadowing itself, and is aimed at the
light's sample from there; it stops short of the light's own surface. The seed's exp(-0.00005 t^3) fog is
``fog_density`` = 5e-5 with ``fog_color`` black.

Mitsuba's ``samples_per_pass`` and ``timeout`` are refused: the AD render this integrator
uses (Mitsuba's ``ADIntegrator.render``) would ignore them.

Derivatives, forward or reverse (``mi.render(..., params=...)``), come from one shading pass
with gradients on after the detached primal one, as Mitsuba's ``prb`` does for a path of one
vertex: BSDF, emitter and shape parameters through the hit (the exact implicit derivative
of each SDF hit) and its shading. With ``warp`` true the silhouettes seen by primary rays are
differentiated as in ``sdf_path``; shadow edges are not (the shadow's value is detached).

.. code-block:: xml

    <integrator type="sdf_phong">
        <string name="shadows" value="soft"/>
        <float name="shadow_k" value="12"/>
        <float name="fog_density" value="5e-5"/>
        <string name="aovs" value="depth,steps"/>
    </integrator>
"""

import drjit as dr
import mitsuba as mi

from mitsdf.diff import warp
from mitsdf.platform import kernel_data
from mitsdf.platform.props import (ConstantColor, ParameterError, check_value, fail,
                                   read_bool, read_float, read_int, read_rgb, read_string,
                                   reject_unknown)
from mitsdf.trace import dispatch, query
from mitsdf.trace.tracer import hit_tolerance
from mitsdf.trace.tracer_props import (TRACER_PROPERTIES, TRACER_TABLE_ROWS,
                                       read_tracer_settings)

# The tracer settings' rows of the parameter table, written once (mitsdf.platform.props).
__doc__ = __doc__.replace("{tracer_settings}\n", TRACER_TABLE_ROWS)
PLUGIN = "sdf_phong"
SHADOWS = ("none", "hard", "soft")
AOVS = {"depth": ["depth.T"], "normal": ["normal.X", "normal.Y", "normal.Z"],
        "steps": ["steps.N"]}
SHADOW_OFFSET = 10.0  # in hit tolerances
SHADOW_EPSILON = 1e-4  # a shadow ray stops this fraction short of the light, as Mitsuba's do


class SDFPhong(warp.WarpedRBIntegrator):
    # The module docstring is the plugin's reference; help() on the class shows it too.
    __doc__ = __doc__
    PLUGIN = PLUGIN

    def __init__(self, props):
        # Mitsuba's AD base class reads max_depth and rr_depth: sdf_phong has no paths.
        for name in ("max_depth", "rr_depth"):
            if name in props:
                fail(PLUGIN, name, "is a path tracer's setting: sdf_phong shades the first "
                     "hit only (use sdf_path)")
        read_bool(props, PLUGIN, "hide_emitters", False)
        read_bool(props, PLUGIN, "warp", False)
        super().__init__(props)
        self.ambient = read_rgb(props, PLUGIN, "ambient", 0.05)
        self.shadows = read_string(props, PLUGIN, "shadows", "soft")
        if self.shadows not in SHADOWS:
            fail(PLUGIN, "shadows", f"must be one of {', '.join(SHADOWS)} (got {self.shadows!r})")
        self.shadow_k = read_float(props, PLUGIN, "shadow_k", 8.0, positive=True)
        self.shadow_max_steps = read_int(props, PLUGIN, "shadow_max_steps", 96, 1)
        # Read by mi.SamplingIntegrator too (it is then no unknown property): honoured here.
        self.hide_emitters = bool(props.get("hide_emitters", False))
        self.fog_density = read_float(props, PLUGIN, "fog_density", 0.0)
        if self.fog_density < 0:
            fail(PLUGIN, "fog_density", f"must be >= 0 (got {self.fog_density})")
        self.fog_exponent = read_float(props, PLUGIN, "fog_exponent", 3.0, positive=True)
        self.fog_color = read_rgb(props, PLUGIN, "fog_color", 0.0) if "fog_color" in props else None
        self.settings = read_tracer_settings(props, PLUGIN)
        self.warp = bool(props.get("warp", False))
        aovs = [a.strip() for a in read_string(props, PLUGIN, "aovs", "").split(",") if a.strip()]
        for a in aovs:
            if a not in AOVS:
                fail(PLUGIN, "aovs", f"has unknown channel {a!r}; known: {', '.join(AOVS)}")
        self.aovs = aovs
        reject_unknown(props, PLUGIN, ["ambient", "shadows", "shadow_k", "shadow_max_steps",
                                       "fog_density", "fog_exponent", "fog_color", "aovs", "warp"]
                       + TRACER_PROPERTIES)
        self._density = dr.opaque(mi.Float, self.fog_density)
        self._ambient_accepted = [float(self.ambient[i][0]) for i in range(3)]
        self._upsample()

    def _upsample(self):
        """The ambient light and fog colour as emissions in the variant's spectrum (RGB, its
        luminance, or D65-upsampled as Mitsuba does for an emitter's <rgb>)."""
        self._ambient = ConstantColor([float(c[0]) for c in self.ambient], emissive=True)
        self._fog_color = (None if self.fog_color is None else
                           ConstantColor([float(c[0]) for c in self.fog_color], emissive=True))

    def aov_names(self):
        return [name for a in self.aovs for name in AOVS[a]]

    # ---- the pieces ------------------------------------------------------------------------
    def background(self, scene, ray):
        env = scene.environment()
        if env is None or self.hide_emitters:   # hide_emitters: as in Mitsuba's path
            return mi.UnpolarizedSpectrum(0.0)
        si = dr.zeros(mi.SurfaceInteraction3f)
        si.wi = -ray.d
        si.time = ray.time
        si.wavelengths = ray.wavelengths
        return mi.unpolarized_spectrum(env.eval(si))

    def shadow(self, scene, si, ds, active):
        """Fraction of the light that reaches ``si`` along ``ds`` (1: unshadowed)."""
        if self.shadows == "none":
            return mi.Float(1.0)
        n = dr.select(dr.dot(si.n, ds.d) >= 0, si.n, -si.n)
        offset = SHADOW_OFFSET * hit_tolerance(si.t, dr.norm(si.p), self.settings)
        o = dr.fma(n, offset, si.p)
        # Aim from the pushed-out origin itself: the direction and length of ds belong to the
        # unpushed point, and a slanted ray keeping them would end on (or past) the light's
        # own surface, which then shadows it.
        finite = dr.isfinite(ds.dist)
        to_light = ds.p - o
        dist = dr.norm(to_light)
        ray = mi.Ray3f(o, dr.select(finite, to_light / dist, ds.d), si.time, si.wavelengths)
        ray.maxt = dr.select(finite, dist * (1.0 - SHADOW_EPSILON), dr.inf)
        if self.shadows == "hard":
            return dr.select(query.ray_test(scene, ray, active, self.settings), 0.0, 1.0)
        return query.soft_shadow(scene, ray, self.shadow_k, self.shadow_max_steps, active,
                                 self.settings)

    def shade(self, scene, sampler, ray, active):
        """Radiance along ``ray``, whether it met anything, and the AOVs. Attached where the
        caller resumed gradients (the hit follows the parameters, and the ray where it is
        attached: ``warp``)."""
        si, steps = query.intersect_with_stats(scene, ray, active, self.settings)
        hit = si.is_valid()
        bsdf = dispatch.SceneCalls(scene).bsdf(si)
        ctx = mi.BSDFContext()
        L = self._ambient.eval(si.wavelengths) * bsdf.eval_diffuse_reflectance(si, hit)
        # Where the shadows' test runs kernels of its own (the marches it meets, packed:
        # ``query.defers_shadow_marches``), what comes after it is evaluated first, or each
        # of its kernels would trace the primary rays again. Not with gradients (replays).
        defer = (self.shadows != "none" and not dr.grad_enabled(si.p, si.n, ray.o, ray.d)
                 and query.defers_shadow_marches(scene, self.settings, self.shadows == "soft"))
        for emitter in scene.emitters():
            if emitter.is_environment():
                continue
            ds, radiance = emitter.sample_direction(si, sampler.next_2d(hit), hit)
            lit = hit & (ds.pdf > 0)
            f = bsdf.eval(ctx, si, si.to_local(ds.d), lit)
            # No shadow ray where the BSDF or the light gives nothing (the far side of a shape).
            lit &= dr.any(mi.unpolarized_spectrum(f * radiance) > 0)
            if defer:
                dr.eval(si, steps, L, ds, f, radiance, lit)
            L += dr.select(lit, f * radiance * self.shadow(scene, si, ds, lit), 0.0)
        background = self.background(scene, ray)
        L = dr.select(hit, L, background)
        if self.fog_density > 0:
            fog = dr.exp(-self._density * dr.power(dr.select(hit, si.t, dr.inf), self.fog_exponent))
            far = (self._fog_color.eval(ray.wavelengths) if self._fog_color is not None
                   else background)
            L = L * fog + far * (1.0 - fog)
        aovs = []
        for a in self.aovs:
            if a == "depth":
                aovs.append(dr.select(hit, si.t, 0.0))
            elif a == "normal":
                aovs += [dr.select(hit, c, 0.0) for c in (si.n.x, si.n.y, si.n.z)]
            else:
                aovs.append(mi.Float(steps))
        return mi.Spectrum(L), hit, aovs

    # ---- RBIntegrator (derivative renders: warp.WarpedRBIntegrator) ------------------------
    def sample(self, mode, scene, sampler, ray, δL=None, δaovs=None, state_in=None,
               active=True, **kwargs):
        """See ``mi.ad.integrators.common.RBIntegrator``: the primal phase shades detached;
        the differential phases shade again with gradients resumed (the same sampler
        replays the same light samples) and propagate through that one shading: forward
        returns the radiance's derivative, backward accumulates δL · L into the parameters.
        Nothing is replayed along a path: sdf_phong shades the first hit only."""
        with kernel_data.own_arrays():
            return self._sample(mode, scene, sampler, ray, δL, δaovs, active)

    def _sample(self, mode, scene, sampler, ray, δL, δaovs, active):
        active = mi.Bool(active)
        if mode == dr.ADMode.Primal:
            L, hit, aovs = self.shade(scene, sampler, mi.Ray3f(ray), active)
            return L, mi.Bool(True), aovs, L
        with dr.resume_grad():
            # Copied with gradients on: a copy made while they are suspended (as the callers
            # of the differential phases suspend them) would detach an attached ray (warp).
            L, hit, aovs = self.shade(scene, sampler, mi.Ray3f(ray), active)
            if mode == dr.ADMode.Forward:
                attached = [v for v in (L, *aovs) if dr.grad_enabled(v)]
                if attached:
                    dr.forward_to(*attached)
                return (dr.grad(L), mi.Bool(True), [dr.grad(a) for a in aovs],
                        dr.detach(L))
            adjoint = dr.sum(mi.Spectrum(δL) * L)
            for a, δa in zip(aovs, δaovs or []):
                adjoint += δa * a
            if dr.grad_enabled(adjoint):
                dr.backward_from(adjoint)
        return dr.detach(L), mi.Bool(True), [dr.detach(a) for a in aovs], dr.detach(L)

    def traverse(self, cb):
        cb.put("ambient", self.ambient, mi.ParamFlags.NonDifferentiable)
        cb.put("fog_density", self._density, mi.ParamFlags.NonDifferentiable)

    def parameters_changed(self, keys=[]):
        # An edit is checked as a load is (a refused one is undone); fog switched on (from 0)
        # enters the kernel.
        density = float(self._density[0])
        ambient = [float(self.ambient[i][0]) for i in range(3)]
        try:
            check_value(PLUGIN, "fog_density", density)
            if density < 0:
                fail(PLUGIN, "fog_density", f"must be >= 0 (got {density})")
            check_value(PLUGIN, "ambient", ambient)
            if min(ambient) < 0:
                fail(PLUGIN, "ambient", f"must be non-negative (got {ambient})")
        except ParameterError:
            mi.set_property(self._density, mi.Float(self.fog_density))
            mi.set_property(self.ambient, mi.Color3f(self._ambient_accepted))
            raise
        self.fog_density, self._ambient_accepted = density, ambient
        dr.make_opaque(self.ambient, self._density)
        self._upsample()

    def to_string(self):
        return (f"SDFPhong[shadows={self.shadows}, shadow_k={self.shadow_k}, "
                f"fog_density={self.fog_density}, settings={self.settings}]")


mi.register_integrator(PLUGIN, SDFPhong)
