"""Composition study (issue 17): a composite of N children against the same children as
separate shapes, repeated sphere fields of growing size, and a repeated 16x16 field against
256 broad-phase spheres of the same layout. Frame times, ``sdf_phong`` (hard shadows), the
same view within each table, medians of interleaved runs in one process.

    python -m mitsdf_studies.composition_bench --out docs/bench   # composition.md, .json

Each table's scenes are rendered together (``timing.timed_together``): a ratio of two of
them is not skewed by the machine's load drifting between them. The spheres are traced in
closed form where they are separate shapes (the default) and sphere-traced where they are a
composite's children or a repetition's copies; the rows "separate, traced" trace the
separate spheres too (``closed_form`` off), the like-for-like comparison.
"""

import argparse
import json
import os
import sys
import time

import mitsuba as mi

mi.set_variant("llvm_ad_rgb")
import numpy as np  # noqa: E402

import mitsdf  # noqa: E402,F401
from mitsdf_studies.timing import progress, render, timed_together  # noqa: E402

T = mi.ScalarTransform4f


def _scene(shapes, width, height, origin, target, fov=45):
    return mi.load_dict({
        "type": "scene",
        "sensor": {"type": "perspective", "fov": fov,
                   "to_world": T().look_at(origin=origin, target=target, up=[0, 1, 0]),
                   "film": {"type": "hdrfilm", "width": width, "height": height,
                            "rfilter": {"type": "box"}}},
        "light": {"type": "directional", "direction": [-0.4, -1.0, 0.6], "irradiance": 2.0},
        **shapes})


def _sphere(center, r):
    return {"type": "sdf_sphere", "radius": r, "center": list(center)}


def _ring(n):
    """n sphere centres on a grid 8 wide in the xy-plane, radius 0.3, spacing 0.8."""
    cols = min(n, 8)
    rows = (n + cols - 1) // cols
    return [[(i % cols - (cols - 1) / 2) * 0.8, (i // cols - (rows - 1) / 2) * 0.8, 0.0]
            for i in range(n)]


def composite_rows(counts, width, height, runs):
    traced = mi.load_dict({"type": "sdf_phong", "shadows": "hard", "closed_form": False})
    closed = mi.load_dict({"type": "sdf_phong", "shadows": "hard"})
    rows = []
    for n in counts:
        progress(f"composite of {n}")
        centres = _ring(n)
        union = {"type": "sdf_union", **{f"c{i}": _sphere(c, 0.3) for i, c in enumerate(centres)}}
        view = dict(origin=[0.0, 0.5, -9.0], target=[0.0, 0.0, 0.0], fov=40)
        s_comp = _scene({"u": union}, width, height, **view)
        s_sep = _scene({f"s{i}": _sphere(c, 0.3) for i, c in enumerate(centres)}, width, height,
                       **view)
        diff = float(np.abs(render(s_comp, traced) - render(s_sep, traced)).max())
        ms = timed_together({"composite": lambda: render(s_comp, traced),
                             "separate, traced": lambda: render(s_sep, traced),
                             "separate, closed form": lambda: render(s_sep, closed)}, runs)
        rows.append({"children": n, **ms, "max_pixel_difference": diff})
    return rows


FIELD_VIEW = dict(origin=[0.0, 2.0, -7.0], target=[0.0, 0.0, 3.0], fov=50)


def _field(count, spacing=1.0, radius=0.3):
    shape = {"type": "sdf_sphere", "radius": radius, "repeat": [spacing, 0.0, spacing]}
    if count is not None:
        shape["repeat_count"] = [count, 0, count]
    return shape


def field_rows(counts, width, height, runs):
    integ = mi.load_dict({"type": "sdf_phong", "shadows": "hard"})
    scenes = {}
    for n in counts:
        label = "infinite" if n is None else f"{2 * n + 1}^2"
        scenes[label] = _scene({"f": _field(n)}, width, height, **FIELD_VIEW)
    progress("repeated fields")
    ms = timed_together({k: (lambda s=s: render(s, integ)) for k, s in scenes.items()}, runs)
    return [{"field": k, "ms": v} for k, v in ms.items()]


def grid_rows(width, height, runs):
    """A 16x16 field: repeat_count gives 2n + 1 copies an axis, so a 17x17 repetition cut by
    an intersection with a box between its last row and column and the rest; and the plain
    17x17 repetition against 289 spheres."""
    traced = mi.load_dict({"type": "sdf_phong", "shadows": "hard", "closed_form": False})
    closed = mi.load_dict({"type": "sdf_phong", "shadows": "hard"})
    view = dict(origin=[0.0, 6.0, -12.0], target=[0.0, 0.0, 0.0], fov=50)
    field17 = _field(8)
    field16 = {"type": "sdf_intersection", "c0": _field(8),
               "c1": {"type": "sdf_box", "half_extents": [8.0, 1.0, 8.0],
                      "center": [-0.5, 0.0, -0.5]}}
    s16 = [[x, 0.0, z] for x in range(-8, 8) for z in range(-8, 8)]
    s17 = [[x, 0.0, z] for x in range(-8, 9) for z in range(-8, 9)]
    scenes = {
        "16x16 repeat (17^2 cut by a box)": (_scene({"f": field16}, width, height, **view), traced),
        "256 spheres, closed form": (_scene({f"s{i}": _sphere(c, 0.3) for i, c in enumerate(s16)},
                                            width, height, **view), closed),
        "256 spheres, traced": (None, traced),
        "17x17 repeat": (_scene({"f": field17}, width, height, **view), traced),
        "289 spheres, closed form": (_scene({f"s{i}": _sphere(c, 0.3) for i, c in enumerate(s17)},
                                            width, height, **view), closed),
        "289 spheres, traced": (None, traced),
    }
    scenes["256 spheres, traced"] = (scenes["256 spheres, closed form"][0], traced)
    scenes["289 spheres, traced"] = (scenes["289 spheres, closed form"][0], traced)
    progress("16x16 field against 256 spheres")
    diff16 = float(np.abs(render(*scenes["16x16 repeat (17^2 cut by a box)"])
                          - render(*scenes["256 spheres, traced"])).max())
    diff17 = float(np.abs(render(*scenes["17x17 repeat"])
                          - render(*scenes["289 spheres, traced"])).max())
    ms = timed_together({k: (lambda s=s, i=i: render(s, i)) for k, (s, i) in scenes.items()}, runs)
    return [{"scene": k, "ms": v} for k, v in ms.items()], {"16": diff16, "17": diff17}


def write(out, width, height, runs):
    t0 = time.perf_counter()
    comp = composite_rows((2, 8, 32), width, height, runs)
    fields = field_rows((5, 50, 500, None), width, height, runs)
    grid, diffs = grid_rows(width, height, runs)
    sys.stderr.write("\n")
    f = {r["field"]: r["ms"] for r in fields}
    g = {r["scene"]: r["ms"] for r in grid}
    field_ratio = f["1001^2"] / f["11^2"]
    grid_ratio = g["16x16 repeat (17^2 cut by a box)"] / g["256 spheres, closed form"]
    grid_ratio_traced = g["16x16 repeat (17^2 cut by a box)"] / g["256 spheres, traced"]
    lines = ["# Composition: composites, repeated fields, broad phase", "",
             f"`python -m mitsdf_studies.composition_bench --out docs/bench` (llvm_ad_rgb, "
             f"{os.cpu_count()} cores, one process, {time.perf_counter() - t0:.0f} s). "
             f"`sdf_phong` with hard shadows, {width}x{height}, 1 spp; each table's scenes "
             f"rendered interleaved, medians of {runs} frames after a warm-up.", "",
             "## A composite of N children against the same children as separate shapes", "",
             "Spheres of radius 0.3 on a grid of spacing 0.8 (8 a row), a hard `sdf_union` of "
             "them against the same spheres as separate shapes (the broad phase's), the same "
             "view. The composite is sphere-traced; the separate spheres are shown traced "
             "(`closed_form` off: the same tracer) and in closed form (the default).", "",
             "| children | composite ms | separate, traced ms | separate, closed form ms | "
             "composite / separate traced | max abs pixel difference (traced) |",
             "| --- | --- | --- | --- | --- | --- |"]
    for r in comp:
        lines.append(f"| {r['children']} | {r['composite']:.1f} | {r['separate, traced']:.1f} | "
                     f"{r['separate, closed form']:.1f} | "
                     f"{r['composite'] / r['separate, traced']:.2f} | "
                     f"{r['max_pixel_difference']:.1e} |")
    lines += ["", "## Repeated sphere fields, the same view", "",
              "One `sdf_sphere` (radius 0.3) with `repeat` [1, 0, 1] and `repeat_count` [n, 0, n] "
              "(2n + 1 copies an axis), or no count (infinite), seen from (0, 2, -7) towards "
              "(0, 0, 3), fov 50: the far copies reach the horizon.", "",
              "| field | ms | / 11^2 |", "| --- | --- | --- |"]
    for r in fields:
        lines.append(f"| {r['field']} | {r['ms']:.1f} | {r['ms'] / f['11^2']:.2f} |")
    lines += ["", f"Target: 1001^2 within 2x the 11^2 frame time: {field_ratio:.2f}x, "
              f"{'met' if field_ratio <= 2.0 else 'NOT met'}.", "",
              "## A repeated 16x16 field against 256 broad-phase spheres", "",
              "Radius 0.3, spacing 1, seen from (0, 6, -12), fov 50. `repeat_count` n gives "
              "2n + 1 copies an axis, so the 16x16 field is the 17x17 repetition intersected "
              "with a box whose faces lie in the gaps before its last row and column (one box "
              "evaluation a step more); the plain 17x17 repetition against 289 spheres is shown "
              "as well. Separate spheres in closed form (the default) and traced.", "",
              "| scene | ms |", "| --- | --- |"]
    for r in grid:
        lines.append(f"| {r['scene']} | {r['ms']:.1f} |")
    lines += ["", f"Max abs pixel difference, repetition against the traced spheres: 16x16 "
              f"{diffs['16']:.1e}, 17x17 {diffs['17']:.1e}.", "",
              f"Target: the 16x16 field no slower than 256 broad-phase spheres: "
              f"{grid_ratio:.2f}x the closed-form spheres' time "
              f"({'met' if grid_ratio <= 1.0 else 'NOT met'}), {grid_ratio_traced:.2f}x the "
              f"traced spheres' ({'met' if grid_ratio_traced <= 1.0 else 'NOT met'}).", ""]
    os.makedirs(out, exist_ok=True)
    path = os.path.join(out, "composition.md")
    with open(path, "w") as fh:
        fh.write("\n".join(lines))
    with open(os.path.join(out, "composition.json"), "w") as fh:
        json.dump({"width": width, "height": height, "runs": runs, "composite": comp,
                   "fields": fields, "grid": grid, "grid_pixel_difference": diffs,
                   "targets": {"field_1001_over_11": field_ratio,
                               "grid16_over_256_closed_form": grid_ratio,
                               "grid16_over_256_traced": grid_ratio_traced}}, fh, indent=1)
    return path


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--out", required=True, help="folder to write composition.md/.json into")
    ap.add_argument("--width", type=int, default=320)
    ap.add_argument("--height", type=int, default=180)
    ap.add_argument("--runs", type=int, default=7)
    args = ap.parse_args(argv)
    sys.stderr.write(f"wrote {write(args.out, args.width, args.height, args.runs)}\n")


if __name__ == "__main__":
    main()
