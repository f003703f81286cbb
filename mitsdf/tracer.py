"""The one sphere tracer: a Dr.Jit symbolic loop that every SDF shape is traced with.

Conventions: the ray is o + t d in the shape's local frame, where ``d`` need not be unit
(``to_world`` may scale); ``t`` is the caller's (world) ray parameter. ``distance(q)`` is the
shape's signed distance bound in local units and ``step_scale`` = 1 / (L |d|) turns it into a
safe step in t, L being the Lipschitz bound of everything applied before the primitive.

Termination, per ray:
- hit: the safe step falls below the hit tolerance ``epsilon * t`` (pixel-footprint style:
  ``epsilon`` is a relative distance, the angle a pixel subtends is a natural choice) or below
  the float resolution of the local point, whichever is larger. Stepping below the float
  resolution makes no progress, so such a ray is treated as hit, not stalled.
- miss: t leaves [tmin, tmax] (the shape's bounds, clipped to the nearest hit so far).
- exhausted: ``max_steps`` evaluations without either. Such a ray is reported as a miss
  (``TraceResult.exhausted`` says which rays they were); bounds clipping keeps the steps a
  near-miss of one shape spends from being taken away from another.

A ray that starts inside the solid (negative distance) marches on |distance| and reports the
exit point, as Mitsuba's analytic sphere does for rays from inside.

Over-relaxation (Keinert et al. 2014, "Enhanced Sphere Tracing"): ``relaxation`` = w > 1 steps
w times the safe radius; when the new unbounding sphere does not overlap the previous one the
step may have skipped a surface, so the ray goes back to the previous point plus its safe
radius and continues with w = 1. ``relaxation_fallback=False`` drops that check (measured in
the benchmark; unsafe).

A hit is then polished by ``newton_steps`` Newton iterations of distance(o + t d) = 0 along
the ray, with the exact derivative from forward-mode AD; this removes the O(epsilon t) bias of
stopping early. An iteration is kept only if it reduces |distance| and the ray still enters
the surface there.

A graze (the ray came within tolerance but does not cross the surface: it does not enter it
where it stopped, or Newton finds no root there) is not a hit: its normal would face along the ray, the seed's black spots. The march goes on once
from just beyond it, which also finds a crossing behind a near-miss of a thin feature.
"""

from __future__ import annotations

from dataclasses import dataclass, fields

import drjit as dr
import mitsuba as mi

# Relative float resolution of a local coordinate: a step below it makes no progress.
FLOAT_GUARD = 4.0 * 2.0 ** -23
# Largest Newton correction accepted after a hit, relative to t.
NEWTON_REACH = 0.05
# A polished hit must have |distance| below this fraction of epsilon * t, plus the float
# resolution (else it is a graze).
NEWTON_CONVERGED = 0.01
# A graze is left by restarting this many hit tolerances beyond it.
GRAZE_SKIP = 4.0


class SettingError(ValueError):
    """A refused tracer setting; ``setting`` and ``why`` kept apart for the plugins' messages."""

    def __init__(self, setting, why):
        self.setting, self.why = setting, why
        super().__init__(f"mitsdf tracer: setting '{setting}' {why}")


@dataclass(frozen=True)
class TracerSettings:
    max_steps: int = 256            # distance evaluations per ray and shape
    epsilon: float = 1e-4           # hit tolerance, relative to t
    relaxation: float = 1.0         # over-relaxation factor w in [1, 2)
    relaxation_fallback: bool = True
    newton_steps: int = 2           # polishing iterations after a hit (0: off)
    epsilon_mode: str = "relative"  # "relative": tolerance epsilon * t; "absolute": epsilon
    lipschitz_scale: float = 1.0    # multiplies the Lipschitz bound; < 1 steps further (unsafe)
    normals: str = "ad"             # "ad": exact gradient by AD; "fd": central differences
    fd_step: float = 1e-4           # finite-difference step (local units) for normals="fd"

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
    t, sign, hit, steps = _march(distance, o, d, t0, mi.Float(1.0), mi.UInt32(0), tmax,
                                 step_scale, origin_scale, settings, active)
    def tol(t):  # what a polished crossing's |distance| must be below, in t
        eps = settings.epsilon * (t if settings.epsilon_mode == "relative" else 1.0)
        return NEWTON_CONVERGED * eps + FLOAT_GUARD * (origin_scale + t)
    t, crossing = only_where(hit, lambda t, c: _polish(distance, o, d, t, sign, hit, step_scale,
                                                     tol, settings), t, mi.Bool(False))
    graze = hit & ~crossing           # see the module docstring
    restart = t + GRAZE_SKIP * hit_tolerance(t, origin_scale, settings)
    t2, _, hit2, steps = _march(distance, o, d, restart, sign, steps, tmax, step_scale,
                                origin_scale, settings, graze)
    t2, crossing2 = only_where(hit2, lambda t, c: _polish(distance, o, d, t, sign, hit2, step_scale,
                                                       tol, settings), t2, mi.Bool(False))
    t = dr.select(graze, t2, t)
    hit = dr.select(graze, hit2 & crossing2, hit)
    exhausted = ~hit & (steps >= settings.max_steps) & (t <= tmax)
    hit &= t <= tmax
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


def _march(distance, o, d, t, sign, steps, tmax, step_scale, origin_scale, settings, active):
    """The symbolic loop. ``sign`` is decided at the first evaluation (``steps == 0``)."""
    relaxed = settings.relaxation > 1.0
    check = relaxed and settings.relaxation_fallback
    hit = mi.Bool(False)
    r_prev = mi.Float(0.0)                    # safe radius at the previous point
    t_prev = mi.Float(t)                      # the previous point
    w = mi.Float(settings.relaxation)         # current relaxation (1 after a fallback)
    active = mi.Bool(active) & (steps < settings.max_steps)

    def cond(t, sign, hit, steps, r_prev, t_prev, w, active):
        return active

    def body(t, sign, hit, steps, r_prev, t_prev, w, active):
        f = distance(dr.fma(d, t, o)) * step_scale
        tol = hit_tolerance(t, origin_scale, settings)
        # Inside only if clearly so: a start within tolerance of the surface is outside.
        sign = dr.select(steps == 0, dr.select(f < -tol, -1.0, 1.0), sign)
        r = f * sign                          # safe radius in t (>= 0 unless crossed)
        steps += 1
        if check:
            # The unbounding spheres at t_prev and t must overlap, else the relaxed step may
            # have jumped over a surface: go back and take the safe step instead.
            failed = (w > 1.0) & (r_prev + dr.abs(r) < t - t_prev)
        else:
            failed = mi.Bool(False)
        converged = ~failed & (r < tol)
        hit |= converged
        t_next = dr.select(failed, t_prev + r_prev, dr.fma(r, w, t))
        w = dr.select(failed, 1.0, w)
        t_prev = dr.select(failed, t_prev, t)
        r_prev = dr.select(failed, r_prev, r)
        t = dr.select(converged, t, t_next)
        active &= ~converged & (t <= tmax) & (steps < settings.max_steps)
        return t, sign, hit, steps, r_prev, t_prev, w, active

    t, sign, hit, steps, *_ = dr.while_loop(
        state=(t, sign, hit, steps, r_prev, t_prev, w, active), cond=cond, body=body,
        labels=("t", "sign", "hit", "steps", "r_prev", "t_prev", "w", "active"),
        label="mitsdf.sphere_trace")
    return t, sign, hit, steps


def _polish(distance, o, d, t, sign, hit, step_scale, tol, settings):
    """Newton iterations on the hits; also whether each is a crossing: the ray enters the
    surface there (sign * dF/dt < 0) and, when polished, Newton converged onto a root.

    An iteration is kept only if it brings |F| down and the ray still enters there: near a
    graze the linearisation's root lies past the closest approach, where there is no surface,
    and |F| stays at the closest distance instead of falling to ~0.
    """
    f, dfdt = _distance_and_slope(distance, o, d, t)
    for _ in range(settings.newton_steps):
        dt = -f / dfdt
        ok = hit & dr.isfinite(dt) & (dr.abs(dt) <= NEWTON_REACH * t)
        t_new = dr.select(ok, t + dt, t)
        f_new, dfdt_new = _distance_and_slope(distance, o, d, t_new)
        better = ok & (dr.abs(f_new) < dr.abs(f)) & (sign * dfdt_new < 0)
        t = dr.select(better, t_new, t)
        f = dr.select(better, f_new, f)
        dfdt = dr.select(better, dfdt_new, dfdt)
    crossing = sign * dfdt < 0
    if settings.newton_steps > 0:
        crossing &= dr.abs(f) * step_scale <= tol(t)
    return t, crossing


def _distance_and_slope(distance, o, d, t):
    """distance(o + t d) and its derivative in t, by forward-mode AD."""
    with dr.resume_grad():
        tt = mi.Float(dr.detach(t))
        dr.enable_grad(tt)
        f = distance(dr.fma(d, tt, o))
        dr.forward_from(tt)
        return dr.detach(f), dr.detach(dr.grad(f))
