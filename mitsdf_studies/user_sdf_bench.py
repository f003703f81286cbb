"""register_sdf study: the built-in box against the same box registered through
``mitsdf.register_sdf`` (frame times, interleaved, one process), and the Mandelbulb's
Lipschitz factor against the holes it leaves.

    python -m mitsdf_studies.user_sdf_bench --out docs/bench        # writes user_sdf.md

Holes: camera rays at the Mandelbulb, traced with the shape's factor times the tracer's
``lipschitz_scale`` s (effective L = 2 s) against a reference run of L = 32 and 32768 steps; a
hole is a ray the reference hits that the run misses or hits more than 1e-2 t farther (it
stepped through the surface). The reference is checked against L = 64.
"""

import argparse
import os
import sys

import mitsuba as mi

mi.set_variant("llvm_ad_rgb")
import numpy as np  # noqa: E402

import mitsdf  # noqa: E402
from mitsdf import fractals, intersections, parameterisations, primitives  # noqa: E402
from mitsdf.plugins.sdf_shape import by_name  # noqa: E402
from mitsdf_studies.rays import hits_and_steps  # noqa: E402
from mitsdf_studies.timing import render, timed_together  # noqa: E402

T = mi.ScalarTransform4f


def register_box():
    """The built-in box's definition, through the public API."""
    if "user_box" not in mitsdf.user_sdf.registered():
        mitsdf.register_sdf("user_box", primitives.box, params={"half_extents": [1.0, 1.0, 1.0]},
                            bounds=lambda v: ([-x for x in v["half_extents"]], v["half_extents"]),
                            exact=by_name(intersections.box), uv=parameterisations.box)


def box_scene(kind, res):
    return mi.load_dict({
        "type": "scene",
        "sensor": {"type": "perspective", "fov": 40,
                   "to_world": T().look_at(origin=[2.5, 2.0, -4.0], target=[0, 0, 0],
                                           up=[0, 1, 0]),
                   "film": {"type": "hdrfilm", "width": res, "height": res,
                            "rfilter": {"type": "box"}}},
        "light": {"type": "directional", "direction": [-0.5, -1, 0.7]},
        "box": {"type": kind, "half_extents": [1.0, 0.6, 0.8],
                "to_world": T().rotate([0, 1, 0], 20)}})


def box_ratio(res, runs):
    register_box()
    rows = []
    for closed in (True, False):
        integ = mi.load_dict({"type": "sdf_phong", "shadows": "hard", "closed_form": closed})
        scenes = {k: box_scene(k, res) for k in ("sdf_box", "user_box")}
        images = {k: render(s, integ) for k, s in scenes.items()}
        same = float(np.abs(images["sdf_box"] - images["user_box"]).max())
        ms = timed_together({k: (lambda s=s: render(s, integ)) for k, s in scenes.items()}, runs)
        rows.append((closed, ms["sdf_box"], ms["user_box"], same))
    return rows


def bulb_rays(res):
    """Pinhole camera rays (res x res) at the bulb from a distance of 3.2."""
    o = np.array([0.0, 1.2, -3.0])
    fwd = -o / np.linalg.norm(o)
    right = np.cross([0.0, 1.0, 0.0], fwd)
    right /= np.linalg.norm(right)
    up = np.cross(fwd, right)
    s = np.tan(np.radians(20.0))
    u, v = np.meshgrid(np.linspace(-s, s, res), np.linspace(-s, s, res))
    d = fwd + u.reshape(-1, 1) * right + v.reshape(-1, 1) * up
    d /= np.linalg.norm(d, axis=1, keepdims=True)
    return np.broadcast_to(o, d.shape).copy(), d


def bulb_holes(res, scales, ref_scale=16.0):
    """Holes and extra hits of runs at ``scales`` (tracer lipschitz_scale) against the
    reference at ``ref_scale``; the reference's own against twice its scale."""
    scene = mi.load_dict({"type": "scene", "b": {"type": "sdf_mandelbulb"}})
    o, d = bulb_rays(res)

    def run(scale, steps=1024):
        t, _, n = hits_and_steps(scene, o, d, lipschitz_scale=scale, max_steps=steps)
        return t, n

    t_ref, _ = run(ref_scale, 32768)
    hit = np.isfinite(t_ref)

    def holes(t):
        with np.errstate(invalid="ignore"):
            bad = hit & (~np.isfinite(t) | (t > t_ref * (1 + 1e-2)))
        return int(bad.sum()), int((~hit & np.isfinite(t)).sum())

    check = holes(run(2 * ref_scale, 65536)[0])
    rows = []
    for s in scales:
        t, n = run(s)
        rows.append((s, *holes(t), float(np.mean(n))))
    return int(hit.sum()), check, rows


def write(out, res, runs, bulb_res):
    box = box_ratio(res, runs)
    measured = mitsdf.estimate_lipschitz(fractals.mandelbulb, {"power": 8.0, "iterations": 8},
                                         ([-1.2] * 3, [1.2] * 3))
    scales = (0.5, 0.75, 1.0, 1.5, 2.0)
    n_hit, check, rows = bulb_holes(bulb_res, scales)
    lines = ["# register_sdf: a user's distance function against the built-in primitive", "",
             f"`python -m mitsdf_studies.user_sdf_bench --out docs/bench` (llvm_ad_rgb, "
             f"{os.cpu_count()} cores, one process).", "",
             "## The built-in box and the same box through `register_sdf`", "",
             f"`sdf_box` against `user_box` = `register_sdf(\"user_box\", primitives.box, ...)` "
             f"with the same bounds, closed form and uv; one box, `sdf_phong` with hard shadows, "
             f"{res}x{res}, 1 spp; medians of {runs} interleaved frames after a warm-up.", "",
             "| closed form | sdf_box ms | user_box ms | ratio | max abs pixel difference |",
             "| --- | --- | --- | --- | --- |"]
    for closed, a, b, same in box:
        lines.append(f"| {'on' if closed else 'off (sphere-traced)'} | {a:.2f} | {b:.2f} | "
                     f"{b / a:.3f} | {same:.1e} |")
    lines += ["", "Target: ratio <= 1.1 (the kernels are the same; the ratio is timing noise).",
              "", "## The Mandelbulb's Lipschitz factor and its holes", "",
              f"`sdf_mandelbulb` (power 8, 8 iterations) declares L = "
              f"{fractals.MANDELBULB_LIPSCHITZ}; the largest |grad| that `estimate_lipschitz` "
              f"finds in its bounds is {measured:.3g} (next to the set; the estimator is not a "
              f"bound there, so `register_sdf` is told `check_lipschitz=False`).", "",
              f"{bulb_res}x{bulb_res} camera rays (fov 40 from distance 3.2), {n_hit} hit in the "
              f"reference (L = {2 * 16:g}, 32768 steps); the reference itself against L = "
              f"{4 * 16:g}: {check[0]} holes ({check[0] / n_hit:.1%}), {check[1]} extra hits. The "
              f"reference does not converge: it differs from a run with half its steps on more "
              f"rays than the runs below differ from it, so these hole rates are bounded by "
              f"its own error and no factor is shown safe by them.", "",
              "| effective L | holes | hole rate | extra hits | mean steps |",
              "| --- | --- | --- | --- | --- |"]
    for s, bad, extra, steps in rows:
        L = fractals.MANDELBULB_LIPSCHITZ * s
        lines.append(f"| {L:g} | {bad} | {bad / n_hit:.3%} | {extra} | {steps:.1f} |")
    lines += ["", "A hole: a ray the reference hits that the run misses or hits more than 1e-2 t "
              "farther (it stepped through a part of the surface); an extra hit: a ray the "
              "reference misses. Mean steps are the cost (per ray, at 1024 steps at most). "
              "Times are left out: `mitsdf.ray_intersect` on NumPy-made rays compiles its "
              "kernels anew at each call here (seen for the built-in shapes too).", ""]
    os.makedirs(out, exist_ok=True)
    path = os.path.join(out, "user_sdf.md")
    with open(path, "w") as f:
        f.write("\n".join(lines))
    return path


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--out", required=True, help="folder to write user_sdf.md into")
    ap.add_argument("--res", type=int, default=512)
    ap.add_argument("--runs", type=int, default=15)
    ap.add_argument("--bulb-res", type=int, default=256)
    args = ap.parse_args(argv)
    sys.stderr.write(f"wrote {write(args.out, args.res, args.runs, args.bulb_res)}\n")


if __name__ == "__main__":
    main()
