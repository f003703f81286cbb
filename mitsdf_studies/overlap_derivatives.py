"""Warp derivatives where SDF shapes' bounding boxes overlap (issue 26): fixed scenes of two
shapes, the derivative of sum(image * W) by forward mode against central differences of the
same renders (same seed on both sides), each over two seeds.

    python -m mitsdf_studies.overlap_derivatives [--spp 256] [--fd-spp 1024] [--refine 1]

Scenes (``CASES``): a sphere and a box that interpenetrate (d/d sphere radius), a torus
beside a box with overlapping boxes (d/d torus centre x), a sphere inside a torus ring, a
sphere with a box far away. ``tests/test_overlap_derivatives.py`` checks them at a smaller
size.

Measured (2026-12-24, 2 shared cores; 48x48, forward mode at 64 spp over four seeds, finite
differences at 512 spp over four, as ``tests/test_overlap_derivatives.py -s`` prints them):

| case | integrator | warp | FD | before the fix (64 spp, two seeds) |
| --- | --- | --- | --- | --- |
| interpenetrating | sdf_path | -799 | -733 | -816 / -7469 (FD about -712, two BSDFs) |
| interpenetrating | sdf_phong | -786 | -774 | |
| torus_beside_box | sdf_path | 122 | 129 | -41 / +3803 (FD 125) |
| torus_beside_box | sdf_phong | 144.6 | 149.3 | |
| sphere_in_ring | sdf_path | -975 | -973 | -979 / -974 (FD -975) |

The sdf_path rows' remaining error: the crease where the sphere enters the box (an edge of
shading under one bounce; the warp does not differentiate creases) and the first bounce's
fields starting ``mitsdf.diff.warp.NEAR`` from the shading point (torus: 106, 108, 122, 144 at
NEAR 0.01, 0.03, 0.1, 0.3).
"""

import argparse
import statistics
import sys

import mitsuba as mi

from mitsdf_studies import image_derivatives

RES = 48


def _diffuse(v):
    return {"type": "diffuse", "reflectance": {"type": "rgb", "value": v}}


# name -> (shapes, key, FD step)
CASES = {
    "interpenetrating": ({
        "a": {"type": "sdf_sphere", "radius": 0.4, "center": [0.0, 0.0, 0.0],
              "bsdf": _diffuse([0.7, 0.3, 0.2])},
        # One BSDF for both: the crease where they meet is then no edge of colour (the warp
        # differentiates silhouettes, not creases: a moving crease between two BSDFs is
        # the documented bias of ``mitsdf.diff.warp``).
        "b": {"type": "sdf_box", "center": [0.55, 0.1, 0.0], "half_extents": [0.3, 0.3, 0.3],
              "bsdf": _diffuse([0.7, 0.3, 0.2])}}, "a.radius", 2e-2),
    "torus_beside_box": ({
        "a": {"type": "sdf_torus", "major_radius": 0.45, "minor_radius": 0.15,
              "center": [-0.35, 0.0, 0.0],
              "rotate_x": 60,
              "bsdf": _diffuse([0.7, 0.3, 0.2])},
        "b": {"type": "sdf_box", "center": [0.45, 0.0, -0.3], "half_extents": [0.3, 0.45, 0.3],
              "bsdf": _diffuse([0.2, 0.4, 0.7])}}, "a.center", 2e-2),
    "sphere_in_ring": ({
        "a": {"type": "sdf_sphere", "radius": 0.3, "center": [0.0, 0.0, 0.0],
              "bsdf": _diffuse([0.7, 0.3, 0.2])},
        "b": {"type": "sdf_torus", "major_radius": 0.8, "minor_radius": 0.12,
              "rotate_x": 70,
              "bsdf": _diffuse([0.2, 0.4, 0.7])}}, "a.radius", 2e-2),
    "box_far": ({
        "a": {"type": "sdf_sphere", "radius": 0.4, "center": [-0.5, 0.0, 0.0],
              "bsdf": _diffuse([0.7, 0.3, 0.2])},
        "b": {"type": "sdf_box", "center": [0.8, 0.3, -1.0], "half_extents": [0.2, 0.2, 0.2],
              "bsdf": _diffuse([0.2, 0.4, 0.7])}}, "a.radius", 2e-2),
}


def scene(case, spp, warp=True, res=RES, integrator="sdf_path", **settings):
    T = mi.ScalarTransform4f
    shapes = {}
    for name, shape in CASES[case][0].items():
        shape = dict(shape)
        if "rotate_x" in shape:   # the cases are data, readable before a variant is set
            shape["to_world"] = T().rotate([1, 0, 0], shape.pop("rotate_x"))
        shapes[name] = shape
    integ = ({"type": "sdf_path", "max_depth": 2} if integrator == "sdf_path" else
             {"type": "sdf_phong", "ambient": {"type": "rgb", "value": 1.0},
              "shadows": "none"})
    integ.update(warp=warp, **settings)
    return mi.load_dict({
        "type": "scene", "integrator": integ, **shapes,
        "env": {"type": "constant", "radiance": {"type": "rgb", "value": 1.0}},
        "sensor": {"type": "perspective", "fov": 35,
                   "to_world": T().look_at([0.2, 0.6, 4], [0, 0, 0], [0, 1, 0]),
                   "film": {"type": "hdrfilm", "width": res, "height": res,
                            "pixel_format": "rgb", "rfilter": {"type": "gaussian"}},
                   "sampler": {"type": "independent", "sample_count": spp}}})


def finite_difference(case, seed, spp, res=RES, integrator="sdf_path"):
    """(f(+h) - f(-h)) / 2h with one seed on both sides."""
    _, key, h = CASES[case]
    return image_derivatives.finite_difference(
        scene(case, spp, warp=False, res=res, integrator=integrator), key,
        image_derivatives.weights(res), h, seed, spp)


def forward(case, seed, spp, res=RES, integrator="sdf_path", **settings):
    """Forward-mode derivative of sum(image * W) along the case's parameter."""
    return image_derivatives.forward(scene(case, spp, res=res, integrator=integrator,
                                           **settings), CASES[case][1],
                                     image_derivatives.weights(res), seed)


def run(spp=256, fd_spp=1024, seeds=(7, 8), res=RES, cases=tuple(CASES), progress=print,
        **settings):
    rows = {}
    for case in cases:
        fd = [finite_difference(case, s + 100, fd_spp, res) for s in seeds]
        ad = [forward(case, s, spp, res, **settings) for s in seeds]
        rows[case] = {"fd": fd, "warp": ad,
                      "rel_error": abs(statistics.fmean(ad) - statistics.fmean(fd)) /
                      abs(statistics.fmean(fd))}
        progress(f"{case}: warp {ad}, FD {fd}, rel error {rows[case]['rel_error']:.3f}")
    return rows


def main():
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--spp", type=int, default=256)
    ap.add_argument("--fd-spp", type=int, default=1024)
    ap.add_argument("--res", type=int, default=RES)
    ap.add_argument("--refine", type=int, default=None)
    ap.add_argument("--case", action="append")
    args = ap.parse_args()
    mi.set_variant("llvm_ad_rgb")
    import mitsdf
    mitsdf.register()
    settings = {} if args.refine is None else {"warp_refine": args.refine}
    run(args.spp, args.fd_spp, res=args.res, cases=args.case or tuple(CASES),
        progress=lambda s: print(s, flush=True), **settings)


if __name__ == "__main__":
    sys.exit(main())
