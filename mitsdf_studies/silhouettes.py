"""Silhouette derivatives of the undistorted sphere against a reference that shares no code
with mitsdf: Mitsuba's ``prb_projective`` (projective sampling of the silhouette) on its
analytic ``sphere``, and central finite differences of mitsdf's own renders.

The scene of ``distorted_derivatives`` without the distortion: a diffuse sphere (radius 0.8)
under a constant environment, depth 2, tent filter, 32x32; the derivative of sum(image * W)
with respect to the radius and the centre's x. mitsdf: ``sdf_path`` with ``warp`` (forward
mode, mean over seeds); Mitsuba: ``prb_projective`` on ``sphere`` with the same ``to_world``
moved (forward mode, mean over seeds).

    python -m mitsdf_studies.silhouettes --out docs/bench   (about 2 minutes)
"""

import statistics
import sys

import drjit as dr
import mitsuba as mi
import numpy as np

from mitsdf_studies.distorted_derivatives import RES, setting as scene, weights

RADIUS, CENTER = 0.8, (0.1, 0.05, 0.0)
KEYS = ("radius", "center.x")
FD_STEP = 2e-2


BSDF = {"type": "diffuse", "reflectance": {"type": "rgb", "value": 0.3}}


def sdf_scene(spp, **settings):
    return scene({"type": "sdf_path", "max_depth": 2, "warp": True, **settings},
                 {"type": "sdf_sphere", "radius": RADIUS, "center": list(CENTER), "bsdf": BSDF},
                 spp)


def native_scene(spp):
    # sppi 0: a convex sphere under an environment has no indirect silhouettes.
    return scene({"type": "prb_projective", "max_depth": 2, "sppi": 0},
                 {"type": "sphere", "to_world": mi.ScalarTransform4f().translate(list(CENTER))
                  .scale(RADIUS), "bsdf": BSDF}, spp)


def move_sdf(params, key, x):
    if key == "radius":
        params["s.radius"] = mi.Float(RADIUS) + x
    else:
        params["s.center"] = mi.Point3f(CENTER[0] + x, CENTER[1], CENTER[2])
    params.update()


def move_native(params, key, x):
    r = RADIUS + (x if key == "radius" else 0.0)
    c = mi.Point3f(CENTER[0] + (x if key != "radius" else 0.0), CENTER[1], CENTER[2])
    params["s.to_world"] = mi.Transform4f().translate(c).scale(mi.Vector3f(r))
    params.update()


def forward(make, move, key, seed, spp):
    sc = make(spp)
    params = mi.traverse(sc)
    theta = mi.Float(0.0)
    dr.enable_grad(theta)
    move(params, key, theta)
    image = mi.render(sc, params, seed=seed, spp=spp)
    dr.forward(theta)
    return float(np.sum(np.array(dr.grad(image), np.float64) * weights()))


def finite_difference(key, seed, spp):
    sc = scene({"type": "sdf_path", "max_depth": 2},
               {"type": "sdf_sphere", "radius": RADIUS, "center": list(CENTER), "bsdf": BSDF},
               spp)
    params = mi.traverse(sc)
    f = []
    for x in (FD_STEP, -FD_STEP):
        move_sdf(params, key, x)
        f.append(np.sum(np.array(mi.render(sc, seed=seed, spp=spp), np.float64) * weights()))
    return (f[0] - f[1]) / (2 * FD_STEP)


def _mean(values):
    err = statistics.stdev(values) / len(values) ** 0.5 if len(values) > 1 else float("nan")
    return statistics.fmean(values), err


def run(spp=512, ref_spp=1024, fd_spp=1024, seeds=(7, 8, 9, 10), tiny=False,
        progress=lambda s: None, **settings):
    if tiny:
        spp, ref_spp, fd_spp, seeds = 16, 16, 64, (7, 8)
    rows = {}
    for key in KEYS:
        warp = _mean([forward(lambda s: sdf_scene(s, **settings), move_sdf, key, seed, spp)
                      for seed in seeds])
        ref = _mean([forward(native_scene, move_native, key, seed, ref_spp) for seed in seeds])
        fd = _mean([finite_difference(key, seed, fd_spp) for seed in seeds])
        rows[key] = {"warp": warp, "prb_projective": ref, "fd": fd,
                     "error_vs_projective": (warp[0] - ref[0]) / abs(ref[0]),
                     "error_vs_fd": (warp[0] - fd[0]) / abs(fd[0])}
        progress(f"silhouettes: {key}")
    return {"res": RES, "spp": spp, "ref_spp": ref_spp, "fd_spp": fd_spp, "seeds": list(seeds),
            "settings": settings, "rows": rows}


def report(out):
    lines = ["# Silhouette derivatives of the undistorted sphere", "",
             f"Produced by `python -m mitsdf_studies.silhouettes --out DIR`: {out['res']}^2, "
             f"tent filter, depth 2, constant environment; the derivative of sum(image * W). "
             f"mitsdf: `sdf_path` with `warp` (defaults) at {out['spp']} spp; Mitsuba: "
             f"`prb_projective` on its analytic `sphere` at {out['ref_spp']} spp (no code "
             f"shared); central differences of mitsdf's renders at {out['fd_spp']} spp (h "
             f"{FD_STEP}). Means over seeds {out['seeds']}, +- their standard errors.", "",
             "| parameter | warp | prb_projective | FD | warp vs prb_projective | warp vs FD |",
             "|---|---|---|---|---|---|"]
    for key, r in out["rows"].items():
        cells = [f"{r[k][0]:.2f} +- {r[k][1]:.2f}" for k in ("warp", "prb_projective", "fd")]
        lines.append(f"| {key} | " + " | ".join(cells)
                     + f" | {100 * r['error_vs_projective']:+.2f}% | {100 * r['error_vs_fd']:+.2f}% |")
    return "\n".join(lines) + "\n"


def main():
    import argparse
    import json
    import os
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--out", help="folder for silhouettes.md and silhouettes.json")
    parser.add_argument("--tiny", action="store_true")
    args = parser.parse_args()
    mi.set_variant("llvm_ad_rgb")
    mi.logger().set_log_level(mi.LogLevel.Error)   # prb_projective's advice on sample_border
    import mitsdf
    mitsdf.register()
    out = run(spp=512, ref_spp=1024, fd_spp=1024, tiny=args.tiny,
              progress=lambda s: sys.stderr.write(s + "\n"))
    text = report(out)
    print(text)
    if args.out:
        os.makedirs(args.out, exist_ok=True)
        with open(os.path.join(args.out, "silhouettes.md"), "w") as f:
            f.write(text)
        with open(os.path.join(args.out, "silhouettes.json"), "w") as f:
            json.dump(out, f, indent=1)


if __name__ == "__main__":
    main()
