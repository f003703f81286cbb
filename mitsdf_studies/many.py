"""Many shapes: frame time and first-render time against the number of shapes, SDF spheres
(every fourth distorted) on an SDF floor against the same grid of Mitsuba's analytic spheres on
a rectangle, through the same integrator (``sdf_phong``, no shadows), 256x256, 1 spp.

    python -m mitsdf_studies.many --out DIR [--counts 1,16,64,256,1024,4096]

writes DIR/many.json and DIR/many.png (log-log). ``mitsdf bench`` runs it as one of its parts.
"""

import argparse
import gc
import json
import os
import statistics
import sys
import time

import drjit as dr
import mitsuba as mi
import numpy as np

T = mi.ScalarTransform4f
COUNTS = (1, 4, 16, 64, 256, 1024, 4096)


def grid(n, sdf, res=256, integrator=None, native_floor=None):
    """n spheres on a square grid over [-4, 4]^2, radius shrinking with the grid spacing; the
    floor an SDF plane for SDF spheres (``native_floor`` None or false), else a rectangle."""
    k = int(np.ceil(np.sqrt(n)))
    d = {"type": "scene", "integrator": integrator or {"type": "sdf_phong", "shadows": "none"},
         "sensor": {"type": "perspective", "fov": 45,
                    "to_world": T().look_at([0, 6, -9], [0, 0, 0], [0, 1, 0]),
                    "film": {"type": "hdrfilm", "width": res, "height": res}},
         "sun": {"type": "directional", "direction": [0.3, -1, 0.4]}}
    r = 4.0 / k * 0.8
    for i in range(n):
        x = (i % k) / max(k - 1, 1) * 8 - 4
        z = (i // k) / max(k - 1, 1) * 8 - 4
        e = {"type": "sdf_sphere" if sdf else "sphere", "center": [x, r, z], "radius": r}
        if sdf and i % 4 == 1:
            e.update(distort_alpha=6.0 / r, distort_beta=0.03 * r)
        d[f"s{i:04d}"] = e
    native_floor = (not sdf) if native_floor is None else native_floor
    d["floor"] = ({"type": "rectangle", "to_world": T().rotate([1, 0, 0], -90).scale(50)}
                  if native_floor else {"type": "sdf_plane"})
    return d


def frame(scene):
    dr.eval(mi.render(scene, spp=1))
    dr.sync_thread()


def measure(n, sdf, runs, res=256, integrator=None, native_floor=None):
    t0 = time.perf_counter()
    scene = mi.load_dict(grid(n, sdf, res, integrator, native_floor), parallel=False)  # run()
    load = time.perf_counter() - t0
    t0 = time.perf_counter()
    frame(scene)
    first = time.perf_counter() - t0
    # The second render may compile once more (mitsdf.shapes.shape_table); _median_frame warms up.
    return {"n": n, "load_s": load, "first_s": first, "ms": _median_frame(scene, runs)}, scene


def other_scenes_cost(runs, res=256):
    """A 1-sphere scene's frame time alone, while a 256-sphere scene is loaded too, and after
    that one is deleted; for SDF spheres through ``sdf_phong`` and ``sdf_path``, on an SDF or
    a native floor, and, as the reference, Mitsuba's analytic ones through ``sdf_phong`` (Mitsuba's calls of BSDFs and
    shapes go through every instance alive in the process: ``mitsdf.trace.dispatch``)."""
    out = {}
    for kind, sdf, integrator, floor in (
            ("sdf", True, None, False), ("sdf_path", True, {"type": "sdf_path"}, False),
            ("sdf on a native floor", True, None, True), ("analytic", False, None, True)):
        alone, one = measure(1, sdf, runs, res, integrator, floor)
        many = mi.load_dict(grid(256, sdf, res), parallel=False)
        frame(many)
        beside = _median_frame(one, runs)
        del many
        gc.collect()
        out[kind] = {"alone_ms": alone["ms"], "beside_256_ms": beside,
                     "after_delete_ms": _median_frame(one, runs)}
    return out


def _median_frame(scene, runs):
    frame(scene)
    frame(scene)
    times = []
    for _ in range(runs):
        t0 = time.perf_counter()
        frame(scene)
        times.append((time.perf_counter() - t0) * 1e3)
    return statistics.median(times)


def run(counts=COUNTS, runs=5, res=256, progress=None):
    # A thread that waits (kernel history waits on every launch; a shape's constructor waits
    # for pending kernels) runs other tasks meanwhile: the loader's parallel instantiation of
    # hundreds of Python shapes can then nest on one thread's stack (measured: a RecursionError
    # near 200 shapes after other renders). The study loads serially and without the history.
    history = dr.flag(dr.JitFlag.KernelHistory)
    dr.set_flag(dr.JitFlag.KernelHistory, False)
    try:
        return _run(counts, runs, res, progress)
    finally:
        dr.set_flag(dr.JitFlag.KernelHistory, history)


def _run(counts, runs, res, progress):
    rows = {"sdf": [], "analytic": []}
    for n in counts:
        for kind in ("analytic", "sdf"):
            row, scene = measure(n, kind == "sdf", runs, res)
            rows[kind].append(row)
            del scene
            if progress:
                progress(f"many shapes: {kind} N={n}")
    rows["other_scenes"] = other_scenes_cost(runs, res)
    rows["meta"] = {"res": res, "runs": runs, "integrator": "sdf_phong, shadows none"}
    return rows


def plot(rows, path):
    try:
        import matplotlib
        matplotlib.use("Agg")
        import matplotlib.pyplot as plt
    except ImportError:
        return None
    fig, ax = plt.subplots(figsize=(5.5, 4))
    for kind, style in (("sdf", "o-"), ("analytic", "s--")):
        ns = [r["n"] for r in rows[kind]]
        ax.loglog(ns, [r["ms"] for r in rows[kind]], style, label=f"{kind}: warm frame")
    ns = [r["n"] for r in rows["sdf"]]
    ax.loglog(ns, [r["first_s"] * 1e3 for r in rows["sdf"]], "o:", label="sdf: first frame")
    ax.set_xlabel("spheres")
    ax.set_ylabel("ms")
    ax.set_title(f"{rows['meta']['res']}^2, 1 spp, {rows['meta']['integrator']}")
    ax.grid(True, which="both", alpha=0.3)
    ax.legend()
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    plt.close(fig)
    return os.path.basename(path)


def main(argv=None):
    ap = argparse.ArgumentParser(prog="python -m mitsdf_studies.many")
    ap.add_argument("--out", required=True)
    ap.add_argument("--counts", default=",".join(map(str, COUNTS)))
    args = ap.parse_args(argv)
    mi.set_variant("llvm_ad_rgb")
    import mitsdf
    mitsdf.register()
    rows = run([int(c) for c in args.counts.split(",")],
               progress=lambda s: sys.stderr.write(s + "\n"))
    os.makedirs(args.out, exist_ok=True)
    rows["plot"] = plot(rows, os.path.join(args.out, "many.png"))
    with open(os.path.join(args.out, "many.json"), "w") as f:
        json.dump(rows, f, indent=1)
    for kind in ("analytic", "sdf"):
        for r in rows[kind]:
            print(f"{kind:8s} N={r['n']:5d}: load {r['load_s']:.2f}s first {r['first_s']:.2f}s "
                  f"warm {r['ms']:.1f}ms")
    for kind, o in rows["other_scenes"].items():
        print(f"{kind}: 1 sphere alone {o['alone_ms']:.1f} ms, beside 256 {o['beside_256_ms']:.1f} "
              f"ms, after delete {o['after_delete_ms']:.1f} ms")


if __name__ == "__main__":
    main()
