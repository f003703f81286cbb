"""Inverse rendering of SDF shape parameters (issue 9).

    .venv/bin/python scripts/inverse.py [--out docs/inverse] [--iterations N] [--res R]
                                        [--case silhouette|distortion|torus|all]

From a target image rendered with hidden parameter values, ``mi.ad.Adam`` recovers

(a) ``silhouette``: the ``radius`` and the centre's x and y of a flat-shaded ``sdf_sphere``
    (``sdf_phong``, ambient light only: one colour) on a black background, where the image
    changes only at the silhouette. ``sdf_phong`` has ``warp`` on (silhouette derivatives,
    ``mitsdf.diff.warp``), the film a gaussian filter, the sampler 4 jittered samples per pixel
    with a new seed at each iteration, and Adam's step shrinking linearly to a tenth over
    the run (the gradients are noisy). Under a perspective camera a sphere's silhouette is a
    circle whose size depends on radius / distance only, so the depth cannot be told from
    the radius: the centre's z is kept at its target value (x and y are scalars registered
    in Adam, the centre rebuilt from them, attached, before every render);
(b) ``distortion``: ``distort_alpha`` and ``distort_beta`` of a distorted ``sdf_sphere``,
    shaded by ``sdf_phong`` (shadows none) under a directional key light and a point fill
    light, so that the surface's normals (what the distortion changes) show in the shading;
(c) ``torus``: an ``sdf_torus``'s ``major_radius`` and ``minor_radius``, and its tilt (a
    rotation about x, in degrees). Dr.Jit's optimisers refuse to register a ``to_world``
    transform, so the tilt is a scalar registered in Adam and ``to_world`` is rebuilt from it,
    attached, before every render (``--no-tilt`` keeps it fixed at its target). Only this one
    angle is recovered, not a general orientation.

Starts: radius 0.6, centre (-0.15, 0.12) for a target radius 0.8, centre (0.2, -0.1);
alpha 5.0, beta 0.15 for a target alpha 6, beta 0.25 (alpha 17% and beta 40% off);
R 0.85, r 0.4, tilt 48 degrees for a target R 1, r 0.3, tilt 60 (15%, 33%, 20% off). The
distortion's basin is wider than that start: at 64x64 and 120 iterations, starts at alpha 3,
4, 4.5, 7 and 8 (beta 0.1 or 0.15) all converged to within 0.2% in alpha and 0.8% in beta.

The loss is the mean squared image difference summed over an image pyramid (the full image
and three 2x2-box-downsampled levels), meant to widen the basin; for the distortion starts
above, the plain full-resolution MSE (``levels=0``) converged as well (alpha 3 and 8 tried).
Every render is deterministic
(stratified sampler without jitter, one sample at each pixel centre), so the loss curves are
noise free.

Cases (b) and (c) are driven by the shading inside the silhouette (interior derivatives:
hits attached by implicit differentiation), with a box filter and one deterministic sample
per pixel, so their loss curves are noise free; case (a) is driven by the silhouette alone.

Radii must stay > 0 (the plugin refuses others): after each ``opt.step()`` the optimiser's
copies of the radii are clamped to >= 1e-3 (Adam's state is kept) before ``params.update``;
likewise beta is kept >= 0 and alpha >= 0.1.

Per case it writes to ``--out``: CASE_loss.png (loss curve, log scale), CASE_strip.png
(start | target | result, and the |result - target| difference), CASE.json (the settings,
the per-iteration parameter values and losses, final values, relative errors, runtime), and
prints the final values with their relative errors.
"""

import argparse
import json
import os
import sys
import time

import drjit as dr
import mitsuba as mi
import numpy as np

mi.set_variant("llvm_ad_rgb")
import mitsdf  # noqa: E402,F401  (registers the plugins)

T = mi.ScalarTransform4f

# name -> shape dict builder, target / start values, Adam learning rates, lower bounds (kept
# inside the optimiser's state), default iterations. Values named in "derived" are not shape
# parameters: they are scalars registered in Adam from which a shape parameter is rebuilt,
# attached, before every render ("tilt", degrees about x, gives to_world; "center_x" and
# "center_y" give center). "look" picks the integrator, film filter and sampler.
PHONG_LIT = {"type": "sdf_phong", "shadows": "none", "ambient": [0.03, 0.03, 0.03]}
FLAT = {"type": "sdf_phong", "shadows": "none", "ambient": [1.0, 1.0, 1.0], "warp": True}
LOOKS = {
    "lit": dict(integrator=PHONG_LIT, lights=True, rfilter={"type": "box"},
                sampler={"type": "stratified", "sample_count": 1, "jitter": False},
                reference_spp=1),
    "flat": dict(integrator=FLAT, lights=False, rfilter={"type": "gaussian"},
                 sampler={"type": "independent", "sample_count": 4}, reference_spp=64),
}
SILHOUETTE_Z = 0.0
CASES = {
    "silhouette": dict(
        look="flat",
        shape=lambda v: {"type": "sdf_sphere", "radius": v["radius"],
                         "center": [v["center_x"], v["center_y"], SILHOUETTE_Z],
                         "bsdf": {"type": "diffuse", "reflectance": {"type": "rgb",
                                                                     "value": [0.9, 0.7, 0.3]}}},
        derived={"s.center": lambda o: mi.Point3f(o["center_x"], o["center_y"], SILHOUETTE_Z)},
        target={"radius": 0.8, "center_x": 0.2, "center_y": -0.1},
        start={"radius": 0.6, "center_x": -0.15, "center_y": 0.12},
        lr={"radius": 0.01, "center_x": 0.01, "center_y": 0.01},
        lower={"radius": 1e-3, "center_x": -10.0, "center_y": -10.0},
        decay=True, iterations=100),
    "distortion": dict(
        shape=lambda v: {"type": "sdf_sphere", "radius": 1.0,
                         "distort_alpha": v["distort_alpha"], "distort_beta": v["distort_beta"],
                         "bsdf": {"type": "diffuse", "reflectance": {"type": "rgb",
                                                                     "value": [0.8, 0.6, 0.4]}}},
        target={"distort_alpha": 6.0, "distort_beta": 0.25},
        start={"distort_alpha": 5.0, "distort_beta": 0.15},
        lr={"distort_alpha": 0.05, "distort_beta": 0.01},
        lower={"distort_alpha": 0.1, "distort_beta": 0.0},
        iterations=100),
    "torus": dict(
        derived={"s.to_world": lambda o: tilt_transform(o["tilt"])},
        shape=lambda v: {"type": "sdf_torus", "major_radius": v["major_radius"],
                         "minor_radius": v["minor_radius"],
                         "to_world": T().rotate([1, 0, 0], v.get("tilt", 60.0)),
                         "bsdf": {"type": "diffuse", "reflectance": {"type": "rgb",
                                                                     "value": [0.4, 0.6, 0.8]}}},
        target={"major_radius": 1.0, "minor_radius": 0.3, "tilt": 60.0},
        start={"major_radius": 0.85, "minor_radius": 0.4, "tilt": 48.0},
        lr={"major_radius": 0.01, "minor_radius": 0.01, "tilt": 0.5},
        lower={"major_radius": 1e-3, "minor_radius": 1e-3, "tilt": -180.0},
        iterations=100),
}


def tilt_transform(angle):
    return mi.Transform4f().rotate([1, 0, 0], angle)


def make_scene(case, values, res):
    look = LOOKS[CASES[case].get("look", "lit")]
    scene = {
        "type": "scene", "integrator": look["integrator"], "s": CASES[case]["shape"](values),
        "sensor": {"type": "perspective", "fov": 40,
                   "to_world": T().look_at([0, 0, 4.2], [0, 0, 0], [0, 1, 0]),
                   "film": {"type": "hdrfilm", "width": res, "height": res,
                            "pixel_format": "rgb", "rfilter": look["rfilter"]},
                   "sampler": look["sampler"]}}
    if look["lights"]:
        scene["key"] = {"type": "directional", "direction": [-0.6, -0.5, -1.0],
                        "irradiance": 2.5}
        scene["fill"] = {"type": "point", "position": [2.0, 1.5, 3.0], "intensity": 4.0}
    return mi.load_dict(scene)


def pyramid_loss(image, target, levels):
    """Sum over pyramid levels of the mean squared difference (2x2 box downsampling)."""
    loss = dr.mean(dr.square(image - target), axis=None)
    a, b = image, target
    for _ in range(levels):
        h, w, c = a.shape
        if h % 2 or w % 2 or h < 4:
            break
        shape = (h // 2, 2, w // 2, 2, c)
        a = dr.mean(dr.mean(dr.reshape(mi.TensorXf, a, shape), axis=3), axis=1)
        b = dr.mean(dr.mean(dr.reshape(mi.TensorXf, b, shape), axis=3), axis=1)
        loss = loss + dr.mean(dr.square(a - b), axis=None)
    return loss


def optimise(case, res, iterations, levels=3, tilt=True, log=print):
    """Runs one case; returns a dict with the trajectories, images and final values.
    ``tilt=False`` fixes the torus's tilt at its target (only the radii are recovered)."""
    spec = dict(CASES[case])
    derived = dict(spec.get("derived", {}))
    if not tilt and "tilt" in spec["target"]:  # the shape builder's default tilt: the target's
        spec = {k: {n: x for n, x in v.items() if n != "tilt"} if isinstance(v, dict) else v
                for k, v in spec.items()}
        derived.pop("s.to_world")
    keys = list(spec["target"])
    scalars = {k for k in keys if "s." + k not in mi.traverse(make_scene(case, spec["start"],
                                                                         8)).keys()}
    name = {k: k if k in scalars else "s." + k for k in keys}
    ref_spp = LOOKS[spec.get("look", "lit")]["reference_spp"]  # target, start and result
    t0 = time.time()
    target = mi.render(make_scene(case, spec["target"], res), seed=0, spp=ref_spp)
    dr.eval(target)
    scene = make_scene(case, spec["start"], res)
    start_image = np.array(mi.render(scene, seed=0, spp=ref_spp))
    params = mi.traverse(scene)
    opt = mi.ad.Adam(lr=1.0)
    for k in keys:
        opt[name[k]] = mi.Float(spec["start"][k]) if k in scalars else params[name[k]]
        opt.set_learning_rate({name[k]: spec["lr"][k]})

    def update():
        for key, make in derived.items():
            params[key] = make(opt)
        params.update(opt)

    update()
    traj = {k: [float(spec["start"][k])] for k in keys}
    losses = []
    for it in range(iterations):
        image = mi.render(scene, params, seed=it + 1)
        loss = pyramid_loss(image, target, levels)
        dr.backward(loss)
        losses.append(float(loss.array[0]))
        opt.step()
        if spec.get("decay"):  # noisy gradients: the step shrinks to a tenth, linearly
            scale = 1.0 - 0.9 * (it + 1) / iterations
            opt.set_learning_rate({name[k]: spec["lr"][k] * scale for k in keys})
        for k in keys:  # keep values valid (radii > 0) inside the optimiser's state
            opt[name[k]] = dr.maximum(opt[name[k]], spec["lower"][k])
        update()
        for k in keys:
            traj[k].append(float(opt[name[k]][0]))
        if it % 10 == 0 or it == iterations - 1:
            log(f"[{case}] it {it:3d} loss {losses[-1]:.3e} " +
                " ".join(f"{k}={traj[k][-1]:.4f}" for k in keys))
    with dr.suspend_grad():
        final_image = mi.render(scene, seed=0, spp=ref_spp)
    losses.append(float(pyramid_loss(final_image, target, levels).array[0]))
    runtime = time.time() - t0
    final = {k: traj[k][-1] for k in keys}
    rel = {k: abs(final[k] - spec["target"][k]) / abs(spec["target"][k]) for k in keys}
    start_rel = {k: abs(spec["start"][k] - spec["target"][k]) / abs(spec["target"][k])
                 for k in keys}
    return dict(case=case, res=res, iterations=iterations, pyramid_levels=levels,
                target=spec["target"], start=spec["start"], learning_rates=spec["lr"],
                start_relative_error=start_rel, final=final, relative_error=rel,
                trajectories=traj, loss=losses, runtime_s=runtime,
                images=(start_image, np.array(target), np.array(final_image)))


def write_outputs(result, out):
    import matplotlib
    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    case = result["case"]
    os.makedirs(out, exist_ok=True)
    keys = list(result["target"])

    fig, axes = plt.subplots(1, 1 + len(keys), figsize=(4.2 * (1 + len(keys)), 3.4))
    axes[0].semilogy(result["loss"])
    axes[0].set_xlabel("iteration")
    axes[0].set_title(f"{case}: pyramid MSE loss")
    for ax, k in zip(axes[1:], keys):
        ax.plot(result["trajectories"][k], label="Adam")
        ax.axhline(result["target"][k], color="k", ls="--", lw=1, label="target")
        ax.set_xlabel("iteration")
        ax.set_title(k)
        ax.legend()
    fig.tight_layout()
    fig.savefig(os.path.join(out, f"{case}_loss.png"), dpi=100)
    plt.close(fig)

    start, target, final = (np.clip(im, 0, None) ** (1 / 2.2) for im in result["images"])
    diff = np.abs(result["images"][2] - result["images"][1]).mean(axis=2)
    fig, axes = plt.subplots(1, 4, figsize=(13, 3.6))
    short = {"distort_alpha": "alpha", "distort_beta": "beta", "major_radius": "R",
             "minor_radius": "r", "tilt": "tilt", "radius": "r", "center_x": "x",
             "center_y": "y"}
    fmt = lambda v: ", ".join(f"{short.get(k, k)} {v[k]:.3f}" for k in keys)  # noqa: E731
    for ax, im, title in zip(axes, (start, target, final),
                             (f"start ({fmt(result['start'])})",
                              f"target ({fmt(result['target'])})",
                              f"result ({fmt(result['final'])})")):
        ax.imshow(np.clip(im, 0, 1))
        ax.set_title(title, fontsize=9)
        ax.axis("off")
    m = axes[3].imshow(diff, cmap="magma")
    axes[3].set_title("|result - target|", fontsize=9)
    axes[3].axis("off")
    fig.colorbar(m, ax=axes[3], fraction=0.046)
    fig.tight_layout()
    fig.savefig(os.path.join(out, f"{case}_strip.png"), dpi=100)
    plt.close(fig)

    data = {k: v for k, v in result.items() if k != "images"}
    with open(os.path.join(out, f"{case}.json"), "w") as f:
        json.dump(data, f, indent=1)


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--out", default="docs/inverse")
    ap.add_argument("--iterations", type=int, default=None,
                    help="Adam iterations per case (default: the case's own)")
    ap.add_argument("--res", type=int, default=128)
    ap.add_argument("--case", choices=[*CASES, "all"], default="all")
    ap.add_argument("--no-tilt", action="store_true",
                    help="torus: keep the tilt fixed at its target, recover the radii only")
    args = ap.parse_args(argv)
    cases = list(CASES) if args.case == "all" else [args.case]
    for case in cases:
        n = args.iterations or CASES[case]["iterations"]
        result = optimise(case, args.res, n, tilt=not args.no_tilt)
        write_outputs(result, args.out)
        print(f"{case}: {n} iterations at {args.res}x{args.res}, {result['runtime_s']:.1f} s")
        for k in result["target"]:
            print(f"  {k}: start {result['start'][k]:.4f} target {result['target'][k]:.4f} "
                  f"final {result['final'][k]:.4f} relative error "
                  f"{100 * result['relative_error'][k]:.2f}%")
    return 0


if __name__ == "__main__":
    sys.exit(main())
