"""Silhouette derivatives of primary rays: a warp field built from the SDFs, after Vicini,
Speierer and Jakob 2022 ("Differentiable signed distance function rendering"), used by
``sdf_path`` and ``sdf_phong`` with ``warp`` true.

The pixel integral I_p = int h(x_p - u) L(u, theta) du over film positions u (h the smooth
reconstruction filter) is reparameterised by u = u' + V(u') - detach(V(u')), V a film-space
displacement field whose derivative is the motion of the silhouettes with the parameters and
which is continuous in u. Its primal value is 0: the rays, the image and the primal phase are
those of the plain render. The derivative of each sample then has three parts:

- the radiance along the attached ray through u (interior terms and the radiance's change as
  the ray follows the warp: the ray is attached at depth 0 in ``sdf_path.sample``);
- the Jacobian 1 + div V - detach(div V) (a weight on the sample);
- the filter weight h(x_p - u) at the attached splat position.

The field. At points x_k along the detached primary ray (``POINTS`` stratified points through
each shape's bounding box, grown by ``GROW``), the level set of shape i moves with velocity
v_k = -(d f / d theta) grad f / |grad f|^2 (f evaluated with the attached record at the detached
point, grad f detached). Each point is weighted by w_k = s(x_k) / (EPS + |f| + DELTA
(grad f . d)^2 / |grad f|^2)^3, large where the ray grazes the surface (s a taper that vanishes
on the grown box, so that V stays continuous where a ray leaves it), and its motion is mapped
to the film through the camera Jacobian (finite differences of the sensor's rays: perspective
and orthographic alike). V = sum w_k du_k / (W0 + sum w_k). At a silhouette the weights
concentrate at the grazing point, where v is the silhouette's motion (a bias of order EPS / R
relative, R the curvature radius). div V is taken by central differences of V in film space.

Limits: the level-set motion is the silhouette's motion only where the surface is smooth: at
sharp edges (sdf_box) the warp is biased (measured: -15% on a box's half extent); box-bounded
shapes only (planes take no part); points are not cut at the first hit, so
a silhouette hidden behind another shape still warps the pixels in front of it (biased where a
hidden silhouette lies close to a visible one); pinhole sensors (no aperture); a reconstruction
filter other than ``box``. Forward and reverse mode. Cost (sdf_sphere, 2 cores, warm): 48x48
at 16 spp, a forward gradient render 13 ms -> 27 ms, a reverse one 14 ms -> 20 ms; 128x128 at
16 spp, forward 13 -> 30 ms (peak memory 130 -> 240 MB), reverse 16 -> 25 ms (160 -> 740 MB).
The points of all rays are one wide array, summed per ray by a scatter-add: the kernel holds
one distance and gradient evaluation per shape, not ``POINTS``.
"""

import drjit as dr
import mitsuba as mi

from mitsdf import bounds, query
from mitsdf.shape_record import attached
from mitsdf.shape_trace import local_gradient

POINTS = 96        # quadrature points along a primary ray, per shape
GROW = 1.5         # the box the points lie in: the bound's half extents times GROW
EPS = 1e-2         # weight regulariser (world units)
DELTA = 1.0        # weight of the grazing term (grad f . d)^2 / |grad f|^2
W0 = 1.0           # background weight: V tends to 0 far from every surface
H_JAC = 1e-2       # film-space step (pixels) of the camera Jacobian
H_DIV = 5e-2       # film-space step (pixels) of the divergence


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


def _field(pairs, ray, jo, jd):
    """V at the rays ``ray`` (detached), with camera Jacobian columns jo, jd (dray/du): the
    ``POINTS`` points of each ray in one wide array (ray-major), summed per ray."""
    m = dr.width(ray.o)
    j = dr.arange(mi.UInt32, m * POINTS)
    r = j // POINTS
    frac = (mi.Float(j % POINTS) + 0.5) / POINTS
    o, dw = _gather(ray.o, r), _gather(ray.d, r)
    d = dr.normalize(dw)
    jo = tuple(_gather(c, r) for c in jo)
    jd = tuple(_gather(c, r) for c in jd)
    num = mi.Vector2f(0.0)
    den = mi.Float(W0)
    for record, arecord in pairs:
        v = record.values
        o_l = v["to_local"] @ o - v["center"]
        d_l = v["to_local"] @ dw
        lo, hi = record.bound[1], record.bound[2]
        mid, half = 0.5 * (lo + hi), 0.5 * GROW * (hi - lo)
        t0, t1 = bounds.clip_box(o_l, d_l, mid - half, mid + half)
        t0 = dr.maximum(t0, 0.0)
        valid = t1 > t0
        # Rays missing the box (t0, t1 maybe infinite): harmless finite points of weight 0.
        t0, t1 = dr.select(valid, t0, 0.0), dr.select(valid, t1, 0.0)
        t = t0 + frac * (t1 - t0)
        q = dr.fma(d_l, t, o_l)
        # The distance once per point: attached (for the level set's motion below); its
        # primal is the detached record's value at the same point.
        av = arecord.values
        x = dr.fma(dw, t, o)
        fa = arecord.local_distance(av["to_local"] @ x - av["center"])
        f = dr.detach(fa)
        g = local_gradient(record, q)
        gw = mi.Vector3f(v["to_world"] @ mi.Normal3f(g))     # world gradient
        g2 = dr.maximum(dr.squared_norm(gw), 1e-12)
        rq = (q - mid) / half
        taper = dr.square(dr.maximum(1.0 - dr.square(rq.x), 0.0)) * \
            dr.square(dr.maximum(1.0 - dr.square(rq.y), 0.0)) * \
            dr.square(dr.maximum(1.0 - dr.square(rq.z), 0.0))
        w = taper / dr.power(EPS + dr.abs(f) + DELTA * dr.square(dr.dot(gw, d)) / g2, 3)
        w = dr.select(valid, w, 0.0)
        # The level set's motion at the detached world point x: only its derivative.
        vel = -(fa - dr.detach(fa)) * gw / g2
        # Film displacement du with (jo + t jd) du = vel, perpendicular to the ray.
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


def reparameterise(scene, sensor, pos, time):
    """Attached film positions u = pos + V - detach(V) and the Jacobian weight
    1 + div V - detach(div V) (primal values pos and 1), or (pos, 1) where no SDF parameter
    has gradients enabled. Call with gradients resumed."""
    pairs = [(s.record, attached(s.record)) for s in query.sdf_shapes(scene)]
    pairs = [(r, a) for r, a in pairs if a is not None and r.bound[0] == "box"]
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
    V5 = _field(pairs, ray5, jo5, jd5)

    def part(i):
        return _gather(V5, dr.arange(mi.UInt32, n) + i * n)

    V = part(0)
    div = ((part(1).x - part(2).x) + (part(3).y - part(4).y)) / (2.0 * H_DIV)
    return pos + V, 1.0 + div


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
            u, det = reparameterise(scene, sensor, pos, ray.time)
            ray_att = _rays(sensor, u, ray.time)
            ray_att = mi.Ray3f(dr.replace_grad(ray.o, ray_att.o),
                               dr.replace_grad(ray.d, ray_att.d), ray.maxt, ray.time,
                               ray.wavelengths)
    return sensor, sampler, spp, ray, weight, pos, L, valid, aovs, state_out, u, det, ray_att


def render_forward(integ, scene, params, sensor, seed, spp):
    """``RBIntegrator.render_forward`` with the primary rays reparameterised."""
    from mitsuba.ad.integrators.common import ADIntegrator
    (sensor, sampler, spp, ray, weight, pos, L, valid, aovs, state_out, u, det,
     ray_att) = _primal_pass(integ, scene, sensor, seed, spp)
    film = sensor.film()
    with dr.suspend_grad():
        δL, valid_2, δaovs, _ = integ.sample(
            mode=dr.ADMode.Forward, scene=scene, sampler=sampler, ray=ray_att,
            depth=mi.UInt32(0), δL=None, δaovs=None, state_in=state_out,
            active=mi.Bool(True))
        alpha = dr.select(valid_2, mi.Float(1), mi.Float(0))
        block = film.create_block()
        block.set_coalesce(block.coalesce() and spp >= 4)
        ADIntegrator._splat_to_block(block, film, pos, value=δL * weight, weight=1.0,
                                     alpha=alpha, aovs=[a * weight for a in δaovs],
                                     wavelengths=ray.wavelengths)
        film.put_block(block)
        grad = film.develop()
        # The sample weight's and the splat position's derivatives.
        film.clear()
        with dr.resume_grad():
            block = film.create_block()
            block.set_coalesce(block.coalesce() and spp >= 4)
            ADIntegrator._splat_to_block(block, film, u, value=L * weight * det, weight=det,
                                         alpha=alpha, aovs=[a * weight * det for a in aovs],
                                         wavelengths=ray.wavelengths)
            film.put_block(block)
            image = film.develop()
            dr.forward_to(image)
            grad = grad + dr.grad(image)
    return grad


def render_backward(integ, scene, params, grad_in, sensor, seed, spp):
    """``RBIntegrator.render_backward`` with the primary rays reparameterised."""
    from mitsuba.ad.integrators.common import ADIntegrator
    (sensor, sampler, spp, ray, weight, pos, L, valid, aovs, state_out, u, det,
     ray_att) = _primal_pass(integ, scene, sensor, seed, spp)
    film = sensor.film()
    with dr.suspend_grad():
        with dr.resume_grad():
            # The splat: the image gradient reaches L (its adjoint, δL) and, through the
            # splat position and the Jacobian weight, the parameters. The edges stay: the
            # attached primary ray shares them.
            dr.enable_grad(L, aovs)
            block = film.create_block()
            block.set_coalesce(block.coalesce() and spp >= 4)
            ADIntegrator._splat_to_block(
                block, film, u, value=L * weight * det, weight=det,
                alpha=dr.select(valid, mi.Float(1), mi.Float(0)),
                aovs=[a * weight * det for a in aovs], wavelengths=ray.wavelengths)
            film.put_block(block)
            image = film.develop()
            dr.set_grad(image, grad_in)
            dr.enqueue(dr.ADMode.Backward, image)
            dr.traverse(dr.ADMode.Backward, flags=dr.ADFlag.ClearVertices)
            δL = dr.grad(L)
            δaovs = dr.grad(aovs)
        L = dr.detach(L)
        integ.sample(mode=dr.ADMode.Backward, scene=scene, sampler=sampler, ray=ray_att,
                     depth=mi.UInt32(0), δL=δL, δaovs=δaovs, state_in=state_out,
                     active=mi.Bool(True))
