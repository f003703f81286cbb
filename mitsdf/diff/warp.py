"""Silhouette derivatives of primary rays (and, ``first_bounce_terms``, the edges cast on what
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
setting ``warp_points``, through each shape's bounding box, grown by ``GROW``, each moved by
``warp_refine`` Newton steps to its cell's closest approach to the surface: ``_refined``), the
level set
of shape i moves with velocity v_k = -(d f / d theta) grad f / |grad f|^2 (f evaluated with
the attached record at the detached point, grad f detached). Each point is weighted by
w_k = s(x_k) / (E + |f| + DELTA
(grad f . d)^2 / |grad f|^2)^3, large where the ray grazes the surface (s 1 in the bound and
falling to 0 on the grown box, ``_taper``, so that V stays continuous where a ray leaves it),
and its motion is mapped
to the film through the camera Jacobian (finite differences of the sensor's rays: perspective
and orthographic alike). V = sum w_k du_k / (W0 + sum w_k). At a silhouette the weights
concentrate at the grazing point, where v is the silhouette's motion (a bias of order E / R
relative, R the curvature radius; E the tracer setting ``warp_epsilon``), averaged over the
peak's width: larger where v itself varies within it. Measured (2026-12-25): a corner child's
radius of a 64-sphere smooth union (``tests/test_combined_gradients._metaballs``, child 63,
where the child starts to bulge out of the blend, the image derivative growing tenfold within
+-0.02 of the radius) -11.0 +- 0.6 at E 1e-2 against finite differences of -5 to -7 as h -> 0;
-5.7 +- 2.3 at E 3e-3 (noisier). The field used is
this construction at u, and div V the forward differences of it and of the same at
u + h ex and u + h ey (h = ``H_DIV`` pixels: ``_value_and_divergence``); or, with the tracer
setting
``warp_grid`` g > 0, its bilinear interpolant from the nodes of a film grid of spacing g
pixels (one evaluation per node for any sample count; biased by O(g): ``_grid_warp``).

Shadow edges (``first_bounce_terms``, integrators with ``EMITTER_WARP``). The emitter sample of the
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
radius 0.15, 16 spp, the defaults, 2026-12-25): radius -2258 (FD -2264), centre -1336 (-1358),
a distorted sphere's distort_beta 1163 (1159); with the four-evaluation stencil this replaced
(central differences at 3e-4), -2265, -1339 and 1165.

The first bounce's BSDF sample gets the same treatment (its direction fixed in the world,
the origin the attached surface point; ``sdf_path``'s replay holds that direction fixed in the
world too, not in the moving shading frame, or the edges' motion as the frame turns is in
neither term: 5.7% short on a smaller, off-centre rippled sphere): N = bsdf(d') / pdf(d) * L_i * (1 + div V -
detach(div V)), L_i the radiance that arrived through d (detached). It carries the edges the
bounce ray sees (a rippled surface occluding itself, other shapes' outlines) for every depth
behind it. Measured on a distorted sphere (alpha 6, beta 0.1) under a constant environment,
sdf_path depth 2, 32x32: d/d distort_beta went from -4.4% to -0.5% of finite differences
with it (``mitsdf_studies.distorted_derivatives``). Not handled: later bounces' edges, delta
emitters (point, spot, directional: their shadow edges need a warp in the shading point, not
in the sample), a textured emitter's radiance along d' (evaluated at d). Cost: two more
fields of three rays per sample, and one attached intersection.

Several shapes (``_sdf_pairs``, ``_hidden``). The field sums the points of every SDF shape
with gradients enabled and, for their weights only, of every static SDF shape whose box
overlaps one of theirs: a static outline holds the field to 0 where it is. A point inside
another shape's solid has no weight (an outline there cannot be seen), falling smoothly
to 0 over a depth E. The direction fields' points start ``NEAR`` times a shape's box from
the shading point (an edge through the shading point, at a crease, moves without bound in
the sphere of directions). Measured on ``mitsdf_studies.overlap_derivatives`` (a sphere sunk
into a box, a torus beside a box, boxes overlapping): within 6% of finite differences
where the first two had been off by factors of 10 to 90 with single samples of 1e5.

Limits: the level-set motion is the silhouette's motion only where the surface is smooth: at
sharp edges (sdf_box) the warp is biased (measured: -15% on a box's half extent), and a
crease where two shapes meet is not differentiated (its motion is no level set's: biased
where the crease is an edge of the image, e.g. between two BSDFs); box-bounded
shapes only (planes take no part; native shapes neither: their outlines are not held
still); points are not cut at the first hit, so a silhouette hidden behind another shape
(not inside it) still warps the pixels in front of it (biased where a
hidden silhouette lies close to a visible one); pinhole sensors (no aperture); a reconstruction
filter other than ``box``. Forward and reverse mode. Cost and error against the settings:
``docs/bench``, "Warp".
The points of all rays are one wide array, summed per ray by a scatter-add: the kernel holds
one distance and gradient evaluation per shape, not P. Its detached part (the points, their
weights, the film displacement per unit derivative, the weight sums) is evaluated once and
stored for the rays through each shape's grown box; the attached part is one distance per
point, so that the gradient pass does not trace the points again.
"""

import drjit as dr
import mitsuba as mi
from mitsuba.ad.integrators.common import RBIntegrator, mis_weight

from mitsdf.diff import film_derivative
from mitsdf.platform.props import refuse_ignored_by_ad_render
from mitsdf.shapes import bounds
from mitsdf.shapes.shape_record import as_leaves, attached, attached_once, attached_values
from mitsdf.trace import broad_phase, dispatch, query
from mitsdf.trace.shape_trace import local_gradient

# The quadrature points per ray and shape and the regularisers EPS and EPS_EM are tracer
# settings (``warp_points``, ``warp_epsilon``, ``warp_shadow_epsilon``; defaults 16, 1e-2,
# 3e-3); the constants below are the rest of the fields' design.
GROW = 1.1         # the box the points lie in: the bound's half extents times GROW
DELTA = 1.0        # weight of the grazing term (grad f . d)^2 / |grad f|^2
W0 = 1.0           # background weight: V tends to 0 far from every surface
H_JAC = 1e-2       # film-space step (pixels) of the camera Jacobian
H_DIV = 4e-2       # film-space step (pixels) of the field's divergence
GRID_MAX = 1 << 26  # the most nodes of a warp_grid (a field evaluation each)
REFINE_FD = 0.1    # step (of a cell) of the finite differences in the points' Newton steps
# The emitter sample's field (``first_bounce_terms``) must vanish at the edge of the emitter as seen
# from the shading point (a discontinuity that does not move): its background weight is that
# of a point K_EM * EPS_EM from the surface, so that V is a shadow edge's motion within a few
# EPS_EM of its grazing point (a bias of 1 / K_EM^3 at most) and tends to 0 beyond.
K_EM = 4.0
STORE_MAX = 1 << 27  # the most values (4 per point: ray, t, w k) the field stores (512 MiB)
# The direction fields' points start NEAR times a shape's grown half diagonal from the ray's
# origin (``_direction_warp``). Why: where another surface passes through the shading point
# (the crease of two shapes that interpenetrate), its edge is seen from the origin at a
# distance t -> 0, moving by v / t in the sphere of directions; the points' Newton steps
# found that edge at t ~ 0 and single samples of the derivative reached 1e5 (issue 26:
# d/d radius of a sphere sunk into a box, -5.5 and -0.25 on two seeds against -0.063). The
# price: edges nearer than that to a shading point are not differentiated (a bias on the
# few points that close to a crease).
NEAR = 0.1
H_EM = 6e-4        # step (radians, in the sphere of directions) of its field's divergence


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


def _refined(record, o, d, t, cell, steps):
    """The points t moved by ``steps`` Newton steps on f'(t) = 0 towards the closest approach
    to the surface within their own cells [t - cell/2, t + cell/2] (f the distance along the
    local ray o + t d; only towards minima, where the step's curvature is positive).

    Why: the weights peak at a silhouette's grazing point within a width of order
    sqrt(eps) / curvature, far narrower than a cell of a distorted shape's box (measured:
    0.03 against 0.07 for alpha 6). Stratified points there sample the peak's flanks, where the
    level sets' velocities are those of other parts of the surface: d/d distort_beta was 7.7%
    below finite differences with 48 points (flat-shaded, 32^2), and more points converged
    slowly (1.8% at 192). Moved to the closest approach, 16 points gave 0.1%. The clip keeps
    each point in its cell, so V stays continuous as a grazing point crosses cells. f' and
    f'' are central differences of three distances along the ray (step REFINE_FD of a cell):
    a third of the cost of the two gradients a step on grad f . d took, with the same points
    to about REFINE_FD^2 of a cell."""
    lo, hi = t - 0.5 * cell, t + 0.5 * cell
    h = REFINE_FD * dr.maximum(cell, 1e-6)
    for _ in range(steps):
        fm, f0, fp = (record.local_distance(dr.fma(d, t + s, o)) for s in (-h, 0.0, h))
        dphi = (fp - 2.0 * f0 + fm) / dr.square(h)
        step = dr.select(dphi > 0, -0.5 * h * (fp - fm) / dr.maximum(dr.square(h) * dphi, 1e-30),
                         0.0)
        t = dr.clip(t + step, lo, hi)
    return t


def _local_box(record, o, dw):
    """The rays o + t dw in the record's local frame, and the centre and half extents of its
    grown box."""
    v = record.values
    lo, hi = record.bound[1], record.bound[2]
    return (v["to_local"] @ o - v["center"], v["to_local"] @ dw, 0.5 * (lo + hi),
            0.5 * GROW * (hi - lo))


def _box_span(record, o, dw, maxt, near=0.0):
    """[t0, t1] of the rays o + t dw (near s <= t <= maxt, s the world length of the grown
    box's half diagonal over |dw|) inside the record's grown box (empty: t1 <= t0)."""
    o_l, d_l, mid, half = _local_box(record, o, dw)
    t0, t1 = bounds.clip_box(o_l, d_l, mid - half, mid + half)
    tmin = 0.0
    if near > 0.0:
        tmin = near * dr.norm(record.values["to_world"] @ mi.Vector3f(half)) / dr.norm(dw)
    return dr.maximum(t0, tmin), dr.minimum(t1, maxt)


def _taper(rq):
    """The points' weight factor at rq (the grown box's local coordinates, |rq| <= 1 inside):
    1 in the bound (|rq| <= 1 / GROW on every axis), falling to 0 at the grown box with a
    continuous derivative, so that V is continuous where a ray leaves the box. Why not a
    taper over the whole box: it lowered the weights at silhouettes against the background
    weight (a sphere's outline on its bound by (1 - 1/GROW^2)^2)."""
    c = 1.0 / GROW
    a = dr.clip((dr.abs(rq) - c) / (1.0 - c), 0.0, 1.0)
    s = dr.square(1.0 - dr.square(a))
    return s.x * s.y * s.z


def _field(pairs, ray, jo, jd, points, eps, moving=None, w0=W0, refine=0, near=0.0):
    """V at the rays ``ray`` (detached; points o + t d, 0 <= t <= maxt, d not necessarily
    normalised), with Jacobian columns jo, jd (d origin / du, d d / du), summed over the
    ``points`` points of each ray and shape. ``moving``: (o, d) attached (primal those of
    ``ray``) where the ray itself moves with the parameters at fixed u (a shadow ray from an
    attached point to an attached emitter sample): the velocity is then the level set's
    relative to the ray's point. ``eps``, ``w0``: the weights' regulariser and background
    weight. V's primal value is 0.

    Two phases. The detached one (the points, their weights w and the film displacement k
    per unit of the level set's derivative, and the sum of the weights per ray) is evaluated
    once and stored, for the points of the rays through each shape's grown box only (a
    compressed list); the attached one evaluates one distance per point, whose derivative
    times w k is summed per ray. Why: the derivative traversals (forward and reverse) and
    the primal each read the field; kept symbolic, each re-ran the points' Newton steps and
    gradients (measured: two kernels of 85 ms each at 16 points, 48^2, 16 spp)."""
    m = dr.width(ray.o)
    maxt = ray.maxt if dr.width(ray.maxt) > 1 else mi.Float(ray.maxt) + dr.zeros(mi.Float, m)
    # Everything the points gather from, stored in one kernel (a gather from an unevaluated
    # array evaluates that array alone).
    dr.eval(ray.o, ray.d, maxt, jo, jd, moving)
    with dr.suspend_grad():
        spans = [_box_span(part.record, ray.o, ray.d, maxt, near) for part in pairs]
        dr.eval(spans)
        den = dr.full(mi.Float, w0, m)
        stored = []
        for part, (t0r, t1r) in zip(pairs, spans):
            record, arecord = part.record, part.arecord
            # Only the rays through the box; all of them while a frozen function records
            # (a compressed width would be fixed into its replays).
            ids = dr.arange(mi.UInt32, m) if dr.flag(dr.JitFlag.FreezingScope) else \
                dr.compress(t1r > t0r)
            if dr.width(ids) == 0:
                continue
            j = dr.arange(mi.UInt32, dr.width(ids) * points)
            r = dr.gather(mi.UInt32, ids, j // points)
            frac = (mi.Float(j % points) + 0.5) / points
            o, dw = _gather(ray.o, r), _gather(ray.d, r)
            d = dr.normalize(dw)
            t0, t1 = dr.gather(mi.Float, t0r, r), dr.gather(mi.Float, t1r, r)
            # Rays missing the box (frozen: t0, t1 maybe infinite): finite points, weight 0.
            valid = t1 > t0
            t0, t1 = dr.select(valid, t0, 0.0), dr.select(valid, t1, 0.0)
            o_l, d_l, mid, half = _local_box(record, o, dw)
            t = _refined(record, o_l, d_l, t0 + frac * (t1 - t0), (t1 - t0) / points, refine)
            q = dr.fma(d_l, t, o_l)
            f = record.local_distance(q)
            g = local_gradient(record, q)
            gw = mi.Vector3f(record.values["to_world"] @ mi.Normal3f(g))   # world gradient
            g2 = dr.maximum(dr.squared_norm(gw), 1e-12)
            rq = (q - mid) / half
            taper = _taper(rq)
            w = taper / dr.power(eps + dr.abs(f) + DELTA * dr.square(dr.dot(gw, d)) / g2, 3)
            if part.others:
                w *= _hidden(part, dr.fma(dw, t, o), eps)
            w = dr.select(valid, w, 0.0)
            dr.scatter_add(den, w, r)
            if arecord is None:   # a static part: its weights only
                continue
            # The film (or sample space) displacement du with (jo + t jd) du = vel,
            # perpendicular to the ray, for the level set's motion vel = -df gw / g2 per
            # unit df (df the derivative of the distance at the point).
            a1 = _perp(_gather(jo[0], r) + t * _gather(jd[0], r), d)
            a2 = _perp(_gather(jo[1], r) + t * _gather(jd[1], r), d)
            b = _perp(-gw / g2, d)
            m11, m12, m22 = dr.dot(a1, a1), dr.dot(a1, a2), dr.dot(a2, a2)
            r1, r2 = dr.dot(a1, b), dr.dot(a2, b)
            inv = dr.rcp(dr.maximum(m11 * m22 - m12 * m12, 1e-30))
            wk = w * inv * mi.Vector2f(m22 * r1 - m12 * r2, m11 * r2 - m12 * r1)
            stored.append((arecord, r, t, wk))
        # Stored within a budget; beyond it, the attached phase's kernels evaluate the points
        # again (slower, in no more memory than the rays).
        if sum(dr.width(t) for _, _, t, _ in stored) * 4 <= STORE_MAX:
            dr.eval(den, stored)
        else:
            dr.eval(den)
    num = dr.zeros(mi.Vector2f, m)
    for arecord, r, t, wk in stored:
        o, dw = (ray.o, ray.d) if moving is None else moving
        x = dr.fma(_gather(dw, r), t, _gather(o, r))
        av = arecord.values
        fa = arecord.local_distance(av["to_local"] @ x - av["center"])
        # Only fa's derivative: a primal of literal zeros, so that no primal scatter runs.
        dr.scatter_add(num, wk * dr.replace_grad(dr.zeros(mi.Float, dr.width(t)), fa), r)
    # Its primal is 0 whatever den is: so the primal image does not wait for the field.
    return dr.replace_grad(dr.zeros(mi.Vector2f, m), num / den)


def _sum_per_ray(value, r, m):
    """Sum of the points of each ray: a scatter-add."""
    out = dr.zeros(mi.Float, m)
    dr.scatter_add(out, value, r)
    return out


def _camera_jacobian(sensor, pos, time):
    """The sensor's detached rays through film positions ``pos`` and their Jacobian columns
    (d origin / du, d direction / du: finite differences of step ``H_JAC`` pixels)."""
    with dr.suspend_grad():
        r0 = _rays(sensor, pos, time)
        rx = _rays(sensor, pos + mi.Vector2f(H_JAC, 0.0), time)
        ry = _rays(sensor, pos + mi.Vector2f(0.0, H_JAC), time)
        jo = ((rx.o - r0.o) / H_JAC, (ry.o - r0.o) / H_JAC)
        jd = ((rx.d - r0.d) / H_JAC, (ry.d - r0.d) / H_JAC)
        return mi.Ray3f(dr.detach(r0.o), dr.detach(r0.d)), jo, jd


def reparameterise(scene, sensor, pos, time, settings):
    """Attached film positions u = pos + V - detach(V) and the Jacobian weight
    1 + div V - detach(div V) (primal values pos and 1), or (pos, 1) where no SDF parameter
    has gradients enabled. Call with gradients resumed."""
    pairs = _sdf_pairs(scene)
    if not pairs:
        return pos, mi.Float(1.0)
    pos = dr.detach(pos)
    if settings.warp_grid > 0:
        return _grid_warp(pairs, sensor, pos, settings)
    _, jo, jd = _camera_jacobian(sensor, pos, time)
    dr.eval(jo, jd)   # gathered below: stored in one kernel
    # The three evaluations u, u + h ex, u + h ey in one wide array (the Jacobian of u for
    # all: it varies slowly).
    n = dr.width(pos)
    idx, offset = _stencil(n, H_DIV)
    with dr.suspend_grad():
        u3 = _gather(pos, idx) + offset
        ray3 = _rays(sensor, u3, dr.gather(mi.Float, mi.Float(time), idx)
                     if dr.width(time) > 1 else time)
    jo3 = tuple(_gather(j, idx) for j in jo)
    jd3 = tuple(_gather(j, idx) for j in jd)
    ray3 = mi.Ray3f(dr.detach(ray3.o), dr.detach(ray3.d))
    V3 = _field(pairs, ray3, jo3, jd3, settings.warp_points, settings.warp_epsilon,
                refine=settings.warp_refine)
    V, div = _value_and_divergence(V3, n, H_DIV)
    return pos + V, 1.0 + div


def _grid_warp(pairs, sensor, pos, settings):
    """u and the Jacobian weight from the field at the nodes of a grid of spacing g pixels
    over the film's sample positions (crop and border), interpolated bilinearly; the
    divergence is the interpolant's, so that the Jacobian is exactly that of the field used.

    Why: the field costs its points per evaluation, and the stencil evaluates it three times
    per sample; the grid evaluates it once per node, (crop / g)^2 nodes for any sample count
    (at 48^2, 16 spp and g 0.25: a third of the stencil's evaluations). The price is a
    bias: the interpolant differs from the field at a silhouette, where the field has a kink
    (its weights' |f|), by O(g). Measured on the distorted sphere of
    ``mitsdf_studies.distorted_derivatives`` (32^2): -4.2%, -2.1%, -0.9%, -0.3% from the
    stencil's derivative at g 0.5, 0.25, 0.125, 0.0625. The sensor's rays do not depend on
    the time in Mitsuba 3.9.1 (no animated transforms): the nodes' rays are those of the
    shutter's middle."""
    g = settings.warp_grid
    film = sensor.film()
    border = film.rfilter().border_size() if film.sample_border() else 0
    lo = mi.ScalarVector2f(film.crop_offset()) - border
    size = mi.ScalarVector2f(film.crop_size()) + 2 * border
    nx, ny = int(dr.ceil(size.x / g)) + 1, int(dr.ceil(size.y / g)) + 1
    if nx * ny > GRID_MAX:
        raise ValueError(f"mitsdf warp: warp_grid {g} gives {nx} x {ny} grid nodes on this "
                         f"film, more than {GRID_MAX}: use a larger spacing (or 0, the "
                         "per-sample field)")
    k = dr.arange(mi.UInt32, nx * ny)
    nodes = lo + g * mi.Vector2f(mi.Float(k % nx), mi.Float(k // nx))
    time = mi.Float(sensor.shutter_open() + 0.5 * sensor.shutter_open_time())
    ray, jo, jd = _camera_jacobian(sensor, nodes, time)
    Vn = _field(pairs, ray, jo, jd, settings.warp_points, settings.warp_epsilon,
                refine=settings.warp_refine)
    with dr.suspend_grad():
        f = (pos - lo) / g
        ix = mi.UInt32(dr.clip(dr.floor(f.x), 0, nx - 2))
        iy = mi.UInt32(dr.clip(dr.floor(f.y), 0, ny - 2))
        ax, ay = f.x - mi.Float(ix), f.y - mi.Float(iy)
        i00 = iy * nx + ix
    V00, V10 = _gather(Vn, i00), _gather(Vn, i00 + 1)
    V01, V11 = _gather(Vn, i00 + nx), _gather(Vn, i00 + nx + 1)
    V = dr.lerp(dr.lerp(V00, V10, ax), dr.lerp(V01, V11, ax), ay)
    div = (dr.lerp(V10.x - V00.x, V11.x - V01.x, ay) +
           dr.lerp(V01.y - V00.y, V11.y - V10.y, ax)) / g
    return pos + V, 1.0 + div


def _stencil(n, h):
    """The evaluations of n samples at u, u + h ex and u + h ey in one wide array
    (offset-major: i n + s for offset i of sample s): each one's sample and offset."""
    k = dr.arange(mi.UInt32, 3 * n)
    which = k // n
    return k % n, mi.Vector2f(dr.select(which == 1, h, 0.0), dr.select(which == 2, h, 0.0))


def _value_and_divergence(V3, n, h):
    """The field at the sample, the first of the three evaluations of ``_stencil``, and its
    divergence by forward differences.

    Why three, not the four of central differences (u +- h ex, u +- h ey, whose mean was the
    field used): the field is most of the warp's cost. The one-sided difference is the
    divergence half a step from the sample, an O(h) mismatch with the field used; what sets
    h is the variance, not that. Near a silhouette the field varies within a fraction of a
    pixel (a trilinear grid's gradient, and so its weights, jump at every cell face), and a
    difference across such a feature is its jump over the step: the derivative's standard
    deviation grows as the step shrinks. Measured (2026-12-25, 32 seeds each, forward mode):
    d/d(a global offset) of an sdf_grid's silhouette (tests/test_sdf_grid.py test04's scene,
    finite differences 6397) 6295 +- 85 (sd 482) with central differences at h 0.02 px, 6255
    +- 121 (sd 686) with forward at 0.02, 6369 +- 94 (sd 533) with forward at 0.04; a smooth
    union's smoothness (two spheres 0.1 apart at 0.26) -31.8 +- 6.4 (sd 36), -25.6 +- 9.4
    (sd 53), -26.9 +- 6.8 (sd 38). Forward differences at twice the step spread as central
    ones do, with the same means, at three quarters of the evaluations
    (``python -m mitsdf_studies.warp_stencil``)."""
    p = [_gather(V3, dr.arange(mi.UInt32, n) + i * n) for i in range(3)]
    return p[0], ((p[1].x - p[0].x) + (p[2].y - p[0].y)) / h


class _Part:
    """A box-bounded SDF shape in the field: its record, the record attached (None: no
    parameter of it has gradients enabled), its world box grown by GROW, and the other
    parts whose boxes overlap that (``others``: their solids can hide its points)."""

    def __init__(self, shape):
        self.record = shape.record
        self.arecord = attached(shape.record)
        b = shape.bbox()
        c, h = 0.5 * (b.max + b.min), 0.5 * GROW * (b.max - b.min)
        self.lo, self.hi = c - h, c + h
        self.others = []

    def overlaps(self, other):
        return all(self.lo[i] <= other.hi[i] and other.lo[i] <= self.hi[i] for i in range(3))


def _sdf_pairs(scene):
    """The parts of the field (``_Part``), or [] where no SDF parameter has gradients enabled:
    the box-bounded SDF shapes with gradients enabled, and those without whose boxes overlap
    one of theirs. Why the static ones: their silhouettes do not move, and their weights
    hold the field to 0 there; without them a moving shape's points next to a static
    outline moved that outline too (measured, issue 26: a torus beside a box, d/d centre
    +0.032 and -0.015 on two seeds against -0.0058)."""
    parts = [_Part(s) for s in query.sdf_shapes(scene) if s.record.bound[0] == "box"]
    moving = [p for p in parts if p.arecord is not None]
    parts = [p for p in parts if p.arecord is not None or any(p.overlaps(m) for m in moving)]
    for p in parts:
        p.others = [q for q in parts if q is not p and p.overlaps(q)]
    return parts if moving else []


def _hidden(part, x, eps):
    """The factor of the points x (world) of ``part`` that lie inside another part's solid:
    0 there (no outline inside a solid can be seen), 1 outside every other solid, a smooth
    step over a depth eps. Why: a sphere's outline inside a box it is sunk into had the
    largest weights of the rays there, and moved the box's outline next to it."""
    s = mi.Float(1.0)
    for other in part.others:
        rec = other.record
        q = rec.values["to_local"] @ x - rec.values["center"]
        lo, hi = rec.bound[1], rec.bound[2]
        inside = dr.all((q >= lo) & (q <= hi))
        a = dr.clip(1.0 + rec.local_distance(q) / eps, 0.0, 1.0)
        s *= dr.select(inside, a * a * (3.0 - 2.0 * a), 1.0)
    return s


def _direction_warp(integ, pairs, si, si_att, d, dist, infinite, moving_d=None):
    """V (world, tangent to the sphere of directions at ``d``) and the Jacobian
    1 + div V - detach(div V) of the direction field of the rays from the surface points
    ``si`` along ``d`` (up to ``dist``; ``infinite``: no end), built by ``_field`` (its
    Jacobian: the tangent frame of d, the origin fixed). The rays' own motion at a fixed
    sample, where they have one: from the attached point ``si_att.p`` along
    ``moving_d(o_att, o, d, dist, infinite)`` (attached); None: the rays do not move (the
    replay's spawned rays are detached). Call with gradients resumed."""
    e1, e2 = mi.coordinate_system(d)
    n = dr.width(d)
    idx, offset = _stencil(n, H_EM)
    e1_3, e2_3 = _gather(e1, idx), _gather(e2, idx)
    d3 = dr.normalize(_gather(dr.detach(d), idx) + offset.x * e1_3 + offset.y * e2_3)
    o3 = _gather(dr.detach(si.p), idx)
    dist3 = dr.gather(mi.Float, dist, idx)
    inf3 = dr.gather(mi.Bool, infinite, idx)
    ray3 = mi.Ray3f(o3, d3)
    ray3.maxt = dr.select(inf3, dr.largest(mi.Float), dist3)
    o_att = _gather(si_att.p, idx)
    zero = mi.Vector3f(0.0)
    eps = integ.settings.warp_shadow_epsilon
    moving = None if moving_d is None else (o_att, moving_d(o_att, o3, d3, dist3, inf3))
    V3 = _field(pairs, ray3, (zero, zero), (e1_3, e2_3), integ.settings.warp_points, eps,
                moving, 1.0 / (K_EM * eps) ** 3, integ.settings.warp_refine, NEAR)
    V, div = _value_and_divergence(V3, n, H_EM)
    return V.x * e1 + V.y * e2, 1.0 + div


def first_bounce_terms(integ, scene, sampler, ray_att, L):
    """The edges that SDF shapes cast on the first bounce's two samples, as terms added to
    the splatted radiance (primal 0), or None where no SDF parameter has gradients enabled:

    - the emitter sample (next-event estimation: shadow edges), N = mis * bsdf(d') * weight
      * (1 + div V - detach(div V)) with d' = normalize(d + V);
    - the BSDF sample (what the bounce ray sees: self-occlusion of a rippled surface, other
      shapes' outlines), N = bsdf(d') / pdf(d) * L_i * (1 + div V - detach(div V)), L_i the
      radiance that arrived through d (detached: L less the primary hit's emission and its
      emitter sample's contribution, divided by the BSDF weight).

    V is primal 0, everything but V and div V detached, the visibility that of d: ``sample``'s
    replay differentiates the rest. The samples are those ``integ.sample`` draws at depth 0
    (the sampler's next 2-D sample for the emitter, then a 1-D and a 2-D one for the BSDF), at
    the surface that the attached primary rays ``ray_att`` meet, whose sampled
    radiance ``L`` is. Call with gradients suspended.

    Why the BSDF sample: on a distorted sphere (alpha 6, beta 0.1) lit by a constant
    environment through sdf_path at depth 2, d/d distort_beta was 4% below finite
    differences without it (the bounce rays' occlusion by neighbouring ripples), where the
    flat-shaded sphere's silhouettes alone were right to 0.1%."""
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
    ctx = mi.BSDFContext()
    draws = sampler.clone()
    ds, em_weight = scene.sample_emitter_direction(si, draws.next_2d(), False, on)
    bs, bsdf_weight = bsdf.sample(ctx, si, draws.next_1d(), draws.next_2d(), on)
    on_em = on & mi.has_flag(bsdf.flags(), mi.BSDFFlags.Smooth)
    on_em &= (ds.pdf != 0.0) & ~ds.delta & dr.any(em_weight != 0.0)
    on_em &= integ.visible(scene, si, ds, on_em)
    infinite = ~dr.isfinite(ds.dist) | \
        mi.has_flag(ds.emitter.flags(), mi.EmitterFlags.Infinite)
    # What the emitter sample and the primary hit's own emission gave (as sample() adds them).
    val_em, pdf_em = bsdf.eval_pdf(ctx, si, si.to_local(ds.d), on_em)
    Lr_dir = dr.select(on_em, mis_weight(ds.pdf, pdf_em) * val_em * em_weight, 0.0)
    Le = calls.direction_sample(si, dr.zeros(mi.SurfaceInteraction3f)).emitter.eval(si, on)
    d_b = si.to_world(bs.wo)
    on_b = on & (integ.max_depth > 1) & (bs.pdf > 0) & \
        ~mi.has_flag(bs.sampled_type, mi.BSDFFlags.Delta)
    L_i = dr.select(on_b & (bsdf_weight > 0), (L - Le - Lr_dir) / bsdf_weight, 0.0)
    on_b &= dr.any(L_i != 0.0)
    with dr.resume_grad():
        def towards_emitter(o_att, o, d, dist, infinite):
            # prb's attachment of the emitter sample: towards a fixed point of a finite
            # emitter, along a fixed direction for an infinite one.
            pivot = dr.fma(d, dist, o)
            return dr.select(infinite, d, dr.normalize(dr.select(infinite, d, pivot) - o_att))

        V, det = _direction_warp(integ, pairs, si, si_att, ds.d, ds.dist, infinite,
                                 towards_emitter)
        # The bounce ray leaves the attached surface point along a fixed direction: the
        # velocity is the level sets' relative to that point (the surface it starts on does
        # not move with respect to it, so the field vanishes there).
        V_b, det_b = _direction_warp(integ, pairs, si, si_att, d_b, mi.Float(dr.inf),
                                     mi.Bool(True), lambda o_att, o, d, dist, infinite: d)
    with dr.resume_grad(V, det, V_b, det_b):
        d = dr.replace_grad(ds.d, dr.normalize(ds.d + V))
        bsdf_val, bsdf_pdf = bsdf.eval_pdf(ctx, si, si.to_local(d), on_em)
        N = dr.select(on_em, mis_weight(ds.pdf, bsdf_pdf) * bsdf_val * em_weight * det, 0.0)
        d2 = dr.replace_grad(d_b, dr.normalize(d_b + V_b))
        val_b = bsdf.eval(ctx, si, si.to_local(d2), on_b)
        N_b = dr.select(on_b, val_b / dr.select(on_b, bs.pdf, 1.0) * L_i * det_b, 0.0)
        N = N + N_b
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
        # Stored once: every later kernel that reads them (the field's gathers, the splat,
        # the AD traversals) would otherwise trace the primal march again.
        dr.eval(ray, weight, pos, L, valid, aovs, state_out)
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
            N = first_bounce_terms(integ, scene, sampler, ray_att, L)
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

    One traversal gives the samples' derivatives (their film position u, the Jacobian weight
    and the emitter term; ``film_derivative`` splats them) and the rays' (through u). It
    keeps every gradient (ClearNone):
    a traversal that clears its inputs would leave the differential phase below without
    the parameters' gradients (measured: the interior term vanished). The graphs it leaves
    behind are this function's own and die with it."""
    # The shapes' attached records, made once for this render: the traversal below takes
    # their derivatives with the rest, and the differential phase reads them as leaves
    # (``shape_record.as_leaves``): traversed again, the edges this traversal keeps would
    # count a parameter's derivative twice where it is derived (base + theta).
    with attached_once([s.record for s in query.sdf_shapes(scene)], dr.ADMode.Forward,
                       propagate=False) as made:
        (sensor, sampler, spp, ray, weight, pos, L, valid, aovs, state_out, u, det,
         ray_att, N) = _primal_pass(integ, scene, sensor, seed, spp)
        film = sensor.film()
        with dr.suspend_grad():
            alpha = dr.select(valid, mi.Float(1), mi.Float(0))
            with dr.resume_grad():
                values = film_derivative.channels(film, (L + N) * weight * det, det, alpha,
                                                  [a * weight * det for a in aovs],
                                                  ray.wavelengths)
                # AllowNoGrad: with only non-SDF parameters attached (a BSDF's) nothing here
                # depends on them; the differential phase below carries their derivative.
                dr.forward_to(u, *values, ray_att.o, ray_att.d,
                              *(attached_values(made) if made else ()),
                              flags=dr.ADFlag.ClearNone | dr.ADFlag.AllowNoGrad)
                go, gd = dr.grad(ray_att.o), dr.grad(ray_att.d)
                dr.eval(go, gd, dr.grad(u), [dr.grad(v) for v in values])
                grad_splat = film_derivative.splat_forward(film, u, values)
            if made:
                as_leaves(made)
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

    # Their shadow tests walk in place (broad_phase.walks_in_place): a deferral would
    # evaluate passes that are otherwise lazy, or unused.
    def render_forward(self, scene, params, sensor=0, seed=0, spp=0):
        with broad_phase.walks_in_place():
            if not self.warp:
                return super().render_forward(scene, params, sensor, seed, spp)
            return render_forward(self, scene, params, sensor, seed, spp)

    def render_backward(self, scene, params, grad_in, sensor=0, seed=0, spp=0):
        with broad_phase.walks_in_place():
            if not self.warp:
                return super().render_backward(scene, params, grad_in, sensor, seed, spp)
            return render_backward(self, scene, params, grad_in, sensor, seed, spp)
