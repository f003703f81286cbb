"""sdf_grid against Mitsuba's own sdfgrid: the same data, the same scene, in one process.

A 64^3 grid of the distance to a sphere of radius 0.35 (unit-cube units) centred in the cube,
sampled at the vertices, placed by ``to_world`` = translate(-1, -1, -1) scale(2) (radius 0.7),
diffuse grey, under a constant environment and a point light, 256x256, ``--spp`` samples per
pixel (4), max_depth 3: mitsdf's ``sdf_grid`` rendered by ``sdf_path``, the same data as
Mitsuba's ``sdfgrid`` (``grid`` = mi.TensorXf of shape (64, 64, 64, 1)) rendered by Mitsuba's
``path``. Each render is timed to ``dr.sync_thread`` after one warm-up render each (compiling),
interleaved, medians of ``--runs`` (5); the mean absolute difference of the two images is
printed too.

    .venv/bin/python -m mitsdf_studies.grid_bench [--res 64] [--size 256] [--spp 4] [--runs 5]

Measured on this machine (2 cores shared with other work, llvm_ad_rgb, 2026-12-27, the
defaults): sdf_path on sdf_grid 221 ms, path on sdfgrid 342 ms: ratio 0.65 (sdf_grid 1.5x
faster); mean abs image difference 1.5e-4 (mean pixel 0.45).
"""

import argparse
import statistics
import time

import numpy as np


def sphere_grid(res, radius=0.35):
    x = np.linspace(0.0, 1.0, res)
    z, y, xx = np.meshgrid(x, x, x, indexing="ij")
    return (np.sqrt((xx - 0.5) ** 2 + (y - 0.5) ** 2 + (z - 0.5) ** 2) - radius).astype(
        np.float32)


def scene_dict(mi, shape, integrator, size, spp):
    T = mi.ScalarTransform4f
    return {
        "type": "scene",
        "integrator": {"type": integrator, "max_depth": 3},
        "shape": shape,
        "env": {"type": "constant", "radiance": {"type": "rgb", "value": 0.5}},
        "light": {"type": "point", "position": [2.0, 3.0, 2.0],
                  "intensity": {"type": "rgb", "value": 10.0}},
        "sensor": {"type": "perspective", "fov": 40,
                   "to_world": T().look_at([0.0, 0.5, 3.5], [0, 0, 0], [0, 1, 0]),
                   "film": {"type": "hdrfilm", "width": size, "height": size,
                            "pixel_format": "rgb"},
                   "sampler": {"type": "independent", "sample_count": spp}},
    }


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--res", type=int, default=64)
    ap.add_argument("--size", type=int, default=256)
    ap.add_argument("--spp", type=int, default=4)
    ap.add_argument("--runs", type=int, default=5)
    args = ap.parse_args(argv)

    import drjit as dr
    import mitsuba as mi
    mi.set_variant("llvm_ad_rgb")
    import mitsdf  # noqa: F401  (registers sdf_grid and sdf_path)

    data = sphere_grid(args.res)
    T = mi.ScalarTransform4f
    to_world = T().translate([-1.0, -1.0, -1.0]).scale(2.0)
    bsdf = {"type": "diffuse", "reflectance": {"type": "rgb", "value": 0.5}}
    ours = mi.load_dict(scene_dict(mi, {"type": "sdf_grid", "data": mi.TensorXf(data),
                                        "to_world": to_world, "bsdf": bsdf},
                                   "sdf_path", args.size, args.spp))
    theirs = mi.load_dict(scene_dict(mi, {"type": "sdfgrid", "grid": mi.TensorXf(data[..., None]),
                                          "to_world": to_world, "bsdf": bsdf},
                                     "path", args.size, args.spp))

    def render(scene):
        t0 = time.perf_counter()
        img = mi.render(scene, seed=1)
        dr.eval(img)
        dr.sync_thread()
        return time.perf_counter() - t0, np.array(img)

    images = {}
    for name, scene in (("sdf_grid", ours), ("sdfgrid", theirs)):
        _, images[name] = render(scene)     # warm-up: compiles
    times = {"sdf_grid": [], "sdfgrid": []}
    for _ in range(args.runs):
        for name, scene in (("sdf_grid", ours), ("sdfgrid", theirs)):
            t, images[name] = render(scene)
            times[name].append(t)
    med = {k: statistics.median(v) for k, v in times.items()}
    diff = float(np.abs(images["sdf_grid"] - images["sdfgrid"]).mean())
    print(f"{args.res}^3 grid, {args.size}x{args.size}, {args.spp} spp, medians of {args.runs} "
          f"interleaved")
    print(f"  sdf_path on sdf_grid: {med['sdf_grid'] * 1e3:.1f} ms")
    print(f"  path on sdfgrid:      {med['sdfgrid'] * 1e3:.1f} ms")
    print(f"  ratio sdf_grid / sdfgrid: {med['sdf_grid'] / med['sdfgrid']:.2f}")
    print(f"  mean abs image difference {diff:.2e} (mean pixel {images['sdfgrid'].mean():.3f})")
    return med


if __name__ == "__main__":
    main()
