"""A 3-view inverse problem where two SDF shapes' boxes overlap (issue 26): a box's half
extent and a torus' centre, recovered from three images of the pair by ``sdf_path`` with
``warp`` and ``mi.ad.Adam``. The images' loss is the mean squared difference to targets
rendered at the true values with other seeds.

    python -m mitsdf_studies.three_views [--res 48] [--spp 8] [--iterations 60]

Issue 26 measured, before the fix of the warp's fields with overlapping boxes, the loss
rising and the errors ending at 0.10 and 0.30 (48x48, 8 spp); ``tests/test_inverse.py``
runs it small.
"""

import argparse
import time

import drjit as dr
import mitsuba as mi

TRUE = {"box.half_extents": 0.32, "torus.center": 0.05}   # x of the torus' centre
START = {"box.half_extents": 0.22, "torus.center": -0.12}
VIEWS = ([0.0, 0.4, 4.0], [3.0, 1.0, 2.5], [-2.5, 2.0, 2.8])


def scene(values, res, spp):
    T = mi.ScalarTransform4f
    grey = {"type": "diffuse", "reflectance": {"type": "rgb", "value": 0.6}}
    d = {"type": "scene", "integrator": {"type": "sdf_path", "max_depth": 2, "warp": True},
         "box": {"type": "sdf_box", "center": [0.35, 0.0, 0.0],
                 "half_extents": [values["box.half_extents"]] * 3, "round": 0.03,
                 "bsdf": grey},
         "torus": {"type": "sdf_torus", "major_radius": 0.4, "minor_radius": 0.12,
                   "center": [values["torus.center"] - 0.3, 0.0, 0.1],
                   "to_world": T().rotate([1, 0, 0], 60), "bsdf": grey},
         "env": {"type": "constant", "radiance": {"type": "rgb", "value": 1.0}}}
    for i, origin in enumerate(VIEWS):
        d[f"view{i}"] = {"type": "perspective", "fov": 35,
                         "to_world": T().look_at(origin, [0, 0, 0], [0, 1, 0]),
                         "film": {"type": "hdrfilm", "width": res, "height": res,
                                  "pixel_format": "rgb", "rfilter": {"type": "gaussian"}},
                         "sampler": {"type": "independent", "sample_count": spp}}
    return mi.load_dict(d)


def _set(params, opt, key):
    if key == "torus.center":
        c = params[key]
        params[key] = mi.Point3f(opt[key] - 0.3, c.y, c.z)
    else:
        params[key] = mi.Vector3f(opt[key], opt[key], opt[key])


def run(res=48, spp=8, iterations=60, lr=0.01, log=print):
    """The errors of both parameters after each iteration, the losses, and the time."""
    target_scene = scene(TRUE, res, spp * 4)
    targets = [mi.render(target_scene, sensor=i, seed=1000 + i) for i in range(len(VIEWS))]
    sc = scene(START, res, spp)
    params = mi.traverse(sc)
    opt = mi.ad.Adam(lr=lr)
    for k, v in START.items():
        opt[k] = mi.Float(v)
    errors, losses = [], []
    t0 = time.perf_counter()
    for it in range(iterations):
        for k in START:
            _set(params, opt, k)
        params.update()
        total = 0.0
        for i in range(len(VIEWS)):
            image = mi.render(sc, params, sensor=i, seed=it * len(VIEWS) + i)
            loss = dr.mean(dr.square(image - targets[i]), axis=None)
            dr.backward(loss)
            total += float(loss.array[0])
        opt.step()
        opt["box.half_extents"] = dr.maximum(opt["box.half_extents"], 0.05)
        errors.append({k: abs(float(opt[k][0]) - TRUE[k]) for k in TRUE})
        losses.append(total)
        log(f"{it}: loss {total:.5f}, errors {errors[-1]}")
    return {"errors": errors, "losses": losses, "seconds": time.perf_counter() - t0}


def main():
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--res", type=int, default=48)
    ap.add_argument("--spp", type=int, default=8)
    ap.add_argument("--iterations", type=int, default=60)
    args = ap.parse_args()
    mi.set_variant("llvm_ad_rgb")
    import mitsdf
    mitsdf.register()
    r = run(args.res, args.spp, args.iterations)
    print(f"final errors {r['errors'][-1]} in {r['seconds']:.1f} s")


if __name__ == "__main__":
    main()
