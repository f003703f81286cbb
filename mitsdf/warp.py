"""Silhouette derivatives of primary rays (and, ``emitter_term``, the shadow edges cast on what
they see): warp fields built from the SDFs, after Vicini, Speierer and Jakob 2022
("Differentiable signed distance function rendering"), used by ``sdf_path`` and ``sdf_phong``
with ``warp`` true (shadow edges: ``sdf_path`` only).

The pixel integral I_p = int h(x_p - u) L(u, theta) du over film positions u (h the smooth
reconstruction filter) is reparameterised by u = u' + V(u') - detach(V(u')), V a film-space
displacement field whose derivative is the motion of the silhouettes with the parameters and
which is continuous in u. Its primal value is 0: the rays, the image and the primal phase are
those of the plain render. The derivative of each sample then has three parts:

- the radiance along the attached ray through u (interior terms and the radiance's change as
  the ray follows the warp: the ray is attached at depth 0 in ``sdf_path.sample``);
- the Jacobian 1 + div V - detach(div V) (a weight on the sample);
- the filter weight h(x_p - u) at the attached splat position.

The field. At points x_k along the detached primary ray (P stratified points, the tracer
setting ``warp_points``, through each shape's bounding box, grown by ``GROW``), the level set
of shape i moves with velocity v_k = -(d f / d theta) grad f / |grad f|^2 (f evaluated with
the attached record at the detached point, grad f detached). Each point is weighted by
w_k = s(x_k) / (E + |f| + DELTA
(grad f . d)^2 / |grad f|^2)^3, large where the ray grazes the surface (s a taper that vanishes
on the grown box, so that V stays continuous where a ray leaves it), and its motion is mapped
to the film through the camera Jacobian (finite differences of the sensor's rays: perspective
and orthographic alike). V = sum w_k du_k / (W0 + sum w_k). At a silhouette the weights
concentrate at the grazing point, where v is the silhouette's motion (a bias of order E / R
relative, R the curvature radius; E the tracer setting ``warp_epsilon``). div V is taken by central differences of V in film space.

Shadow edges (``emitter_term``, integrators with ``EMITTER_WARP``). The emitter sample of the
first bounce's next-event estimation (the surface the primary ray meets, SDF or native) has
a direction d; the integral over directions is reparameterised by d' = normalize(d + V),
V tangent to the sphere of directions, built by the same ``_field`` on the shadow ray (its
Jacobian: the tangent frame of d, the origin fixed; points up to the emitter sample). Its
velocity is the level set's relative to the shadow ray's own motion at a fixed sample, as
``prb`` attaches the sample (towards a fixed point of the emitter from the attached surface
point). The term N = mis * bsdf(d') * weight * (1 + div V - detach(div V)), everything but
V and div V detached and the visibility that of d, enters the splat as N - detach(N) (primal
0): ``sample``'s replay gives the rest of that sample's derivative. This field must vanish at
the emitter's own outline (seen from the shading point a discontinuity that does not move):
its background weight is that of a point ``K_EM`` times its regulariser (``warp_shadow_epsilon``) from the surface, so that it is
concentrated at the shadow edges (measured with a regulariser of 1e-2 and ``K_EM`` 4, i.e. spread
over the small light: -5% to -10%; with K_EM 2, -12% from the normalisation). Measured
(tests/test_shadow_edges.py, a sphere's shadow on a native floor from a sphere light of
radius 0.15, 16 spp): radius -2247 (FD -2264), centre -1329 (-1358), a distorted sphere's
distort_beta 1164 (1159). Not handled: later bounces' shadow edges, the BSDF-sampled side
of the first bounce's direct light (its MIS share), delta emitters (point, spot, directional:
their shadow edges need a warp in the shading point, not in the sample), a textured
emitter's radiance along d' (evaluated at d). Cost (that scene, 48x48 at 16 spp, 2 cores,
warm, 96 points): forward gradient render 42 -> 63 ms, reverse 32 -> 39 ms (one shadow ray and one
attached intersection more per sample, five fields on P points).

Limits: the level-set motion is the silhouette's motion only where the surface is smooth: at
sharp edges (sdf_box) the warp is biased (measured: -15% on a box's half extent); box-bounded
shapes only (planes take no part); points are not cut at the first hit, so
a silhouette hidden behind another shape still warps the pixels in front of it (biased where a
hidden silhouette lies close to a visible one); pinhole sensors (no aperture); a reconstruction
filter other than ``box``. Forward and reverse mode. Cost: ``docs/bench``, "Warp" (measured on a
distorted sdf_sphere at 48x48, 16 spp: a forward gradient render 8.5 ms without the warp,
182 ms with 48 points, 305 ms with 96; reverse 8.3, 144 and 282 ms; error against finite
differences 4.7% at 24 points, 1.4% at 48, 1.2% at 96).
The points of all rays are one wide array, summed per ray by a scatter-add: the kernel holds
one distance and gradient evaluation per shape, not P.
"""

import drjit as dr
import mitsuba as mi
from mitsuba.ad.integrators.common import RBIntegrator, mis_weight

from mitsdf import bounds, dispatch, query
from mitsdf.props import refuse_ignored_by_ad_render
from mitsdf.shape_record import attached
from mitsdf.shape_trace import local_gradient

# The quadrature points per ray and shape and the regularisers EPS and EPS_EM are tracer
# settings (``warp_points``, ``warp_epsilon``, ``warp_shadow_epsilon``; defaults 48, 1e-2,
# 3e-3); the constants below are the rest of the fields' design.
GROW = 1.5         # the box the points lie in: the bound's half extents times GROW
DELTA = 1.0        # weight of the grazing term (grad f . d)^2 / |grad f|^2
W0 = 1.0           # background weight: V tends to 0 far from every surface
H_JAC = 1e-2       # film-space step (pixels) of the camera Jacobian
H_DIV = 5e-2       # film-space step (pixels) of the divergence
# The emitter sample's field (``emitter_term``) must vanish at the edge of the emitter as seen
# from the shading point (a discontinuity that does not move): its background weight is that
# of a point K_EM * EPS_EM from the surface, so that V is a shadow edge's motion within a few
# EPS_EM of its grazing point (a bias of 1 / K_EM^3 at most) and tends to 0 beyond.
K_EM = 4.0
H_EM = 3e-4        # step (radians, in the sphere of directions) of its divergence


def check(plugin, sensor):
    """Refuse what the warp does not handle, naming the integrator ``plugin``."""
    rfilter = sensor.film().rfilter()
    if rfilter.is_box_filter():
        raise ValueError(f"{plugin}: warp needs a smooth reconstruction filter on the film "
                         "(e.g. gaussian): a box filter has no derivative in the sample position")
    if sensor.needs_aperture_sample():
        raise ValueError(f"{plugin}: warp supports pinhole sensors only (no aperture)")


def _rays(sensor, u, time):
    """The sensor's rays through film positions u (pixels, as ``sample_rays``' positions)."""
    film = sensor.film()
    scale = dr.rcp(mi.ScalarVector2f(film.crop_size()))
    offset = -mi.ScalarVector2f(film.crop_offset()) * scale
    ray, _ = sensor.sample_ray_differential(time=time, sample1=0.0,
                                            sample2=dr.fma(u, scale, offset),
                                            sample3=mi.Vector2f(0.0))
    return ray


def _gather(v, idx):
    """Gather of a vector (component-wise: Dr.Jit gathers from flat arrays)."""
    return type(v)(*[dr.gather(mi.Float, c, idx) for c in v])


def _perp(v, d):
    return v - dr.dot(v, d) * d


def _field(pairs, ray, jo, jd, points, eps, moving=None, w0=W0):
    """V at the rays ``ray`` (detached; points o + t d, 0 <= t <= maxt, d not necessarily
    normalised), with Jacobian columns jo, jd (d origin / du, d d / du): the ``points`` points
    of each ray in one wide array (ray-major), summed per ray. ``moving``: (o, d) attached
    (primal those of ``ray``) where the ray itself moves with the parameters at fixed u (a
    shadow ray from an attached point to an attached emitter sample): the velocity is then the
    level set's relative to the ray's point. ``eps``, ``w0``: the weights' regulariser and
    background weight."""
    m = dr.width(ray.o)
    j = dr.arange(mi.UInt32, m * points)
    r = j // points
    frac = (mi.Float(j % points) + 0.5) / points
    o, dw = _gather(ray.o, r), _gather(ray.d, r)
    if moving is not None:
        o_att, dw_att = _gather(moving[0], r), _gather(moving[1], r)
    maxt = dr.gather(mi.Float, ray.maxt, r) if dr.width(ray.maxt) > 1 else mi.Float(ray.maxt)
    d = dr.normalize(dw)
    jo = tuple(_gather(c, r) for c in jo)
    jd = tuple(_gather(c, r) for c in jd)
    num = mi.Vector2f(0.0)
    den = mi.Float(w0)
    for record, arecord in pairs:
        v = record.values
        o_l = v["to_local"] @ o - v["center"]
        d_l = v["to_local"] @ dw
        lo, hi = record.bound[1], record.bound[2]
        mid, half = 0.5 * (lo + hi), 0.5 * GROW * (hi - lo)
        t0, t1 = bounds.clip_box(o_l, d_l, mid - half, mid + half)
        t0, t1 = dr.maximum(t0, 0.0), dr.minimum(t1, maxt)
        valid = t1 > t0
        # Rays missing the box (t0, t1 maybe infinite): harmless finite points of weight 0.
        t0, t1 = dr.select(valid, t0, 0.0), dr.select(valid, t1, 0.0)
        t = t0 + frac * (t1 - t0)
        q = dr.fma(d_l, t, o_l)
        # The distance once per point: attached (for the level set's motion below); its
        # primal is the detached record's value at the same point.
        av = arecord.values
        x = dr.fma(dw, t, o) if moving is None else dr.fma(dw_att, t, o_att)
        fa = arecord.local_distance(av["to_local"] @ x - av["center"])
        f = dr.detach(fa)
        g = local_gradient(record, q)
        gw = mi.Vector3f(v["to_world"] @ mi.Normal3f(g))     # world gradient
        g2 = dr.maximum(dr.squared_norm(gw), 1e-12)
        rq = (q - mid) / half
        taper = dr.square(dr.maximum(1.0 - dr.square(rq.x), 0.0)) * \
            dr.square(dr.maximum(1.0 - dr.square(rq.y), 0.0)) * \
            dr.square(dr.maximum(1.0 - dr.square(rq.z), 0.0))
        w = taper / dr.power(eps + dr.abs(f) + DELTA * dr.square(dr.dot(gw, d)) / g2, 3)
        w = dr.select(valid, w, 0.0)
        # The level set's motion at the world point x (relative to x's own where ``moving``):
        # only its derivative.
        vel = -(fa - dr.detach(fa)) * gw / g2
        # Displacement du (film or sample space) with (jo + t jd) du = vel, perpendicular to
        # the ray.
        a1 = _perp(jo[0] + t * jd[0], d)
        a2 = _perp(jo[1] + t * jd[1], d)
        b = _perp(vel, d)
        m11, m12, m22 = dr.dot(a1, a1), dr.dot(a1, a2), dr.dot(a2, a2)
        r1, r2 = dr.dot(a1, b), dr.dot(a2, b)
        inv = dr.rcp(dr.maximum(m11 * m22 - m12 * m12, 1e-30))
        du = mi.Vector2f((m22 * r1 - m12 * r2) * inv, (m11 * r2 - m12 * r1) * inv)
        wdu = w * dr.select(valid, du, 0.0)
        num += mi.Vector2f(_sum_per_ray(wdu.x, r, m), _sum_per_ray(wdu.y, r, m))
        den += _sum_per_ray(w, r, m)
    return num / den


def _sum_per_ray(value, r, m):
    """Sum of the points of each ray: a scatter-add inside the kernel (the wide array of points
    is never stored)."""
    out = dr.zeros(mi.Float, m)
    dr.scatter_add(out, value, r)
    return out


def reparameterise(scene, sensor, pos, time, settings):
    """Attached film positions u = pos + V - detach(V) and the Jacobian weight
    1 + div V - detach(div V) (primal values pos and 1), or (pos, 1) where no SDF parameter
    has gradients enabled. Call with gradients resumed."""
    pairs = _sdf_pairs(scene)
    if not pairs:
        return pos, mi.Float(1.0)
    pos = dr.detach(pos)
    with dr.suspend_grad():
        r0 = _rays(sensor, pos, time)
        rx = _rays(sensor, pos + mi.Vector2f(H_JAC, 0.0), time)
        ry = _rays(sensor, pos + mi.Vector2f(0.0, H_JAC), time)
    jo = ((rx.o - r0.o) / H_JAC, (ry.o - r0.o) / H_JAC)
    jd = ((rx.d - r0.d) / H_JAC, (ry.d - r0.d) / H_JAC)
    # Five evaluations in one wide array: u, u +- h ex, u +- h ey (the Jacobian of u for all:
    # it varies slowly).
    n = dr.width(pos)
    offsets = ((0.0, 0.0), (H_DIV, 0.0), (-H_DIV, 0.0), (0.0, H_DIV), (0.0, -H_DIV))
    idx = dr.arange(mi.UInt32, 5 * n) % n
    which = dr.arange(mi.UInt32, 5 * n) // n
    ox = mi.Float(0.0)
    oy = mi.Float(0.0)
    for i, (a, b) in enumerate(offsets):
        ox = dr.select(which == i, a, ox)
        oy = dr.select(which == i, b, oy)
    with dr.suspend_grad():
        u5 = _gather(pos, idx) + mi.Vector2f(ox, oy)
        ray5 = _rays(sensor, u5, dr.gather(mi.Float, mi.Float(time), idx)
                     if dr.width(time) > 1 else time)
    jo5 = tuple(_gather(j, idx) for j in jo)
    jd5 = tuple(_gather(j, idx) for j in jd)
    ray5 = mi.Ray3f(dr.detach(ray5.o), dr.detach(ray5.d))
    V5 = _field(pairs, ray5, jo5, jd5, settings.warp_points, settings.warp_epsilon)

    def part(i):
        return _gather(V5, dr.arange(mi.UInt32, n) + i * n)

    V = part(0)
    div = ((part(1).x - part(2).x) + (part(3).y - part(4).y)) / (2.0 * H_DIV)
    return pos + V, 1.0 + div


def _sdf_pairs(scene):
    """(record, attached record) of the box-bounded SDF shapes with gradients enabled."""
    pairs = [(s.record, attached(s.record)) for s in query.sdf_shapes(scene)]
    return [(r, a) for r, a in pairs if a is not None and r.bound[0] == "box"]


def emitter_term(integ, scene, sampler, ray, ray_att):
    """The shadow edges of the first bounce's next-event estimation: N - detach(N) (primal 0),
    N that sample's contribution with its direction d warped, d' = normalize(d + V) (V primal
    0, perpendicular to d), times the Jacobian 1 + div V - detach(div V), all else detached
    (``sample``'s replay differentiates the rest); or None where no SDF parameter has
    gradients enabled. The sample is the one ``integ.sample`` draws first (the sampler's next
    2-D sample), at the surface that the primary rays ``ray`` meet (``ray_att``: attached).
    Call with gradients suspended."""
    with dr.resume_grad():
        pairs = _sdf_pairs(scene)
        if not pairs:
            return None
        si_att = integ.intersect(scene, ray_att, mi.Bool(True))
    si = dr.detach(si_att)
    calls = dispatch.SceneCalls(scene)
    on = si.is_valid()
    if integ.hide_emitters:
        on &= calls.emitter(si) == None   # noqa: E711 (sample() skips those hits)
    bsdf = calls.bsdf(si)
    on &= mi.has_flag(bsdf.flags(), mi.BSDFFlags.Smooth)
    ds, em_weight = scene.sample_emitter_direction(si, sampler.clone().next_2d(), False, on)
    on &= (ds.pdf != 0.0) & ~ds.delta & dr.any(em_weight != 0.0)
    on &= integ.visible(scene, si, ds, on)
    infinite = ~dr.isfinite(ds.dist) | \
        mi.has_flag(ds.emitter.flags(), mi.EmitterFlags.Infinite)
    # The field in the tangent plane of the sphere of directions: coordinates (a, b) of
    # normalize(d + a e1 + b e2); its Jacobian columns e1, e2 (of the ray's direction: the
    # origin does not move with (a, b)).
    e1, e2 = mi.coordinate_system(ds.d)
    n = dr.width(ds.d)
    idx = dr.arange(mi.UInt32, 5 * n) % n
    which = dr.arange(mi.UInt32, 5 * n) // n
    a, b = mi.Float(0.0), mi.Float(0.0)
    for i, (x, y) in enumerate(((H_EM, 0.0), (-H_EM, 0.0), (0.0, H_EM), (0.0, -H_EM))):
        a = dr.select(which == i + 1, x, a)
        b = dr.select(which == i + 1, y, b)
    e1_5, e2_5 = _gather(e1, idx), _gather(e2, idx)
    d5 = dr.normalize(_gather(ds.d, idx) + a * e1_5 + b * e2_5)
    o5 = _gather(si.p, idx)
    dist5 = dr.gather(mi.Float, ds.dist, idx)
    inf5 = dr.gather(mi.Bool, infinite, idx)
    ray5 = mi.Ray3f(o5, d5)
    ray5.maxt = dr.select(inf5, dr.largest(mi.Float), dist5)
    with dr.resume_grad():
        # The shadow ray's own motion at a fixed sample, as ``sample`` attaches it (prb's):
        # from the attached surface point towards a fixed point of a finite emitter, along a
        # fixed direction for an infinite one.
        o_att = _gather(si_att.p, idx)
        pivot = dr.fma(d5, dist5, o5)
        d_att = dr.select(inf5, d5, dr.normalize(dr.select(inf5, d5, pivot) - o_att))
        zero = mi.Vector3f(0.0)
        eps = integ.settings.warp_shadow_epsilon
        V5 = _field(pairs, ray5, (zero, zero), (e1_5, e2_5), integ.settings.warp_points, eps,
                    (o_att, d_att), 1.0 / (K_EM * eps) ** 3)

        def part(i):
            return _gather(V5, dr.arange(mi.UInt32, n) + i * n)

        V = part(0)
        div = ((part(1).x - part(2).x) + (part(3).y - part(4).y)) / (2.0 * H_EM)
        V = V.x * e1 + V.y * e2
        det = 1.0 + div
    with dr.resume_grad(V, det):
        # As the loop's emitter sample at depth 0 (throughput 1), through V and det only.
        d = dr.replace_grad(ds.d, dr.normalize(ds.d + V))
        bsdf_val, bsdf_pdf = bsdf.eval_pdf(mi.BSDFContext(), si, si.to_local(d), on)
        N = mis_weight(ds.pdf, bsdf_pdf) * bsdf_val * em_weight * det
        N = dr.select(on, N, 0.0)
        return N - dr.detach(N)


def _primal_pass(integ, scene, sensor, seed, spp):
    """What both derivative renders share: the primal samples and the reparameterised
    primary rays (attached to the warp, their primal value the sensor's)."""
    if isinstance(sensor, int):
        sensor = scene.sensors()[sensor]
    check(integ.PLUGIN, sensor)
    with dr.suspend_grad():
        sampler, spp = integ.prepare(sensor, seed, spp, integ.aov_names())
        ray, weight, pos = integ.sample_rays(scene, sensor, sampler)
        L, valid, aovs, state_out = integ.sample(
            mode=dr.ADMode.Primal, scene=scene, sampler=sampler.clone(), ray=ray,
            depth=mi.UInt32(0), δL=None, state_in=None, active=mi.Bool(True))
        with dr.resume_grad():
            u, det = reparameterise(scene, sensor, pos, ray.time, integ.settings)
            ray_att = _rays(sensor, u, ray.time)
            ray_att = mi.Ray3f(dr.replace_grad(ray.o, ray_att.o),
                               dr.replace_grad(ray.d, ray_att.d), ray.maxt, ray.time,
                               ray.wavelengths)
        # Where the integrator's first bounce samples emitters (``EMITTER_WARP``): the shadow
        # edges of that sample, a term added to the splatted radiance (primal 0).
        N = None
        if getattr(integ, "EMITTER_WARP", False) and integ.max_depth > 1:
            N = emitter_term(integ, scene, sampler, ray, ray_att)
    return (sensor, sampler, spp, ray, weight, pos, L, valid, aovs, state_out, u, det, ray_att,
            mi.Spectrum(0.0) if N is None else N)


def _ray_leaf(ray_att):
    """A detached copy of the attached primary rays whose origin and direction are AD leaves.
    The differential phase runs on it; its derivatives with respect to the rays are chained
    to the warp by hand (forward: set from ``ray_att``'s; reverse: read back and pushed
    through ``ray_att``), so that no traversal inside the integrator has to reach through
    the warp's graph, which lies outside the integrator's symbolic loop."""
    with dr.resume_grad():
        leaf = mi.Ray3f(dr.detach(ray_att.o), dr.detach(ray_att.d), ray_att.maxt,
                        ray_att.time, ray_att.wavelengths)
        dr.enable_grad(leaf.o, leaf.d)
    return leaf


def _splat(film, spp, pos, value, weight, alpha, aovs, wavelengths):
    from mitsuba.ad.integrators.common import ADIntegrator
    block = film.create_block()
    block.set_coalesce(block.coalesce() and spp >= 4)
    ADIntegrator._splat_to_block(block, film, pos, value=value, weight=weight, alpha=alpha,
                                 aovs=aovs, wavelengths=wavelengths)
    film.put_block(block)
    return film.develop()


def render_forward(integ, scene, params, sensor, seed, spp):
    """``RBIntegrator.render_forward`` with the primary rays reparameterised.

    One traversal gives the splat's derivative (through its position u, the Jacobian weight
    and the emitter term) and the rays' (through u). It keeps every gradient (ClearNone):
    a traversal that clears its inputs would leave the differential phase below without
    the parameters' gradients (measured: the interior term vanished). The graphs it leaves
    behind are this function's own and die with it."""
    (sensor, sampler, spp, ray, weight, pos, L, valid, aovs, state_out, u, det,
     ray_att, N) = _primal_pass(integ, scene, sensor, seed, spp)
    film = sensor.film()
    with dr.suspend_grad():
        alpha = dr.select(valid, mi.Float(1), mi.Float(0))
        with dr.resume_grad():
            image = _splat(film, spp, u, (L + N) * weight * det, det, alpha,
                           [a * weight * det for a in aovs], ray.wavelengths)
            dr.forward_to(image, ray_att.o, ray_att.d, flags=dr.ADFlag.ClearNone)
            grad_splat = dr.grad(image)
            go, gd = dr.grad(ray_att.o), dr.grad(ray_att.d)
            dr.eval(grad_splat, go, gd)
        film.clear()
        leaf = _ray_leaf(ray_att)
        with dr.resume_grad():
            dr.set_grad(leaf.o, go)
            dr.set_grad(leaf.d, gd)
        δL, valid_2, δaovs, _ = integ.sample(
            mode=dr.ADMode.Forward, scene=scene, sampler=sampler, ray=leaf,
            depth=mi.UInt32(0), δL=None, δaovs=None, state_in=dr.detach(state_out),
            active=mi.Bool(True))
        grad = _splat(film, spp, pos, δL * weight, 1.0,
                      dr.select(valid_2, mi.Float(1), mi.Float(0)),
                      [a * weight for a in δaovs], ray.wavelengths) + grad_splat
    return grad


def render_backward(integ, scene, params, grad_in, sensor, seed, spp):
    """``RBIntegrator.render_backward`` with the primary rays reparameterised: the splat's
    traversal (its position, weight and emitter term; it yields δL and keeps the warp's
    edges), the differential phase on leaf rays, then the rays' adjoint through the warp."""
    (sensor, sampler, spp, ray, weight, pos, L, valid, aovs, state_out, u, det,
     ray_att, N) = _primal_pass(integ, scene, sensor, seed, spp)
    film = sensor.film()
    with dr.suspend_grad():
        with dr.resume_grad():
            L_leaf = dr.detach(L)
            aov_leaves = [dr.detach(a) for a in aovs]
            dr.enable_grad(L_leaf, aov_leaves)
            image = _splat(film, spp, u, (L_leaf + N) * weight * det, det,
                           dr.select(valid, mi.Float(1), mi.Float(0)),
                           [a * weight * det for a in aov_leaves], ray.wavelengths)
            dr.set_grad(image, grad_in)
            dr.enqueue(dr.ADMode.Backward, image)
            dr.traverse(dr.ADMode.Backward, flags=dr.ADFlag.ClearVertices)
            δL = dr.grad(L_leaf)
            δaovs = dr.grad(aov_leaves)
        film.clear()
        leaf = _ray_leaf(ray_att)
        integ.sample(mode=dr.ADMode.Backward, scene=scene, sampler=sampler, ray=leaf,
                     depth=mi.UInt32(0), δL=δL, δaovs=δaovs, state_in=dr.detach(state_out),
                     active=mi.Bool(True))
        with dr.resume_grad():
            motion = dr.dot(dr.grad(leaf.o), ray_att.o) + dr.dot(dr.grad(leaf.d), ray_att.d)
            if dr.grad_enabled(motion):
                dr.backward_from(motion)


class WarpedRBIntegrator(RBIntegrator):
    """Base of the integrators with a ``warp`` property: their derivative renders are this
    module's where ``warp`` is on, ``RBIntegrator``'s otherwise (a subclass, not a mixin:
    nanobind types take one base). Properties its render ignores are refused at load."""

    def __init__(self, props):
        refuse_ignored_by_ad_render(props, self.PLUGIN)
        super().__init__(props)

    def render_forward(self, scene, params, sensor=0, seed=0, spp=0):
        if not self.warp:
            return super().render_forward(scene, params, sensor, seed, spp)
        return render_forward(self, scene, params, sensor, seed, spp)

    def render_backward(self, scene, params, grad_in, sensor=0, seed=0, spp=0):
        if not self.warp:
            return super().render_backward(scene, params, grad_in, sensor, seed, spp)
        return render_backward(self, scene, params, grad_in, sensor, seed, spp)
