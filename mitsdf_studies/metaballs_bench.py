"""Metaballs (issue 29): a smooth union (smoothness 0.04) of N spheres, traced as data with a
hierarchy over its children (``mitsdf.shapes.composite_tree``). Frame times at 128x128 (``sdf_phong``,
hard shadows, 1 spp; medians of interleaved runs in one process), the first frame (load,
trace, compile, render) and the kernel's operation count, from 64 to 4096 spheres, 4096 in a
random order, and one frame of 100,000; the threshold rows compare small composites traced
unrolled and as data.

    python -m mitsdf_studies.metaballs_bench --out docs/bench           # metaballs.md, .json
    python -m mitsdf_studies.metaballs_bench --xml scenes/metaballs.xml  # the gallery scene
    python -m mitsdf_studies.metaballs_bench --causes-only   # steps and evaluation, printed
    python -m mitsdf_studies.metaballs_bench --bands         # one evaluation per window set
    python -m mitsdf_studies.metaballs_bench --visits        # children visited per evaluation
    python -m mitsdf_studies.metaballs_bench --depends       # children the value depends on

Measured before the cell lists with --bands --runs 3 (2026-12-24, ns per evaluation near the
surface; windows (4, 16), (4), (16), (1, 4, 16), none): 64 spheres 332, 296, 390, 391, 552; 4096
with the blend scaled 1876, 1909, 2414, 1633, 8444: what grew with N was the windowed walk of
the whole tree. With --visits (children evaluated / boxes tested per point, mean, p99): then,
64: the bucket 8 / 15, the 4k window 2.7 / 33 (p99 8 / 57); 4096 blend scaled: 8 / 15, then
14.7 / 194 (p99 53 / 605). With the cell lists first (``composite_tree.CELL`` 0.5,
``CELL_BAND`` 2): 64: 2.9 / 7.2 (p99 8 / 15), nothing left to the tree; 4096 blend scaled:
3.6 / 9.2 (p99 9 / 23), nothing left; 4096 at k 0.04: 11.4 / 29.8 in the lists, and 61% of
the points are not certified there and take the bucket and the tree's windows (21.8 / 200
mean over all points). A lane waits for the slowest of its SIMD packet, so the tail (p99) is
what a frame pays.

With --depends (2026-12-25; children since the fold's last collapse that blended, mean / p99
/ max): 64: 1.17 / 3 / 6; 4096 blend scaled: 1.38 / 4 / 9; 4096 at k 0.04: 10.3 / 52 / 125.
At a fixed k the value itself depends on 9x (mean) to 17x (p99) as many children as at 64.

The spheres fill a ball of radius 1 at a constant volume fraction (radius 0.6 N^(-1/3)), and
are listed along a Morton curve: a smooth union is an exact left fold in document order, so
its hierarchy is over that order, and a spatially coherent order is what lets it skip.
"""

import argparse
import json
import os
import sys
import time

import mitsuba as mi

mi.set_variant("llvm_ad_rgb")
import drjit as dr  # noqa: E402
import numpy as np  # noqa: E402

import mitsdf  # noqa: E402,F401
from mitsdf.shapes import composite_tree  # noqa: E402
from mitsdf_studies.timing import progress, render, timed_together  # noqa: E402

T = mi.ScalarTransform4f
K = 0.04


def spheres(n, seed=0, order="morton"):
    """n centres uniform in the unit ball and their radii, in Morton order (or "random")."""
    rng = np.random.default_rng(seed)
    c = rng.normal(size=(n, 3))
    c *= (rng.uniform(size=(n, 1)) ** (1 / 3)) / np.linalg.norm(c, axis=1, keepdims=True)
    r = 0.6 * n ** (-1 / 3) * rng.uniform(0.8, 1.2, n)
    if order == "morton":
        cells = np.clip(((c + 1) * 512).astype(np.int64), 0, 1023)
        code = np.zeros(n, np.int64)
        for bit in range(10):
            for a in range(3):
                code |= ((cells[:, a] >> bit) & 1) << (3 * bit + a)
        keep = np.argsort(code, kind="stable")
    else:
        keep = rng.permutation(n)
    return c[keep], r[keep]


def scaled_k(n):
    """The smoothness that keeps the blend's width in proportion to the spheres' radius (K at
    64 spheres): the same number of children blending at a point for every N."""
    return K * (64 / n) ** (1 / 3)


def union(c, r, k=K, bsdf=None):
    d = {"type": "sdf_union", "smoothness": k,
         "bsdf": bsdf or {"type": "diffuse", "reflectance": {"type": "rgb",
                                                            "value": [0.8, 0.35, 0.25]}}}
    for i in range(len(r)):
        d[f"c{i}"] = {"type": "sdf_sphere", "radius": float(r[i]), "center": c[i].tolist()}
    return d


def scene(shape, res=128, scale=1.0):
    """The union ``shape`` seen from a camera ``scale`` times as far (for a ball of radius
    ``scale``)."""
    return mi.load_dict({
        "type": "scene",
        "sensor": {"type": "perspective", "fov": 40,
                   "to_world": T().look_at(origin=[0, 0.4 * scale, 3.6 * scale],
                                           target=[0, 0, 0], up=[0, 1, 0]),
                   "film": {"type": "hdrfilm", "width": res, "height": res,
                            "rfilter": {"type": "box"}}},
        "light": {"type": "directional", "direction": [-0.4, -1.0, -0.6], "irradiance": 2.5},
        "blob": shape}, parallel=False)


def first_frame(shape, integrator, scale=1.0):
    """(seconds to load, seconds to the first image, the scene, the kernels' operations)."""
    t0 = time.perf_counter()
    s = scene(shape, scale=scale)
    t1 = time.perf_counter()
    dr.kernel_history_clear()
    with dr.scoped_set_flag(dr.JitFlag.KernelHistory, True):
        render(s, integrator)
        ops = sum(h.get("operation_count", 0) for h in dr.kernel_history()
                  if h["type"] == dr.KernelType.JIT)
    return t1 - t0, time.perf_counter() - t1, s, ops


def same_radius(n):
    """n spheres of the radius they have at 64 (0.6 / 4) in a ball (n / 64)^(1/3) as wide, and
    that scale: at smoothness K, the scene of the row 'n, k scaled' scaled by it (smin(s a,
    s b, s k) = s smin(a, b, k), the camera as far in proportion): the same image."""
    c, r = spheres(n)
    g = (n / 64) ** (1 / 3)
    return c * g, r * g, g


def rows(counts, runs, integrator):
    """Each case (name, N, order, k[, "same radius"]) loaded and its first frame timed, then
    the frames of all timed interleaved."""
    out, scenes = [], {}
    for name, n, order, k, *how in counts:
        progress(f"metaballs: {name}")
        if how:
            c, r, g = same_radius(n)
            load, first, s, ops = first_frame(union(c, r, k=k), integrator, scale=g)
        else:
            load, first, s, ops = first_frame(union(*spheres(n, order=order), k=k), integrator)
        scenes[name] = s
        out.append({"case": name, "n": n, "k": k, "load_s": load, "first_frame_s": first,
                    "operations": ops})
    times = timed_together({name: (lambda s=s: render(s, integrator))
                            for name, s in scenes.items()}, runs)
    for row in out:
        row["frame_ms"] = times[row["case"]]
    return out


def cause_rows(cases, runs):
    """Why a frame costs what it does: the sphere-tracing steps per primary ray (pixel
    centres, 128x128) and the time of one evaluation of the union's field (at the primary
    hits moved off the surface by a random offset within 4 k: where a trace evaluates it),
    each case a median of ``runs`` interleaved timings; frame time ~ steps x evaluation."""
    from mitsdf.mesh import field
    out, work = [], {}
    for name, n, k in cases:
        progress(f"cause: {name}")
        s = scene(union(*spheres(n), k=k))
        si, steps = _primary(s)
        hit = si.is_valid().numpy()
        steps = steps.numpy().astype(np.float64)
        pts = _near_hits(s, k, si)
        f = field(s)
        f.evaluate(pts[:1000])                           # compile
        work[name] = lambda f=f, pts=pts: f.evaluate(pts)
        out.append({"case": name, "n": n, "k": k, "steps_mean": float(steps.mean()),
                    "steps_hit_mean": float(steps[hit].mean()) if hit.any() else 0.0,
                    "points": len(pts)})
    times = timed_together(work, runs)
    for row in out:
        row["eval_ns"] = times[row["case"]] * 1e6 / row["points"]
    return out


def band_rows(cases, settings, runs):
    """One field evaluation (as ``cause_rows``) with the smooth walks' windows
    ``composite_tree.BANDS`` set to each of ``settings`` (() : the walk without a window)."""
    from mitsdf.mesh import field
    out, saved = [], composite_tree.BANDS
    try:
        for name, n, k in cases:
            pts = None
            for bands in settings:
                composite_tree.BANDS = tuple(bands)
                progress(f"bands: {name} {bands}")
                s = scene(union(*spheres(n), k=k))
                if pts is None:
                    pts = _near_hits(s, k)
                f = field(s)
                t = timed_together({"f": lambda f=f: f.evaluate(pts)}, runs)["f"]
                out.append({"case": name, "bands": list(bands), "eval_ns": t * 1e6 / len(pts)})
    finally:
        composite_tree.BANDS = saved
    return out


def visit_rows(cases, points=200_000):
    """Children visited and boxes tested per field evaluation near the surface, by walk (the
    bucket's that gives U; the windows' in order; the unwindowed one): mean, p99 and max over
    the points. Counted by wrapping ``composite_tree.threaded_walk`` so each walk carries a
    counter of its visits, and its own of its box tests."""
    from mitsdf.mesh import field
    original, counts = composite_tree.threaded_walk, []

    def counting(arrays, node, end, met, visit, state, active, going, label):
        def visit_(j, st, lanes):
            return tuple(visit(j, st[:-1], lanes)) + (st[-1] + dr.select(lanes, 1, 0),)
        out = original(arrays, node, end, lambda nd, lo, hi, st: met(nd, lo, hi, st[:-1]),
                       visit_, tuple(state) + (dr.zeros(mi.UInt32, dr.width(node)),), active,
                       lambda st: going(st[:-1]), label, tests=True)
        counts.append((label, out[-2], out[-1]))
        return out[:-2]

    out = []
    composite_tree.threaded_walk = counting
    try:
        for name, n, k in cases:
            progress(f"visits: {name}")
            s = scene(union(*spheres(n), k=k))
            pts = _near_hits(s, k)[:points]
            counts.clear()
            x = mi.Point3f(*(mi.Float(pts[:, a]) for a in range(3)))
            with dr.suspend_grad():
                v = field(s)(x)
                dr.eval(v, *[c for _, c, _ in counts], *[t for _, _, t in counts])
            for i, (label, c, t) in enumerate(counts):
                row = {"case": name, "walk": f"{i}: {label.rsplit('.', 1)[-1]}"}
                for what, arr in (("visits", c), ("tests", t)):
                    a = arr.numpy().astype(np.float64)
                    row.update({f"{what}_mean": float(a.mean()),
                                f"{what}_p99": float(np.percentile(a, 99)),
                                f"{what}_max": float(a.max())})
                out.append(row)
    finally:
        composite_tree.threaded_walk = original
    return out


def depend_rows(cases, points=100_000):
    """The children an exact left fold's value depends on at points near the surface, in
    float64 from the spheres' closed-form distances (no mitsdf code): those since the fold's
    last collapse (a child <= acc - k resets acc to its value, whatever came before) that
    were within the blend (v < acc + k). Any exact evaluator must evaluate each of them."""
    out = []
    for name, n, k in cases:
        progress(f"depends: {name}")
        c, r = spheres(n)
        p = _near_hits(scene(union(c, r, k=k)), k)[:points].astype(np.float64)
        acc, need = np.full(len(p), np.inf), np.zeros(len(p))
        for j in range(n):
            v = np.linalg.norm(p - c[j], axis=1) - r[j]
            blend = v < acc + k
            need = np.where(v <= acc - k, 1, need + blend)
            h = np.maximum(k - np.abs(acc - v), 0.0)
            acc = np.where(blend, np.minimum(acc, v) - h * h / (4 * k), acc)
        out.append({"case": name, "n": n, "k": k, "mean": float(need.mean()),
                    "p99": float(np.percentile(need, 99)), "max": float(need.max())})
    return out


def _primary(s, res=128):
    """The scene's primary rays through the pixel centres: (their hits, the steps spent)."""
    from mitsdf.trace.query import intersect_with_stats
    idx = dr.arange(mi.UInt32, res * res)
    pos = mi.Vector2f(mi.Float(idx % res) + 0.5, mi.Float(idx // res) + 0.5) / res
    ray, _ = s.sensors()[0].sample_ray(0.0, 0.5, pos, dr.zeros(mi.Point2f))
    return intersect_with_stats(s, ray)


def _near_hits(s, k, si=None):
    """Points within 4 k of the primary hits (``si``: ``_primary``'s), about a million."""
    si = _primary(s)[0] if si is None else si
    hit = si.is_valid().numpy()
    p = np.stack([si.p.x.numpy(), si.p.y.numpy(), si.p.z.numpy()], axis=1)[hit]
    rng = np.random.default_rng(1)
    pts = np.repeat(p, max(1, 1_000_000 // max(len(p), 1)), axis=0)
    return pts + rng.uniform(-4 * k, 4 * k, pts.shape)


def threshold_rows(counts, runs, integrator):
    """Small composites unrolled against traced as data (WIDE_MIN forced either way)."""
    out, scenes = [], {}
    saved = composite_tree.WIDE_MIN
    try:
        for n in counts:
            for mode, wide_min in (("unrolled", 10 ** 9), ("data", 1)):
                composite_tree.WIDE_MIN = wide_min
                progress(f"threshold: {n} {mode}")
                load, first, s, ops = first_frame(union(*spheres(n)), integrator)
                scenes[(n, mode)] = s
                out.append({"n": n, "mode": mode, "first_frame_s": first, "operations": ops})
    finally:
        composite_tree.WIDE_MIN = saved
    times = timed_together({key: (lambda s=s: render(s, integrator))
                            for key, s in scenes.items()}, runs)
    for row in out:
        row["frame_ms"] = times[(row["n"], row["mode"])]
    return out


def report(main, threshold, big, argv):
    main, causes = main["rows"], main["causes"]
    by = {r["case"]: r for r in main}
    lines = ["# Metaballs: a smooth union of many spheres", "",
             "`python -m mitsdf_studies.metaballs_bench " + " ".join(argv) + "` (this machine, "
             "2 shared cores, LLVM). A smooth union (smoothness 0.04) of N spheres in a ball of "
             "radius 1 (radius 0.6 N^(-1/3)), 128x128, `sdf_phong` with hard shadows, 1 spp; "
             "frame: median of interleaved runs after the first; first frame: load excluded, "
             "trace + compile + render, where compiling is what Dr.Jit's on-disk kernel cache "
             "does not already hold (a second run of this bench finds every kernel there); "
             "operations: Dr.Jit's count over the first frame's kernels.", "",
             "The rows 'k scaled' keep the smoothness in proportion to the spheres' radius "
             "(0.04 (64 / N)^(1/3)): at a fixed smoothness 0.04 the spheres shrink below the "
             "blend's width as N grows (radius 0.0375 at 4096), so the number of children "
             "within the blend of a point, all of which an exact left fold must visit, grows "
             "with N; with k scaled it stays that of 64. The row 'radius of 64' keeps the "
             "spheres at the radius they have at 64 (0.15) in a ball 2.52 as wide, at "
             "smoothness 0.04, the camera as far in proportion: the scene of '4096, k scaled' "
             "scaled by 2.52 (smin(s a, s b, s k) = s smin(a, b, k)), i.e. the same image.", "",
             "| case | N | k | load s | first frame s | frame ms | x of 64 | kernel ops |",
             "|---|---:|---:|---:|---:|---:|---:|---:|"]
    base = by["64"]["frame_ms"]
    for r in main:
        lines.append(f"| {r['case']} | {r['n']} | {r['k']:.4g} | {r['load_s']:.2f} "
                     f"| {r['first_frame_s']:.2f} "
                     f"| {r['frame_ms']:.1f} | {r['frame_ms'] / base:.2f} | {r['operations']} |")
    if big:
        lines += ["", f"100,000 spheres (Morton order): load {big['load_s']:.1f} s, first frame "
                  f"{big['first_frame_s']:.1f} s, second frame {big['frame_ms']:.0f} ms."]
    base_c = causes[0]
    lines += ["", "Where the time goes: sphere-tracing steps per primary ray (all rays, and "
              "the rays that hit) and the time of one evaluation of the union's field (at "
              "points within 4 k of the primary hits, 1M points, median of interleaved runs); "
              "a frame costs about steps x evaluation.", "",
              "| case | N | k | steps / ray | steps / hit ray | ns / evaluation | "
              "steps x eval, x of 64 |", "|---|---:|---:|---:|---:|---:|---:|"]
    for c in causes:
        ratio = (c["steps_mean"] * c["eval_ns"]) / (base_c["steps_mean"] * base_c["eval_ns"])
        lines.append(f"| {c['case']} | {c['n']} | {c['k']:.4g} | {c['steps_mean']:.1f} | "
                     f"{c['steps_hit_mean']:.1f} | {c['eval_ns']:.1f} | {ratio:.2f} |")
    lines += ["", "Threshold (`composite_tree.WIDE_MIN`): the same small composites unrolled "
              "(one traced child each) and as data (a walk of the hierarchy).", "",
              "| N | mode | first frame s | frame ms | kernel ops |", "|---:|---|---:|---:|---:|"]
    for r in threshold:
        lines.append(f"| {r['n']} | {r['mode']} | {r['first_frame_s']:.2f} | "
                     f"{r['frame_ms']:.1f} | {r['operations']} |")
    return "\n".join(lines) + "\n"


def write_xml(path, n=160, seed=7):
    """The gallery scene: n metaballs in two colours on the stage (include/stage.xml)."""
    c, r = spheres(n, seed)
    c = c * [1.4, 0.8, 1.0] + [0, 0.05, 0]
    body = []
    for i in range(n):
        blue = c[i, 0] + 0.3 * c[i, 1] >= 0          # two colours, split by a plane
        body.append(f'        <shape type="sdf_sphere"><point name="center" value="'
                    f'{c[i, 0]:.4f}, {c[i, 1]:.4f}, {c[i, 2]:.4f}"/><float name="radius" '
                    f'value="{r[i] * 1.3:.4f}"/><ref id="m{int(blue)}"/></shape>')
    xml = f"""<?xml version="1.0"?>
<!-- Metaballs: a smooth union (smoothness 0.04) of {n} spheres traced as data with a hierarchy
     over the children (mitsdf.shapes.composite_tree); written by
     python -m mitsdf_studies.metaballs_bench --xml scenes/metaballs.xml -->
<scene version="3.0.0">
    <default name="width" value="480"/>
    <default name="height" value="270"/>
    <default name="spp" value="16"/>
    <default name="time" value="0"/>
    <default name="shadows" value="soft"/>
    <default name="shadow_k" value="8"/>
    <default name="fog_density" value="0"/>
    <default name="look_y" value="0.2"/>
    <include filename="include/stage.xml"/>
    <bsdf type="phong" id="m0"><rgb name="diffuse_reflectance" value="0.8, 0.35, 0.2"/><rgb name="specular_reflectance" value="0.15"/><float name="exponent" value="60"/></bsdf>
    <bsdf type="phong" id="m1"><rgb name="diffuse_reflectance" value="0.2, 0.45, 0.8"/><rgb name="specular_reflectance" value="0.15"/><float name="exponent" value="60"/></bsdf>
    <shape type="sdf_union" id="metaballs">
        <float name="smoothness" value="0.04"/>
{chr(10).join(body)}
    </shape>
    <shape type="sdf_plane" id="floor">
        <float name="offset" value="-1"/>
        <bsdf type="phong"><rgb name="diffuse_reflectance" value="0.6"/><rgb name="specular_reflectance" value="0.05"/></bsdf>
    </shape>
</scene>
"""
    with open(path, "w") as f:
        f.write(xml)


def main(argv=None):
    argv = sys.argv[1:] if argv is None else argv
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--out", help="folder for metaballs.md and metaballs.json")
    ap.add_argument("--xml", help="write the gallery scene here")
    ap.add_argument("--runs", type=int, default=5)
    ap.add_argument("--big", type=int, default=100_000,
                    help="spheres of the one-frame row (0: none)")
    ap.add_argument("--visits", action="store_true",
                    help="print the children each walk visits per evaluation (no files)")
    ap.add_argument("--depends", action="store_true",
                    help="print the children the exact value depends on per point (no files)")
    ap.add_argument("--bands", action="store_true",
                    help="print one field evaluation's time for several windows (no files)")
    ap.add_argument("--same-radius", action="store_true",
                    help="print the rows 64, 4096 k scaled and 4096 at the radius of 64 "
                         "(no files)")
    ap.add_argument("--causes-only", action="store_true",
                    help="print the steps and evaluation table only (no files)")
    args = ap.parse_args(argv)
    if args.xml:
        write_xml(args.xml)
    if args.visits:
        print(json.dumps(visit_rows([("64", 64, K), ("4096", 4096, K),
                                     ("4096, k scaled", 4096, scaled_k(4096))]), indent=1))
        return
    if args.depends:
        print(json.dumps(depend_rows([("64", 64, K), ("4096", 4096, K),
                                      ("4096, k scaled", 4096, scaled_k(4096))]), indent=1))
        return
    if args.bands:
        rows_ = band_rows([("64", 64, K), ("4096, k scaled", 4096, scaled_k(4096))],
                          [(4.0, 16.0), (4.0,), (16.0,), (1.0, 4.0, 16.0), ()], args.runs)
        print(json.dumps(rows_, indent=1))
        return
    integrator = mi.load_dict({"type": "sdf_phong", "shadows": "hard"})
    if args.same_radius:
        print(json.dumps(rows([("64", 64, "morton", K),
                               ("4096, k scaled", 4096, "morton", scaled_k(4096)),
                               ("4096, radius of 64", 4096, "morton", K, "same radius")],
                              args.runs, integrator), indent=1))
        return
    if args.causes_only:
        causes = cause_rows([("64", 64, K), ("4096", 4096, K),
                             ("4096, k scaled", 4096, scaled_k(4096))], args.runs)
        print(json.dumps(causes, indent=1))
        return
    if not args.out:
        return
    main_rows = rows([("64", 64, "morton", K), ("256", 256, "morton", K),
                      ("1024", 1024, "morton", K), ("4096", 4096, "morton", K),
                      ("4096, random order", 4096, "random", K)]
                     + [(f"{n}, k scaled", n, "morton", scaled_k(n)) for n in (256, 1024, 4096)]
                     + [("4096, radius of 64", 4096, "morton", K, "same radius")],
                     args.runs, integrator)
    threshold = threshold_rows([16, 32, 64, 128], args.runs, integrator)
    causes = cause_rows([("64", 64, K), ("4096", 4096, K), ("4096, k scaled", 4096, scaled_k(4096))],
                        args.runs)
    main_rows = {"rows": main_rows, "causes": causes}
    write(args.out, main_rows, threshold, None, argv)     # before the long row, in case
    if args.big:
        import gc
        gc.collect()
        dr.flush_malloc_cache()          # the earlier rows' memory back before the long row
        progress(f"metaballs: {args.big}")
        load, first, s, _ = first_frame(union(*spheres(args.big)), integrator)
        t0 = time.perf_counter()
        render(s, integrator)
        big = {"n": args.big, "load_s": load, "first_frame_s": first,
               "frame_ms": (time.perf_counter() - t0) * 1e3}
        write(args.out, main_rows, threshold, big, argv)


def write(out, main_rows, threshold, big, argv):
    os.makedirs(out, exist_ok=True)
    with open(os.path.join(out, "metaballs.json"), "w") as f:
        json.dump({**main_rows, "threshold": threshold, "big": big}, f, indent=1)
    with open(os.path.join(out, "metaballs.md"), "w") as f:
        f.write(report(main_rows, threshold, big, argv))


if __name__ == "__main__":
    main()
