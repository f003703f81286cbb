"""The warp's trade: silhouette-derivative error against time, over the tracer settings
``warp_points``, ``warp_refine``, ``warp_epsilon`` and ``warp_grid`` (``mitsdf.diff.warp``), as
``mitsdf bench`` reports it.

Workload: a flat-shaded distorted ``sdf_sphere`` (alpha 4, beta 0.08; ``sdf_phong``,
ambient light only) on a black background, gaussian film filter, 16 spp, so that the
derivative of sum(image * W) with respect to ``distort_beta`` (W a fixed smooth weight) lies
at the rippled silhouette (an undistorted sphere's radius is too easy: 8 points are within
1.1% there). Reference: central finite differences of 256-spp renders. Both are means over
the seeds ``SEEDS`` (one seed's warp derivative at 16 spp scatters by about 1%, as much as
the differences between the rows near the 2% line). Error: |warp - FD| / |FD|; time: median
of a forward and of a reverse gradient render (seed ``SEED``); the cheapest setting within
2% is timed again against the plain renders, interleaved (``interleaved``), and so are the
defaults (``interleaved_default``).
"""

import drjit as dr
import mitsuba as mi
import numpy as np

from mitsdf.trace.tracer import TracerSettings

SPP, FD_SPP, FD_H, SEED = 16, 256, 1e-2, 7
SEEDS = (7, 8, 9, 10)
BETA = 0.08
KEY = "s.distort_beta"
POINTS = (4, 8, 12, 16, 32, 48)
REFINE = (0, 1)
EPSILONS = (3e-3, 1e-2, 3e-2)
GRIDS = (0.5, 0.25, 0.125)          # warp_grid spacings (pixels): the field on a film grid
GRID_POINTS = (4, 8, 16)


def _weights(res):
    yy, xx = np.mgrid[0:res, 0:res] / res
    return ((0.3 + xx) * (1.0 + 0.3 * np.cos(2.0 * yy)))[..., None] * np.array([1.0, 0.8, 0.6])


def _scene(res, film=None, **integrator):
    """The workload at res^2 with the integrator properties ``integrator`` and the film
    properties ``film`` (a border, a crop window) over its defaults."""
    T = mi.ScalarTransform4f
    return mi.load_dict({
        "type": "scene",
        "integrator": {"type": "sdf_phong", "shadows": "none", "ambient": [1.0, 1.0, 1.0],
                       **integrator},
        "s": {"type": "sdf_sphere", "radius": 0.8, "center": [0.1, 0.05, 0.0],
              "distort_alpha": 4.0, "distort_beta": BETA,
              "bsdf": {"type": "diffuse", "reflectance": {"type": "rgb", "value": 0.5}}},
        "sensor": {"type": "perspective", "fov": 35,
                   "to_world": T().look_at([0, 0, 4], [0, 0, 0], [0, 1, 0]),
                   "film": {"type": "hdrfilm", "width": res, "height": res,
                            "pixel_format": "rgb", "rfilter": {"type": "gaussian"},
                            **(film or {})},
                   "sampler": {"type": "independent", "sample_count": SPP}}})


def _warp_scene(res, points, refine, epsilon, grid):
    return _scene(res, warp=True, warp_points=points, warp_refine=refine, warp_epsilon=epsilon,
                  warp_grid=grid)


def _finite_difference(res, weights):
    scene = _scene(res)
    params = mi.traverse(scene)

    def value(x, seed):
        params[KEY] = BETA + x
        params.update()
        return np.sum(np.array(mi.render(scene, seed=seed, spp=FD_SPP), np.float64) * weights)

    return float(np.mean([(value(FD_H, s) - value(-FD_H, s)) / (2 * FD_H) for s in SEEDS]))


def _gradient_renders(scene, weights, out):
    """A forward gradient render (its derivative of sum(image W) stored in ``out`` by seed)
    and a reverse one."""
    params = mi.traverse(scene)
    w = mi.TensorXf(weights.astype(np.float32))

    def forward(seed=SEED):
        theta = mi.Float(0.0)
        dr.enable_grad(theta)
        params[KEY] = BETA + theta
        params.update()
        image = mi.render(scene, params, seed=seed)
        dr.forward(theta)
        out[seed] = float(np.sum(np.array(dr.grad(image), np.float64) * weights))

    def reverse():
        params[KEY] = BETA
        dr.enable_grad(params[KEY])
        params.update()
        image = mi.render(scene, params, seed=SEED)
        dr.backward(dr.sum(image * w, axis=None))
        dr.eval(dr.grad(params[KEY]))
        dr.sync_thread()
        dr.disable_grad(params[KEY])
        params.update()

    return forward, reverse


def _derivatives(scene, weights, runs):
    """The forward derivative (mean over ``SEEDS``), and the ms of a forward and of a reverse
    gradient render."""
    from mitsdf_studies.timing import timed
    out = {}
    forward, reverse = _gradient_renders(scene, weights, out)
    fwd_ms = timed(forward, runs)
    rev_ms = timed(reverse, runs)
    for seed in SEEDS:
        if seed not in out:
            forward(seed)
    return float(np.mean([out[s] for s in SEEDS])), fwd_ms, rev_ms


def run(res=48, runs=5, tiny=False, progress=lambda s: None):
    weights = _weights(res)
    fd = _finite_difference(res, weights)
    points = (4, 16) if tiny else POINTS
    epsilons = (1e-2,) if tiny else EPSILONS
    default = TracerSettings()
    # Every point count at the default epsilon with and without the refinement, and at the
    # other epsilons with the default refinement: the error depends on both.
    # The grid's spacings at the default refinement, both epsilons that reach 2% above.
    grids = (0.25,) if tiny else GRIDS
    g0 = default.warp_grid
    configs = ([(p, n, default.warp_epsilon, g0) for n in REFINE for p in points]
               + [(p, default.warp_refine, e, g0) for e in epsilons
                  if e != default.warp_epsilon for p in points]
               + [(p, default.warp_refine, e, g) for g in grids if g != g0
                  for e in (1e-2, 3e-2) for p in (points if tiny else GRID_POINTS)])
    rows = []
    plain, plain_fwd, plain_rev = _derivatives(_scene(res), weights, runs)
    rows.append({"warp": False, "points": None, "refine": None, "epsilon": None, "grid": None,
                 "derivative": plain, "rel_error": abs(plain - fd) / abs(fd),
                 "forward_ms": plain_fwd, "reverse_ms": plain_rev})
    for p, n, e, g in configs:
        value, fwd_ms, rev_ms = _derivatives(_warp_scene(res, p, n, e, g), weights, runs)
        rows.append({"warp": True, "points": p, "refine": n, "epsilon": e, "grid": g,
                     "derivative": value, "rel_error": abs(value - fd) / abs(fd),
                     "forward_ms": fwd_ms, "reverse_ms": rev_ms,
                     "default": (p, n, e, g) == (default.warp_points, default.warp_refine,
                                                 default.warp_epsilon, g0)})
        progress(f"warp: points {p}, refine {n}, epsilon {e:g}, grid {g:g}")
    result = {"res": res, "spp": SPP, "param": KEY, "fd": fd, "fd_spp": FD_SPP, "fd_h": FD_H,
              "seeds": list(SEEDS), "rows": rows}
    _, best = cost_at_error(result)
    if best is not None:
        result["interleaved"] = _interleaved(res, weights, best, runs)
    at_default = [row for row in rows if row.get("default")]
    if at_default:      # what a user gets without choosing (issue 29), timed the same way
        result["interleaved_default"] = _interleaved(res, weights, at_default[0], runs)
    return result


def _interleaved(res, weights, row, runs):
    """The plain gradient renders and those of the warp setting ``row``, timed again with
    their runs interleaved (``timing.timed_together``): the ratio the target reads, free of
    the machine's load drifting between the table's rows."""
    from mitsdf_studies.timing import timed_together
    plain = _gradient_renders(_scene(res), weights, {})
    warp = _gradient_renders(_warp_scene(res, row["points"], row["refine"], row["epsilon"],
                                         row["grid"]), weights, {})
    ms = timed_together({"plain forward": plain[0], "plain reverse": plain[1],
                         "warp forward": warp[0], "warp reverse": warp[1]}, runs)
    return {"setting": {k: row[k] for k in ("points", "refine", "epsilon", "grid")},
            "ms": ms, "ratio": (ms["warp forward"] + ms["warp reverse"])
            / (ms["plain forward"] + ms["plain reverse"])}


def cost_at_error(result, limit=0.02):
    """(cost, row) of the cheapest warp setting whose error is within ``limit``: cost the
    mean of its forward and reverse times over the plain gradient render's; (None, None)
    where none is."""
    plain = next(r for r in result["rows"] if not r["warp"])
    base = 0.5 * (plain["forward_ms"] + plain["reverse_ms"])
    ok = [r for r in result["rows"] if r["warp"] and r["rel_error"] <= limit]
    if not ok:
        return None, None
    row = min(ok, key=lambda r: r["forward_ms"] + r["reverse_ms"])
    return 0.5 * (row["forward_ms"] + row["reverse_ms"]) / base, row
