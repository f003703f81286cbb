"""The one sphere tracer: a Dr.Jit symbolic loop that every SDF shape is traced with.

Conventions: the ray is o + t d in the shape's local frame, where ``d`` need not be unit
(``to_world`` may scale); ``t`` is the caller's (world) ray parameter. ``distance(q)`` is the
shape's signed distance bound in local units and ``step_scale`` = 1 / (L |d|) turns it into a
safe step in t, L being the Lipschitz bound of everything applied before the primitive. Below,
r = sign * distance * step_scale is the safe radius in t (sign: see "inside" below).

A hit is a crossing, never a mere approach: the ray is hit where r changes sign between two
evaluated points, the "bracket" [a, b] with r(a) >= 0 > r(b). Per ray, one loop:
- far from a surface (r >= tol): the safe step r (times the relaxation, see below). It never
  crosses the surface, so it never makes a bracket.
- near a surface (0 <= r < tol, the hit tolerance ``tol`` = ``epsilon * t``, pixel-footprint
  style, floored at the float resolution of the local point): the ray *probes* ahead instead
  of stopping, to the root that the secant through its last two points predicts (the safe
  steps shrink as the ray closes in, so this is the crossing when the surface is locally
  flat, also at grazing angles) plus ``PROBE`` tolerances, the predicted part capped at
  ``PROBE_GROWTH`` times the ray's last step (a trust region that grows while the probes
  keep landing outside) and at ``PROBE_REACH`` t; a ray not approaching the surface (running
  along it, or leaving it) strides ``PROBE_GROWTH`` times its last step. That step is not
  safe, on purpose: where it lands inside (r < 0) it has made the
  bracket and the loop ends with a crossing. Where it lands outside, the ray passed a graze
  (came within tolerance of the surface without entering: a ripple crest, a torus tube it
  skims) and simply goes on marching. So a ray survives any number of grazes, all in the
  one loop and within ``max_steps`` evaluations in total, and a graze is never a hit whose
  normal faces along the ray (the seed's black spots). What a probe can step over unseen is
  a dip into the solid and out again within one probe, i.e. features thinner than about
  ``PROBE`` tolerances (the tolerance's meaning), or, on a long secant step, a surface that
  turns towards the ray and away again within it: where the distance along the ray is convex
  (the ray passing over a bump), the extended secant stays below it and skips nothing.
- miss: t leaves [tmin, tmax] (the shape's bounds, clipped to the nearest hit so far); a probe
  that would pass tmax lands on tmax first.
- exhausted: ``max_steps`` evaluations without either. Such a ray is reported as a miss
  (``TraceResult.exhausted`` says which rays they were); bounds clipping keeps the steps a
  near-miss of one shape spends from being taken away from another. The default, 1024, is
  what the seed's rippled floor (sdf_plane, alpha 6, beta 0.25: L = 3.6) seen 0.5 degrees
  below the horizon needs (up to ~800 safe steps); 256 lost 1% to 65% of such rays below
  2 degrees. Rays that end earlier spend no more than before.

A bracket is then polished where the ray crossed (``only_where``). A long one (a long probe)
is first narrowed by plain evaluations, regula falsi and bisection in turn, to a short probe's
length. Then ``newton_steps`` safeguarded Newton iterations of r(t) = 0 with
the exact derivative from forward-mode AD: each evaluation shrinks the bracket by the sign it
finds, and a Newton step that would leave the bracket is replaced by the regula falsi point.
The result is an evaluated iterate where the ray enters (its normal faces the ray), always
inside the bracket (with 0 iterations: the secant point), so the hit is a sign change, never
farther than the bracket from the true crossing, and it removes the O(tol) bias of the probe:
the float64 field at a reported hit is within the hit tolerance of 0 (measured on the seed's
rippled floor at 0.5 degrees: at most 0.65 tolerances over 200,000 rays;
``tests/test_hits_are_crossings.py``).
These polishing evaluations are not counted in ``steps``. This works one-sided Newton could not: from the outside of a
steep, folded ripple, Newton's tangent root lies where there is no surface.

A ray that starts inside the solid (distance < -tol at tmin) marches on |distance| and reports
the exit point, as Mitsuba's analytic sphere does for rays from inside. A start within tol of
the surface counts as outside: a ray leaving the surface from there probes away from it and
goes on, one entering it is hit at its start.

Over-relaxation (Keinert et al. 2014, "Enhanced Sphere Tracing"): ``relaxation`` = w > 1 steps
w times the safe radius; when the new unbounding sphere does not overlap the previous one the
step may have skipped a surface, so the ray goes back to the previous point plus its safe
radius and continues with w = 1. ``relaxation_fallback=False`` drops that check (measured in
the benchmark; unsafe). The check is not applied after a probe, which is unsafe by design.
"""

from __future__ import annotations

from dataclasses import dataclass, fields

import drjit as dr
import mitsuba as mi

# Relative float resolution of a local coordinate: a step below it makes no progress.
FLOAT_GUARD = 4.0 * 2.0 ** -23
# Near a surface, a probe lands this many hit tolerances beyond the predicted crossing: the
# thinnest feature a probe may step over unseen. Larger probes pass grazes in fewer steps.
PROBE = 2.0
# Longest probe (the secant prediction's cap), relative to t.
PROBE_REACH = 0.05
# A probe goes at most this many times as far as the ray's last step (a trust region); a ray
# that does not approach the surface within tolerance strides that much farther each probe.
PROBE_GROWTH = 2.0
# A long bracket is narrowed by at most this many evaluations, to a short probe's length or
# until |r| is below this fraction of the tolerance.
NARROW_STEPS = 16
NARROWED = 0.01


class SettingError(ValueError):
    """A refused tracer setting; ``setting`` and ``why`` kept apart for the plugins' messages."""

    def __init__(self, setting, why):
        self.setting, self.why = setting, why
        super().__init__(f"mitsdf tracer: setting '{setting}' {why}")


@dataclass(frozen=True)
class TracerSettings:
    max_steps: int = 1024           # distance evaluations per ray and shape (see docstring)
    epsilon: float = 1e-4           # hit tolerance, relative to t
    relaxation: float = 1.0         # over-relaxation factor w in [1, 2)
    relaxation_fallback: bool = True
    newton_steps: int = 2           # polishing iterations after a hit (0: off)
    epsilon_mode: str = "relative"  # "relative": tolerance epsilon * t; "absolute": epsilon
    lipschitz_scale: float = 1.0    # multiplies the Lipschitz bound; < 1 steps further (unsafe)
    normals: str = "ad"             # "ad": exact gradient by AD; "fd": central differences
    fd_step: float = 1e-4           # finite-difference step (local units) for normals="fd"
    closed_form: bool = True        # undistorted sphere, box, ellipsoid, plane: intersected
                                    # in closed form (mitsdf.trace.intersections); False: traced
    # The warp fields of silhouette and shadow-edge derivatives (mitsdf.diff.warp; integrators'
    # ``warp`` property): quadrature points per ray and shape, and the weights' regularisers
    # (world units) of the primary rays' field and of the emitter sample's, and the Newton
    # steps that move each point to its cell's closest approach to the surface; warp_grid: 0
    # evaluates the primary rays' field at each sample (three evaluations, for its divergence),
    # > 0 at the nodes of a film grid of that spacing (pixels), interpolated.
    warp_points: int = 16
    warp_epsilon: float = 1e-2
    warp_shadow_epsilon: float = 3e-3
    warp_refine: int = 1
    warp_grid: float = 0.0

    def __post_init__(self):
        def bad(name, why):
            raise SettingError(name, why)
        if not isinstance(self.max_steps, int) or self.max_steps < 1:
            bad("max_steps", f"must be an integer >= 1 (got {self.max_steps!r})")
        if not (self.epsilon >= 0.0 and self.epsilon < 1.0):
            bad("epsilon", f"must be in [0, 1) (got {self.epsilon!r})")
        if not (1.0 <= self.relaxation < 2.0):
            bad("relaxation", f"must be in [1, 2) (got {self.relaxation!r})")
        if not isinstance(self.newton_steps, int) or self.newton_steps < 0:
            bad("newton_steps", f"must be an integer >= 0 (got {self.newton_steps!r})")
        if self.epsilon_mode not in ("relative", "absolute"):
            bad("epsilon_mode", f"must be 'relative' or 'absolute' (got {self.epsilon_mode!r})")
        if not self.lipschitz_scale > 0:
            bad("lipschitz_scale", f"must be > 0 (got {self.lipschitz_scale!r})")
        if self.normals not in ("ad", "fd"):
            bad("normals", f"must be 'ad' or 'fd' (got {self.normals!r})")
        if not self.fd_step > 0:
            bad("fd_step", f"must be > 0 (got {self.fd_step!r})")
        if not isinstance(self.warp_points, int) or self.warp_points < 1:
            bad("warp_points", f"must be an integer >= 1 (got {self.warp_points!r})")
        if not isinstance(self.warp_refine, int) or self.warp_refine < 0:
            bad("warp_refine", f"must be an integer >= 0 (got {self.warp_refine!r})")
        if not (self.warp_grid >= 0.0 and self.warp_grid < float("inf")):
            bad("warp_grid", f"must be >= 0 and finite (got {self.warp_grid!r})")
        for name in ("warp_epsilon", "warp_shadow_epsilon"):
            if not getattr(self, name) > 0:
                bad(name, f"must be > 0 (got {getattr(self, name)!r})")
        for name in ("relaxation_fallback", "closed_form"):
            if not isinstance(getattr(self, name), bool):
                bad(name, f"must be a boolean (got {getattr(self, name)!r})")

    @classmethod
    def preset(cls, quality, **overrides):
        """The settings of a quality preset ("draft", "preview", "final"), then ``overrides``."""
        if quality not in PRESETS:
            raise SettingError("quality", f"must be one of {', '.join(PRESETS)} (got {quality!r})")
        return cls.make(None, **{**PRESETS[quality], **overrides})

    @classmethod
    def make(cls, settings=None, **overrides):
        if settings is None:
            settings = cls()
        unknown = set(overrides) - {f.name for f in fields(cls)}
        if unknown:
            raise TypeError(f"mitsdf tracer: unknown setting(s) {sorted(unknown)}; "
                            f"accepted: {[f.name for f in fields(cls)]}")
        if not overrides:
            return settings
        return cls(**{**{f.name: getattr(settings, f.name) for f in fields(cls)}, **overrides})


# Quality presets: three points of the measured speed/accuracy trade (``mitsdf bench``,
# "Presets", measures each on its workloads). "final" is the defaults; "preview" loosens the
# tolerance ten-fold and polishes once; "draft" also over-relaxes and stops polishing.
PRESETS = {
    "final": {},
    "preview": {"epsilon": 1e-3, "newton_steps": 1, "max_steps": 512},
    "draft": {"epsilon": 3e-3, "newton_steps": 0, "max_steps": 128, "relaxation": 1.5},
}


@dataclass
class TraceResult:
    t: mi.Float          # hit distance (inf where not hit)
    hit: mi.Bool
    steps: mi.UInt32     # distance evaluations spent
    exhausted: mi.Bool   # ran out of max_steps


def hit_tolerance(t, origin_scale, settings):
    """Tolerance in t at parameter t (epsilon * t, or epsilon when absolute), floored at the
    float resolution."""
    eps = settings.epsilon * t if settings.epsilon_mode == "relative" else settings.epsilon
    return dr.maximum(eps, FLOAT_GUARD * (origin_scale + t))


def sphere_trace(distance, o, d, tmin, tmax, step_scale, settings, active=True):
    # In t units: |o| / |d| is where the local coordinates' float resolution starts.
    origin_scale = dr.norm(o) / dr.norm(d)
    active = mi.Bool(active) & (tmin <= tmax)
    t0 = dr.select(active, dr.maximum(tmin, 0.0), 0.0)
    a, ra, b, rb, sign, crossed, steps = _march(distance, o, d, t0, tmax, step_scale,
                                                 origin_scale, settings, active)
    t, = only_where(crossed, lambda t: (_polish(distance, o, d, a, ra, b, rb, sign, step_scale,
                                                origin_scale, settings),), b)
    hit = crossed & (t <= tmax)
    exhausted = ~crossed & (steps >= settings.max_steps) & (b <= tmax)
    return TraceResult(dr.select(hit, t, dr.inf), hit, steps, exhausted)


def only_where(active, fn, *state):
    """``fn(*state)`` on the lanes where ``active``, the state unchanged elsewhere.

    A one-iteration symbolic loop, because a loop is a real branch: a packet of lanes none of
    which is active skips the work, where a select would compute it for every lane. The
    post-march work (Newton, grazes, normals) is thus paid only by rays near a shape.
    """
    def cond(done, *s):
        return active & ~done

    def body(done, *s):
        return (mi.Bool(True), *fn(*s))

    return dr.while_loop((mi.Bool(False),) + tuple(state), cond, body,
                         label="mitsdf.only_where")[1:]


def _march(distance, o, d, t, tmax, step_scale, origin_scale, settings, active):
    """The symbolic loop (see the module docstring). Returns the bracket a, r(a), b, r(b)
    (b: the last point evaluated), the sign, whether the ray crossed, and the steps spent."""
    check = settings.relaxation > 1.0 and settings.relaxation_fallback
    steps = mi.UInt32(0)
    sign = mi.Float(1.0)
    crossed = mi.Bool(False)
    r = mi.Float(0.0)                         # safe radius at t
    t_prev = mi.Float(t)                      # the last point accepted (outside)
    r_prev = mi.Float(0.0)                    # its safe radius
    w = mi.Float(settings.relaxation)         # current relaxation (1 after a fallback)
    probed = mi.Bool(False)                   # t was reached by a probe
    active = mi.Bool(active)
    state = (t, r, t_prev, r_prev, sign, crossed, steps, w, probed, active)

    def cond(t, r, t_prev, r_prev, sign, crossed, steps, w, probed, active):
        return active

    def body(t, r, t_prev, r_prev, sign, crossed, steps, w, probed, active):
        f = distance(dr.fma(d, t, o)) * step_scale
        tol = hit_tolerance(t, origin_scale, settings)
        first = steps == 0
        # Inside only if clearly so: a start within tolerance of the surface is outside.
        sign = dr.select(first, dr.select(f < -tol, -1.0, 1.0), sign)
        r = f * sign                          # safe radius in t (< 0: crossed)
        steps += 1
        if check:
            # The unbounding spheres at t_prev and t must overlap, else the relaxed step may
            # have jumped over a surface: go back and take the safe step instead.
            failed = ~first & ~probed & (w > 1.0) & (r_prev + dr.abs(r) < t - t_prev)
        else:
            failed = mi.Bool(False)
        cross = ~failed & ~first & (r < 0.0)
        near = ~failed & ~cross & (r < tol)
        # The probe: to the secant's root where the last step approached the surface (r_prev
        # > r > 0, so the division is safe), else PROBE_GROWTH times the last step (a ray
        # running along the surface, or leaving it), plus PROBE tolerances.
        last = t - t_prev
        grow = PROBE_GROWTH * last
        approach = ~first & (r_prev > r) & (r > 0.0)
        secant = dr.select(approach, r * last / (r_prev - r), grow)
        t_probe = t + dr.minimum(dr.minimum(secant, grow), PROBE_REACH * t) + PROBE * tol
        t_probe = dr.select((t_probe > tmax) & (t < tmax), tmax, t_probe)
        t_next = dr.select(near, t_probe, dr.fma(r, w, t))
        t_next = dr.select(failed, t_prev + r_prev, t_next)
        w = dr.select(failed, 1.0, w)
        keep = failed | cross                 # t_prev stays the bracket's outside end
        t_prev = dr.select(keep, t_prev, t)
        r_prev = dr.select(keep, r_prev, r)
        probed = near
        crossed |= cross
        t = dr.select(cross, t, t_next)
        active &= ~cross & (t <= tmax) & (steps < settings.max_steps)
        return t, r, t_prev, r_prev, sign, crossed, steps, w, probed, active

    t, r, t_prev, r_prev, sign, crossed, steps, *_ = dr.while_loop(
        state=state, cond=cond, body=body,
        labels=("t", "r", "t_prev", "r_prev", "sign", "crossed", "steps", "w", "probed",
                "active"),
        label="mitsdf.sphere_trace")
    return t_prev, r_prev, t, r, sign, crossed, steps


def _polish(distance, o, d, a, ra, b, rb, sign, step_scale, origin_scale, settings):
    """A point of the bracket [a, b] (r(a) >= 0 > r(b)). A long bracket (a long probe) is
    first narrowed by plain evaluations, regula falsi and bisection in turn (falsi alone
    converges in one step where r is near-linear, bisection halves it where it is not), until
    it is no longer than a short probe or |r| is negligible. Then ``newton_steps``
    safeguarded Newton iterations: the bracket shrinks by the sign found at each iterate, and
    a Newton step that would leave it, or that starts where the ray does not enter the
    surface, is replaced by the regula falsi point. The result is the evaluated iterate with
    the smallest |r| among those where the ray enters (so its normal faces the ray; in a
    shallow dip, iterates past its bottom do not qualify), else the outside end ``a``; ``a``
    also where r(a) is not positive (a ray starting within tolerance inside). With no
    iterations: the regula falsi point of the bracket."""
    def falsi(a, ra, b, rb):
        return dr.fma(ra / (ra - rb), b - a, a)

    start_inside = ra <= 0.0

    def short(a, b, r):
        tol = hit_tolerance(b, origin_scale, settings)
        return (b - a <= 2.0 * PROBE * tol) | (dr.abs(r) <= NARROWED * tol)

    def narrow(a, ra, b, rb, k, done):
        m = dr.select(k % 2 == 0, falsi(a, ra, b, rb), 0.5 * (a + b))
        rm = distance(dr.fma(d, m, o)) * (sign * step_scale)
        out = rm >= 0.0
        a, ra = dr.select(out, m, a), dr.select(out, rm, ra)
        b, rb = dr.select(out, b, m), dr.select(out, rb, rm)
        return a, ra, b, rb, k + 1, short(a, b, rm)

    a, ra, b, rb, _, _ = dr.while_loop(
        (a, ra, b, rb, mi.UInt32(0), start_inside | short(a, b, rb)),
        lambda a, ra, b, rb, k, done: ~done & (k < NARROW_STEPS), narrow,
        label="mitsdf.narrow")
    x = falsi(a, ra, b, rb)
    best, best_r = mi.Float(x), mi.Float(dr.inf)
    for _ in range(settings.newton_steps):
        f, dfdt = _distance_and_slope(distance, o, d, x)
        r, drdt = f * (sign * step_scale), dfdt * (sign * step_scale)
        entering = drdt < 0.0
        better = entering & (dr.abs(r) < best_r)
        best, best_r = dr.select(better, x, best), dr.select(better, dr.abs(r), best_r)
        out = r >= 0.0
        a, ra = dr.select(out, x, a), dr.select(out, r, ra)
        b, rb = dr.select(out, b, x), dr.select(out, rb, r)
        x_newton = x - r / drdt
        ok = entering & (x_newton >= a) & (x_newton <= b)
        # Past the bottom of a dip the secant through the bracket lands past it again.
        x_safe = dr.select(entering, falsi(a, ra, b, rb), 0.5 * (a + b))
        x = dr.select(ok, x_newton, x_safe)
    if settings.newton_steps > 0:
        x = dr.select(dr.isfinite(best_r), best, a)
    return dr.select(start_inside, a, x)


def _distance_and_slope(distance, o, d, t):
    """distance(o + t d) and its derivative in t, by forward-mode AD."""
    with dr.resume_grad():
        tt = mi.Float(dr.detach(t))
        dr.enable_grad(tt)
        f = distance(dr.fma(d, tt, o))
        dr.forward_from(tt)
        return dr.detach(f), dr.detach(dr.grad(f))
