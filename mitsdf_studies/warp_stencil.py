"""The warp's stencil: the field's divergence by central differences (four evaluations per
sample, u +- h ex, u +- h ey, their mean the field used) against forward differences (three,
u, u + h ex, u + h ey, the field at u), the trade behind ``mitsdf.diff.warp.H_DIV``.

Two measures. The derivatives' mean, standard error and spread over seeds, forward mode, on
two scenes of the test suite: an ``sdf_grid``'s silhouette (tests/test_sdf_grid.py test04,
d/d a global offset of the data, sum(image W), 16 spp) and a smooth union's ``smoothness`` at
0.26 (tests/test_parameter_bounds.py's two spheres 0.1 apart, sum of the image, 32 spp);
and the time of a gradient render at the warp's defaults over the plain one on
``warp_trade``'s workload, all schemes interleaved in one process. The direction fields'
step (``H_EM``) goes with each scheme: 3e-4 for the two at h 0.02, the default with it. The central scheme is this study's own (the library keeps only
the forward one). Run from the repository root (it reads the scenes from tests/):

    python -m mitsdf_studies.warp_stencil [--seeds 32] [--runs 9]
"""

import argparse
import sys

import drjit as dr
import mitsuba as mi
import numpy as np


def _central(warp):
    """The four-evaluation stencil and its mean and central differences."""
    def stencil(n, h):
        k = dr.arange(mi.UInt32, 4 * n)
        which = k // n
        a = dr.select(which == 0, h, dr.select(which == 1, -h, 0.0))
        b = dr.select(which == 2, h, dr.select(which == 3, -h, 0.0))
        return k % n, mi.Vector2f(a, b)

    def mean_and_divergence(V4, n, h):
        p = [warp._gather(V4, dr.arange(mi.UInt32, n) + i * n) for i in range(4)]
        return (0.25 * (p[0] + p[1] + p[2] + p[3]),
                ((p[0].x - p[1].x) + (p[2].y - p[3].y)) / (2.0 * h))
    return stencil, mean_and_divergence


_LIBRARY = []   # the library's own (stencil, divergence, H_DIV, H_EM), before any patching


def _schemes(warp):
    if not _LIBRARY:
        _LIBRARY.extend((warp._stencil, warp._value_and_divergence, warp.H_DIV, warp.H_EM))
    stencil, divergence, h_div, h_em = _LIBRARY
    forward = (stencil, divergence)
    central = _central(warp)
    return {"central, h 0.02": central + (2e-2, 3e-4),
            "forward, h 0.02": forward + (2e-2, 3e-4),
            f"forward, h {h_div:g} (the default)": forward + (h_div, h_em)}


def _use(warp, scheme):
    warp._stencil, warp._value_and_divergence, warp.H_DIV, warp.H_EM = scheme


def spreads(seeds):
    sys.path.insert(0, "tests")
    import test_parameter_bounds as bounds
    from test_sdf_grid import _silhouette_scene
    from mitsdf.diff import warp
    from mitsdf_studies import image_derivatives as idv
    grid = _silhouette_scene(True)
    blend = bounds._scene(bounds._blend(0.26, 0.1), spp=32)
    out = {}
    for name, scheme in _schemes(warp).items():
        _use(warp, scheme)
        g = [idv.forward(grid, "s.data", idv.WEIGHTS, s) for s in range(1, seeds + 1)]
        b = [bounds._forward(blend, "s.smoothness", s) for s in range(seeds)]
        out[name] = (np.array(g), np.array(b))
    _use(warp, _LIBRARY)
    return out


def timings(runs):
    from mitsdf.diff import warp
    from mitsdf_studies import warp_trade as wt
    from mitsdf_studies.timing import timed_together
    res = 48
    w = wt._weights(res)
    plain = wt._gradient_renders(wt._scene(res), w, {})
    fns = {"plain forward": plain[0], "plain reverse": plain[1]}
    schemes = _schemes(warp)
    for name, scheme in schemes.items():
        fwd, rev = wt._gradient_renders(wt._warp_scene(res, 16, 1, 1e-2, 0.0), w, {})
        for mode, fn in (("forward", fwd), ("reverse", rev)):
            fns[f"{name} {mode}"] = (lambda fn=fn, scheme=scheme: (_use(warp, scheme), fn()))
    ms = timed_together(fns, runs)
    _use(warp, _LIBRARY)
    base = ms["plain forward"] + ms["plain reverse"]
    return {name: (ms[f"{name} forward"] + ms[f"{name} reverse"]) / base for name in schemes}


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--seeds", type=int, default=32)
    ap.add_argument("--runs", type=int, default=9)
    args = ap.parse_args(argv)
    mi.set_variant("llvm_ad_rgb")
    import mitsdf  # noqa: F401  (the plugins)
    for name, (g, b) in spreads(args.seeds).items():
        print(f"{name}: sdf_grid silhouette {g.mean():.1f} +- {g.std() / np.sqrt(len(g)):.1f} "
              f"(sd {g.std():.1f}); blend smoothness {b.mean():.2f} +- "
              f"{b.std() / np.sqrt(len(b)):.2f} (sd {b.std():.2f})")
    for name, ratio in timings(args.runs).items():
        print(f"{name}: warp at its defaults x{ratio:.2f} the plain gradient render")
    print(f"(medians of {args.runs} interleaved runs)")


if __name__ == "__main__":
    main()
