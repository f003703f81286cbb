"""sdf_path: unidirectional path tracing through scenes of SDF and native shapes alike, with
multiple importance sampling of emitter and BSDF samples and Russian roulette, differentiable
by path replay as Mitsuba's ``prb``.

========================= ======= ===========================================================
``max_depth``             integer longest path depth, -1 for no limit; 1 shows only directly
                                  visible emitters, 2 gives direct illumination (6)
``rr_depth``              integer depth from which Russian roulette may end a path, >= 1 (5)
``hide_emitters``         boolean hide directly visible emitters: the environment turns
                                  black, area lights show what lies behind them (false)
{tracer_settings}
``warp``                  boolean differentiate the silhouettes seen by primary rays and
                                  the shadow edges that SDF shapes cast on what
                                  they see, by warp fields of the SDFs
                                  (``mitsdf.diff.warp``); needs a smooth film filter
                                  (e.g. gaussian) and a pinhole sensor (false)
========================= ======= ===========================================================

Mitsuba's ``samples_per_pass`` and ``timeout`` are refused: the AD render this integrator
uses (Mitsuba's ``ADIntegrator.render``) would ignore them.

``max_depth``, ``rr_depth`` and ``hide_emitters`` mean what they mean in Mitsuba's ``path``;
the other properties are the tracer settings of ``mitsdf.TracerSettings``, as in ``sdf_phong``.
Every ray, primary, bounce and shadow ray, goes through ``mitsdf.ray_intersect`` and
``mitsdf.ray_test``, so SDF shapes take part everywhere: they reflect, refract (a ray entering
an SDF solid finds its exit point), and cast shadows. Any Mitsuba BSDF and emitter may be used;
emitters sit on native shapes (an SDF shape cannot be an area light). Derivatives, forward or
reverse (``mi.render(..., params=...)``), are those of ``prb`` (BSDF and emitter parameters)
plus the interior derivatives of SDF hits with respect to shape parameters (the exact implicit
derivative of each hit; each bounce ray is spawned detached, as in ``prb``). Silhouettes
seen by primary rays are differentiated with ``warp`` true (a reparameterisation of the
primary rays by a warp field of the SDFs, after Vicini, Speierer and Jakob 2022: see
``mitsdf.diff.warp``; a gradient render costs about 4 times the plain gradient render at the
default ``warp_points`` and ``warp_refine``, 1.7 times with ``warp_grid`` 0.5 at 8 points (a
bias of O(g)), measured in ``docs/bench`` "Warp"; the primal
nothing more; within a few percent on smooth shapes, biased by ~15% at sharp edges such as
a box's). With ``warp`` the edges that SDF shapes cast on the first bounce are
differentiated too, in both of its samples (``mitsdf.diff.warp.first_bounce_terms``): the emitter
sample's direction (shadow edges; within 3% of finite differences on a sphere's and a
distorted sphere's shadow) and the BSDF sample's (what the bounce ray sees, e.g. a rippled
surface occluding itself). Not differentiated: edges seen by later bounces.

.. code-block:: xml

    <integrator type="sdf_path">
        <integer name="max_depth" value="8"/>
        <integer name="rr_depth" value="5"/>
    </integrator>
"""

import drjit as dr
import mitsuba as mi

from mitsdf.diff import warp
from mitsdf.platform.props import read_bool, read_int, reject_unknown
from mitsdf.shapes.shape_record import attached_once
from mitsdf.trace import dispatch, query
from mitsdf.trace.tracer_props import (TRACER_PROPERTIES, TRACER_TABLE_ROWS,
                                       read_tracer_settings)

# The tracer settings' rows of the parameter table, written once (mitsdf.platform.props).
__doc__ = __doc__.replace("{tracer_settings}\n", TRACER_TABLE_ROWS)
PLUGIN = "sdf_path"
mis_weight = mi.ad.integrators.common.mis_weight


def _check_props(props):
    """Type and range checks of the path properties, before Mitsuba's base classes read them
    (they would take a float ``max_depth`` as it is, and refuse others without a name)."""
    read_int(props, PLUGIN, "max_depth", 6, -1)
    read_int(props, PLUGIN, "rr_depth", 5, 1)
    for name in ("hide_emitters", "warp"):
        read_bool(props, PLUGIN, name, False)


class SDFPath(warp.WarpedRBIntegrator):
    # The module docstring is the plugin's reference; help() on the class shows it too.
    __doc__ = __doc__
    PLUGIN = PLUGIN
    EMITTER_WARP = True   # mitsdf.diff.warp adds the shadow edges of the first bounce's emitter sample

    def __init__(self, props):
        _check_props(props)
        super().__init__(props)  # max_depth, rr_depth; mi.SamplingIntegrator: hide_emitters
        self.settings = read_tracer_settings(props, PLUGIN)
        self.warp = bool(props.get("warp", False))
        reject_unknown(props, PLUGIN, ["max_depth", "rr_depth", "hide_emitters", "warp"]
                       + TRACER_PROPERTIES)

    # ---- the pieces ------------------------------------------------------------------------
    def intersect(self, scene, ray, active):
        return query.ray_intersect(scene, ray, mi.RayFlags.All, active, self.settings)

    def skip_area_emitters(self, scene, calls, ray, si, active):
        """``si`` moved past every area emitter it meets along ``ray`` (on lanes ``active``),
        as ``mi.Scene.skip_area_emitters`` does for ``path``'s ``hide_emitters``."""
        def on_emitter(si):
            return si.is_valid() & (calls.emitter(si) != None)  # noqa: E711 (a vectorised test)

        def cond(ray, si, active):
            return active & on_emitter(si)

        def body(ray, si, active):
            skip = cond(ray, si, active)
            ray = dr.select(skip, si.spawn_ray(ray.d), ray)
            si_next = self.intersect(scene, ray, skip)
            si = dr.select(skip, si_next, si)
            return ray, si, active

        return dr.while_loop((mi.Ray3f(ray), si, mi.Bool(active)), cond, body,
                             label="sdf_path.skip_area_emitters")[1]

    def visible(self, scene, si, ds, active):
        """Whether the emitter sample ``ds`` is unoccluded from ``si`` (SDF shapes included):
        a ray to the sample for finite emitters, along ``ds.d`` for infinite ones."""
        infinite = mi.has_flag(ds.emitter.flags(), mi.EmitterFlags.Infinite) | \
            ~dr.isfinite(ds.dist)
        to = si.spawn_ray_to(ds.p)
        along = si.spawn_ray(ds.d)
        ray = mi.Ray3f(dr.select(infinite, along.o, to.o), dr.select(infinite, along.d, to.d),
                       dr.select(infinite, along.maxt, to.maxt), si.time, si.wavelengths)
        return ~query.ray_test(scene, ray, active, self.settings)

    # ---- RBIntegrator (derivative renders: warp.WarpedRBIntegrator) ------------------------
    def sample(self, mode, scene, sampler, ray, δL, state_in, active, **kwargs):
        """See ``mi.ad.integrators.common.ADIntegrator.sample``: ``prb``'s loop, with the scene
        query of mitsdf in place of the native one. The shapes' attached records are made
        before the loop, whose replay traverses them (``shape_record.attached_once``)."""
        with attached_once([s.record for s in query.sdf_shapes(scene)], mode):
            return self._sample(mode, scene, sampler, ray, δL, state_in, active)

    @dr.syntax
    def _sample(self, mode, scene, sampler, ray, δL, state_in, active):
        primal = mode == dr.ADMode.Primal
        hide = self.hide_emitters
        valid_background = (not hide) and scene.environment() is not None
        if dr.hint(self.max_depth == 0, mode="scalar"):   # path: nothing at all
            return (mi.Spectrum(0.0), mi.Bool(False), [],
                    mi.Spectrum(0.0) if primal else mi.Spectrum(state_in))
        area_lights = any(mi.has_flag(e.flags(), mi.EmitterFlags.Surface)
                          for e in scene.emitters())
        bsdf_ctx = mi.BSDFContext()
        calls = dispatch.SceneCalls(scene)

        # With ``warp`` the differential phases get the primary ray attached (reparameterised
        # by mitsdf.diff.warp): its first intersection follows the warp; all else is detached.
        primary = ray if (self.warp and not primal) else None
        ray = mi.Ray3f(dr.detach(ray))
        depth = mi.UInt32(0)
        L = mi.Spectrum(0 if primal else state_in)       # radiance (what is left, replayed)
        δL = mi.Spectrum(δL if δL is not None else 0)    # differential radiance
        β = mi.Spectrum(1)                               # path throughput
        η = mi.Float(1)                                  # relative index of refraction
        active = mi.Bool(active)

        si_prev = dr.zeros(mi.SurfaceInteraction3f)
        bsdf_pdf_prev = mi.Float(1.0)
        bsdf_delta_prev = mi.Bool(True)

        # ``primary`` stays out of the loop state: state variables are copied as the loop
        # starts, with gradients suspended in the differential phases, which detached it.
        while dr.hint(active, max_iterations=self.max_depth, exclude=[primary],
                      label="sdf_path (%s)" % mode.name):
            active_next = mi.Bool(active)
            # Attached in the differential phases: interior derivatives of SDF hits (the
            # spawned rays stay detached, as in prb).
            with dr.resume_grad(when=not primal):
                ray_q = ray
                if dr.hint(primary is not None, mode="scalar"):
                    first = depth == 0
                    ray_q = mi.Ray3f(dr.select(first, dr.replace_grad(ray.o, primary.o), ray.o),
                                     dr.select(first, dr.replace_grad(ray.d, primary.d), ray.d),
                                     ray.maxt, ray.time, ray.wavelengths)
                si = self.intersect(scene, ray_q, active)
            if dr.hint(hide, mode="scalar"):
                # The skip is traced detached: a hit behind a hidden emitter has no geometry
                # derivative.
                # Only the lanes that met an emitter lose their attachment.
                skip = (depth == 0) & si.is_valid() & (calls.emitter(si) != None)  # noqa: E711
                si = dr.select(skip, self.skip_area_emitters(scene, calls, ray, dr.detach(si),
                                                             active & skip), si)
                active_next &= ~((depth == 0) & ~si.is_valid())   # the environment, hidden
            bsdf = calls.bsdf(si)

            # ---------------- emission found by the BSDF sample (or the camera) -------------
            ds = calls.direction_sample(si, si_prev)
            mis = mis_weight(bsdf_pdf_prev,
                             scene.pdf_emitter_direction(si_prev, ds, ~bsdf_delta_prev))
            with dr.resume_grad(when=not primal):
                Le = β * mis * ds.emitter.eval(si, active_next)

            # ---------------- emitter sampling ----------------------------------------------
            active_next &= (depth + 1 < self.max_depth) & si.is_valid()
            active_em = active_next & mi.has_flag(bsdf.flags(), mi.BSDFFlags.Smooth)
            # Mitsuba's visibility test does not see SDF shapes: tested below instead.
            ds, em_weight = scene.sample_emitter_direction(si, sampler.next_2d(), False,
                                                           active_em)
            active_em &= ds.pdf != 0.0

            with dr.resume_grad(when=not primal):
                if dr.hint(not primal, mode="scalar"):
                    # prb's re-attachment of the emitter sample (emitter parameters).
                    is_surface = mi.has_flag(ds.emitter.flags(), mi.EmitterFlags.Surface)
                    is_infinite = mi.has_flag(ds.emitter.flags(), mi.EmitterFlags.Infinite)
                    ds_diff = dr.zeros(mi.DirectionSample3f)
                    if dr.hint(area_lights, mode="scalar"):
                        textured = active_em & is_surface & mi.has_flag(
                            ds.emitter.flags(), mi.EmitterFlags.SpatiallyVarying)
                        ray_em = si.spawn_ray_to(ds.p)
                        ray_em.o = dr.fma(ray_em.d, ray_em.maxt, ray_em.o)
                        ray_em.maxt = dr.largest(ray_em.maxt)
                        # Emitters are native shapes, and nothing lies between: native query
                        # (its interaction over the scene's own shapes: mitsdf.trace.dispatch).
                        si_em = calls.surface_interaction(
                            scene.ray_intersect_preliminary(ray_em, active=textured), ray_em,
                            mi.RayFlags.All, textured)
                        ds_diff = dr.select(textured, calls.direction_sample(si_em, si),
                                            ds_diff)
                    else:
                        textured = mi.Bool(False)
                    ds_diff.d = dr.select(textured, ds_diff.d, dr.normalize(ds.p - si.p))
                    ds_diff.d = dr.select(~is_infinite, ds_diff.d, ds.d)
                    ds = dr.replace_grad(ds, ds_diff)
                    em_val = scene.eval_emitter_direction(si, ds, active_em)
                    inv_pdf = dr.select(ds.pdf != 0, dr.rcp(ds.pdf), 0)
                    em_weight = dr.replace_grad(em_weight, em_val * dr.detach(inv_pdf))

                wo = si.to_local(ds.d)
                bsdf_value_em, bsdf_pdf_em = bsdf.eval_pdf(bsdf_ctx, si, wo, active_em)
                mis_em = dr.select(ds.delta, 1, mis_weight(ds.pdf, bsdf_pdf_em))
                Lr_dir = β * mis_em * bsdf_value_em * em_weight

            # The shadow ray only where the sample would contribute. (A select of an attached
            # value under dr.suspend_grad breaks the replay's dr.forward_to: resume first.)
            lit = active_em & dr.any(dr.detach(Lr_dir) != 0)
            visible = self.visible(scene, si, ds, lit)
            with dr.resume_grad(when=not primal):
                Lr_dir = dr.select(visible, Lr_dir, 0)

            # ---------------- BSDF sampling (detached) --------------------------------------
            bsdf_sample, bsdf_weight = bsdf.sample(bsdf_ctx, si, sampler.next_1d(),
                                                   sampler.next_2d(), active_next)

            L = (L + Le + Lr_dir) if primal else (L - Le - Lr_dir)
            ray_next = si.spawn_ray(si.to_world(bsdf_sample.wo))
            η *= bsdf_sample.eta
            β *= bsdf_weight

            si_prev = dr.detach(si, True)
            bsdf_pdf_prev = bsdf_sample.pdf
            bsdf_delta_prev = mi.has_flag(bsdf_sample.sampled_type, mi.BSDFFlags.Delta)

            # ---------------- Russian roulette, as path and prb -----------------------------
            β_max = dr.max(mi.unpolarized_spectrum(β))
            active_next &= β_max != 0
            rr_prob = dr.minimum(β_max * η**2, 0.95)
            rr_active = depth >= self.rr_depth
            β[rr_active] *= dr.rcp(rr_prob)
            rr_continue = sampler.next_1d() < rr_prob
            active_next &= ~rr_active | rr_continue

            # ---------------- differential phase: replay ------------------------------------
            if dr.hint(not primal, mode="scalar"):
                with dr.resume_grad():
                    # L holds the radiance arriving through the sampled direction, detached:
                    # re-attach it through the BSDF value (the geometry is detached).
                    wo = bsdf_sample.wo
                    if dr.hint(primary is not None, mode="scalar"):
                        # The first bounce's direction held fixed in the world, not in the
                        # moving shading frame: the frame that mitsdf.diff.warp's bounce field
                        # assumes (first_bounce_terms: the edges seen along a fixed
                        # direction). Held in the frame, the direction turned with the
                        # normal and the edges' motion that this turn causes was in neither
                        # term: d/d distort_beta of a rippled sphere (r 0.6 off centre,
                        # depth 2) was 5.7% short, 1.4% with this.
                        d_world = dr.detach(si).to_world(bsdf_sample.wo)
                        wo = dr.select(depth == 0, si.to_local(d_world), wo)
                    bsdf_val = bsdf.eval(bsdf_ctx, si, wo, active_next)
                    Lo = Le + Lr_dir + L * dr.relative_grad(bsdf_val)
                    if dr.hint(mode == dr.ADMode.Backward, mode="scalar"):
                        dr.backward_from(δL * Lo)
                    else:
                        δL += dr.forward_to(Lo)

            depth[si.is_valid()] += 1
            active = active_next
            ray = ray_next

        return (L if primal else δL, (depth != 0) | valid_background, [], L)

    def to_string(self):
        return (f"SDFPath[max_depth={self.max_depth}, rr_depth={self.rr_depth}, "
                f"hide_emitters={self.hide_emitters}, warp={self.warp}, "
                f"settings={self.settings}]")


mi.register_integrator(PLUGIN, lambda props: SDFPath(props))
