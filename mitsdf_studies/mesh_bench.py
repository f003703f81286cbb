"""Meshes: ``mitsdf mesh`` against fogleman/sdf (``pip install sdfcad``) on fogleman/sdf's
README example, ``sphere(1) & box(1.5)`` minus cylinders of radius 0.5 along x, y and z
(mitsdf: mitsdf_studies/scenes/mesh_fogleman.xml), on a smooth union of three spheres (both
tools: the same quadratic blend) and on mitsdf's Menger sponge (mitsdf alone: the peer has
none), at three steps; mitsdf with dual contouring (its default) and, once per step, with
``--no-creases`` (marching cubes).

Each side runs as a whole process writing a binary STL (wall time, interleaved, the median of
``--runs``); mitsdf also once with an empty Dr.Jit kernel cache (HOME in a fresh folder: the
first run on a machine compiles its kernels). Both STLs are then read and measured against a
float64 NumPy field of the shape: triangles, watertightness (every edge in two faces once the
STL's corners are welded by position), vertex error |F(v)| in steps, the distance from points
of the true surface (random points moved onto it by float64 Newton steps) to the mesh, and
from points of the mesh (random, area-weighted) to the surface (the length of their float64
Newton path onto it), in steps. Results as markdown to ``--out`` (docs/bench/meshes.md).

    .venv/bin/python -m mitsdf_studies.mesh_bench --out docs/bench/meshes.md [--steps 0.05,0.02,0.01]

fogleman/sdf is skipped (and said so) where ``sdf`` does not import.
"""

import argparse
import os
import statistics
import subprocess
import sys
import tempfile
import time

import numpy as np

HERE = os.path.dirname(os.path.abspath(__file__))
SCENE = os.path.join(HERE, "scenes", "mesh_fogleman.xml")
PEER = ("from sdf import *\n"
        "f = sphere(1) & box(1.5)\n"
        "c = cylinder(0.5)\n"
        "f -= c.orient(X) | c.orient(Y) | c.orient(Z)\n"
        "import sys\n"
        "f.save(sys.argv[1], step=float(sys.argv[2]), verbose=False)\n")


BLEND = ((-0.45, 0.0, 0.0, 0.5), (0.45, 0.0, 0.0, 0.45), (0.0, 0.55, 0.1, 0.4))  # x y z r
BLEND_K = 0.25
BLEND_XML = ('<scene version="3.0.0"><shape type="sdf_union" id="blend">'
             f'<float name="smoothness" value="{BLEND_K}"/>'
             + "".join(f'<shape type="sdf_sphere"><float name="radius" value="{r}"/>'
                       f'<point name="center" value="{x}, {y}, {z}"/></shape>'
                       for x, y, z, r in BLEND) + "</shape></scene>")
BLEND_PEER = ("from sdf import *\n"
              f"f = union({', '.join(f'sphere({r}, center=({x}, {y}, {z}))' for x, y, z, r in BLEND)}"
              f", r={BLEND_K})\n"
              "import sys\n"
              "f.save(sys.argv[1], step=float(sys.argv[2]), verbose=False)\n")
MENGER_XML = '<scene version="3.0.0"><shape type="sdf_menger" id="sponge"/></scene>'


def blend64(p):
    """The smooth union in float64: Quilez's quadratic smooth minimum folded left to right
    (mitsdf_studies.reference.fold64; fogleman/sdf's ``minimum(a, b, r)`` is the same
    function). Not a distance off the surface, zero on it."""
    from mitsdf_studies.reference import fold64
    return fold64("union", [np.linalg.norm(p - [x, y, z], axis=1) - r for x, y, z, r in BLEND],
                  BLEND_K)


def menger64(p, size=1.0, iterations=3):
    """mitsdf.shapes.fractals.menger in float64 (its defaults): a 1-Lipschitz bound, zero exactly
    on the sponge's surface."""
    u = p / size
    q = np.abs(u) - 1.0
    d = np.linalg.norm(np.maximum(q, 0.0), axis=1) + np.minimum(q.max(axis=1), 0.0)
    w = 1.0
    for _ in range(iterations):
        a = np.abs(u - 2.0 * w * np.round(u / (2.0 * w)))
        median = a.sum(axis=1) - a.min(axis=1) - a.max(axis=1)
        d = np.maximum(d, w / 3.0 - median)
        w /= 3.0
    return d * size


def field64(p):
    """The example's field in float64 (the same CSG of exact distances as both sides)."""
    sph = np.linalg.norm(p, axis=1) - 1.0
    q = np.abs(p) - 0.75
    box = np.linalg.norm(np.maximum(q, 0.0), axis=1) + np.minimum(q.max(axis=1), 0.0)
    cx = np.hypot(p[:, 1], p[:, 2]) - 0.5
    cy = np.hypot(p[:, 0], p[:, 2]) - 0.5
    cz = np.hypot(p[:, 0], p[:, 1]) - 0.5
    return np.maximum(np.maximum(sph, box), -np.minimum(np.minimum(cx, cy), cz))


def gradient64(p, eps=1e-7, F=field64):
    g = np.empty_like(p)
    for a in range(3):
        e = np.zeros(3)
        e[a] = eps
        g[:, a] = (F(p + e) - F(p - e)) / (2 * eps)
    return g


def newton64(p, F, steps=60):
    """Float64 Newton steps of the points onto F = 0: the points, the length of each path,
    and which converged (|F| < 1e-12)."""
    p = np.array(p, np.float64)
    length = np.zeros(len(p))
    for _ in range(steps):
        f = F(p)
        g = gradient64(p, F=F)
        move = (f / np.maximum((g * g).sum(1), 1e-12))[:, None] * g
        p = p - move
        length += np.linalg.norm(move, axis=1)
    return p, length, np.abs(F(p)) < 1e-12


def surface_points(n, rng, F=field64, region=0.8):
    """Points on the true surface: random points near it, moved by float64 Newton steps;
    those that converged (|F| < 1e-12)."""
    p, _, ok = newton64(rng.uniform(-region, region, size=(n * 4, 3)), F)
    return p[ok][:n]


def mesh_points(verts, faces, n, rng):
    """n random points of the mesh, uniform by area."""
    tri = verts[faces]
    area = np.linalg.norm(np.cross(tri[:, 1] - tri[:, 0], tri[:, 2] - tri[:, 0]), axis=1)
    pick = rng.choice(len(faces), size=n, p=area / area.sum())
    a, b = rng.uniform(size=(2, n))
    flip = a + b > 1
    a, b = np.where(flip, 1 - a, a), np.where(flip, 1 - b, b)
    t = tri[pick]
    return t[:, 0] + a[:, None] * (t[:, 1] - t[:, 0]) + b[:, None] * (t[:, 2] - t[:, 0])


def read_stl(path):
    data = open(path, "rb").read()
    count = int(np.frombuffer(data[80:84], "<u4")[0])
    rec = np.frombuffer(data[84:84 + 50 * count],
                        dtype=[("n", "<f4", (3,)), ("v", "<f4", (3, 3)), ("a", "<u2")])
    tri = rec["v"].astype(np.float64)
    verts, index = np.unique(tri.reshape(-1, 3), axis=0, return_inverse=True)
    return verts, index.reshape(-1, 3)


def watertight(faces):
    directed = np.concatenate([faces[:, [0, 1]], faces[:, [1, 2]], faces[:, [2, 0]]])
    _, counts = np.unique(np.sort(directed, axis=1), axis=0, return_counts=True)
    _, dcounts = np.unique(directed, axis=0, return_counts=True)
    degenerate = int(np.sum((faces[:, 0] == faces[:, 1]) | (faces[:, 1] == faces[:, 2])
                            | (faces[:, 0] == faces[:, 2])))
    return bool(np.all(counts == 2) and dcounts.max() == 1), degenerate


def _segment(p, a, b):
    ab = b - a
    t = np.clip(np.einsum("ij,ij->i", p - a, ab) / np.maximum(np.einsum("ij,ij->i", ab, ab),
                                                              1e-300), 0.0, 1.0)
    return np.linalg.norm(p - (a + t[:, None] * ab), axis=1)


def point_triangle(p, a, b, c):
    """Distance from each p to the triangle (a, b, c), row by row (vectorised)."""
    n = np.cross(b - a, c - a)
    nn = np.maximum(np.einsum("ij,ij->i", n, n), 1e-300)
    d = np.einsum("ij,ij->i", p - a, n) / nn
    x = p - d[:, None] * n                                   # projection onto the plane
    inside = np.ones(len(p), bool)
    for u, v in ((a, b), (b, c), (c, a)):
        inside &= np.einsum("ij,ij->i", np.cross(v - u, x - u), n) >= 0
    plane = np.abs(d) * np.sqrt(nn)
    edges = np.minimum(np.minimum(_segment(p, a, b), _segment(p, b, c)), _segment(p, c, a))
    return np.where(inside, plane, edges)


def surface_to_mesh(points, verts, faces, k=24):
    from scipy.spatial import cKDTree
    tri = verts[faces]
    tree = cKDTree(tri.mean(axis=1))
    _, idx = tree.query(points, k=k)
    best = np.full(len(points), np.inf)
    for j in range(k):
        t = tri[idx[:, j]]
        best = np.minimum(best, point_triangle(points, t[:, 0], t[:, 1], t[:, 2]))
    return best


def measure(path, h, surface, F):
    verts, faces = read_stl(path)
    closed, degenerate = watertight(faces)
    ve = np.abs(F(verts)) / h
    sm = surface_to_mesh(surface, verts, faces) / h
    _, ms, ok = newton64(mesh_points(verts, faces, len(surface), np.random.default_rng(3)), F)
    ms = ms[ok] / h
    return {"triangles": len(faces), "watertight": closed, "degenerate": degenerate,
            "vertex_max": ve.max(), "vertex_p99": np.percentile(ve, 99),
            "m2s_max": ms.max(), "m2s_p99": np.percentile(ms, 99), "s2m_max": sm.max(),
            "s2m_p99": np.percentile(sm, 99), "bytes": os.path.getsize(path)}


def wall(cmd, env=None):
    t = time.perf_counter()
    r = subprocess.run(cmd, capture_output=True, text=True, env=env)
    took = time.perf_counter() - t
    if r.returncode != 0:
        raise RuntimeError(f"{cmd[:4]} failed: {r.stderr[-1000:]}")
    return took


def have_peer():
    r = subprocess.run([sys.executable, "-c", "import sdf"], capture_output=True)
    return r.returncode == 0


SCENES = (
    # name, mitsdf scene (path or XML text), float64 field, sampling region, peer script
    ("fogleman/sdf's example", SCENE, field64, 0.8, PEER),
    ("smooth union of 3 spheres (k = 0.25)", BLEND_XML, blend64, 1.0, BLEND_PEER),
    ("Menger sponge (sdf_menger: size 1, 3 levels)", MENGER_XML, menger64, 1.05, None),
)


def run(steps, runs, out, samples, only=None):
    peer = have_peer()
    work = tempfile.mkdtemp(prefix="mesh_bench_")
    rows = []
    load = [os.getloadavg()[0]]
    for si, (name, scene, F, region, peer_src) in enumerate(SCENES):
        if only is not None and si not in only:
            continue
        if not os.path.isfile(scene):
            path = os.path.join(work, f"scene{si}.xml")
            with open(path, "w") as fh:
                fh.write(scene)
            scene = path
        peer_py = None
        if peer and peer_src:
            peer_py = os.path.join(work, f"peer{si}.py")
            with open(peer_py, "w") as fh:
                fh.write(peer_src)
        surface = surface_points(samples, np.random.default_rng(7), F, region)
        for h in steps:
            ours = os.path.join(work, f"mitsdf_{si}_{h}.stl")
            mc = os.path.join(work, f"mc_{si}_{h}.stl")
            theirs = os.path.join(work, f"sdf_{si}_{h}.stl")
            mine = [sys.executable, "-m", "mitsdf.app.cli", "mesh", scene, "-o", ours, "--step",
                    str(h), "--quiet"]
            env = dict(os.environ, HOME=tempfile.mkdtemp(prefix="home_", dir=work))
            cold = wall(mine, env)
            times = {"mitsdf": [], "sdf": []}
            for _ in range(runs):
                times["mitsdf"].append(wall(mine))
                if peer_py:
                    times["sdf"].append(wall([sys.executable, peer_py, theirs, str(h)]))
            mc_time = wall(mine[:6] + [mc] + mine[7:] + ["--no-creases"])
            row = {"scene": name, "step": h, "mitsdf_cold": cold,
                   "mitsdf": statistics.median(times["mitsdf"]),
                   "mitsdf_m": measure(ours, h, surface, F), "mc": mc_time,
                   "mc_m": measure(mc, h, surface, F)}
            if peer_py:
                row["sdf"] = statistics.median(times["sdf"])
                row["sdf_m"] = measure(theirs, h, surface, F)
            rows.append(row)
            sys.stderr.write(f"mesh_bench: {name}, step {h} done\n")
    load.append(os.getloadavg()[0])
    text = report(rows, runs, peer, samples, load)
    if out:
        with open(out, "w") as fh:
            fh.write(text)
    print(text)


def report(rows, runs, peer, samples, load):
    lines = [
        "# Meshes: mitsdf mesh against fogleman/sdf",
        "",
        "Made by `python -m mitsdf_studies.mesh_bench --out docs/bench/meshes.md` on this "
        f"machine's {os.cpu_count()} cores, load average {load[0]:.1f} at the start and "
        f"{load[1]:.1f} at the end (other work shared the cores: times are indicative, the "
        "two tools' runs interleaved so that both saw the same load).",
        "",
        "Scenes: fogleman/sdf's README example, `sphere(1) & box(1.5)` minus `cylinder(0.5)` "
        "along x, y and z (mitsdf: `mitsdf_studies/scenes/mesh_fogleman.xml`, sdf_difference "
        "of an sdf_intersection and three sdf_cylinder); a smooth union of three spheres "
        f"(radii and centres in `mesh_bench.BLEND`, smoothness {BLEND_K}: mitsdf's sdf_union "
        f"and fogleman/sdf's `union(..., r={BLEND_K})`, the same quadratic blend); mitsdf's "
        "Menger sponge (`sdf_menger`, size 1, 3 levels; fogleman/sdf has none). Each side is "
        f"a whole process writing a binary STL: wall time, median of {runs} interleaved runs "
        "(Dr.Jit kernel cache warm); mitsdf cold: one run with an empty kernel cache (a fresh "
        "HOME), as on a new machine. mitsdf is its default (dual contouring, creases kept); "
        "`mitsdf --no-creases` (marching cubes) is timed once.",
        "",
        "Errors in steps against a float64 NumPy field of the shape (the example: its CSG of "
        "exact distances; the blend: the quadratic smooth minimum of the spheres' distances; "
        "the sponge: `mitsdf.shapes.fractals.menger` written in float64, a 1-Lipschitz bound that is "
        "zero exactly on the surface): vertex |F| (max, p99); surface to mesh: "
        f"{samples:,} points of the true surface (float64 Newton) to the nearest triangle "
        "(max, p99; the largest at creases); mesh to surface: as many random points of the "
        "mesh (uniform by area), the length of their float64 Newton path onto the surface "
        "(max, p99; the chord error between vertices). Watertight: every edge in exactly two "
        "faces, once each way, after welding the STL's corners by position.",
        "",
        "| scene | step | tool | time (s) | triangles | watertight | vertex max | vertex p99 "
        "| surface-to-mesh max | p99 | mesh-to-surface max | p99 | STL MB |",
        "| --- | --- | --- | --- | --- | --- | --- | --- | --- | --- | --- | --- | --- |",
    ]

    def line(scene, step, tool, t, m):
        closed = "yes" if m["watertight"] else "no"
        if m["degenerate"]:
            closed += f" ({m['degenerate']} degenerate)"
        return (f"| {scene} | {step} | {tool} | {t} | {m['triangles']:,} | {closed} | "
                f"{m['vertex_max']:.2e} | {m['vertex_p99']:.2e} | {m['s2m_max']:.3f} | "
                f"{m['s2m_p99']:.3f} | {m['m2s_max']:.3f} | {m['m2s_p99']:.3f} | "
                f"{m['bytes'] / 1e6:.1f} |")
    for r in rows:
        short = r["scene"].split(" (")[0]
        lines.append(line(short, r["step"], "mitsdf",
                          f"{r['mitsdf']:.2f} (cold {r['mitsdf_cold']:.2f})", r["mitsdf_m"]))
        lines.append(line(short, r["step"], "mitsdf --no-creases", f"{r['mc']:.2f}",
                          r["mc_m"]))
        if "sdf" in r:
            lines.append(line(short, r["step"], "fogleman/sdf", f"{r['sdf']:.2f}", r["sdf_m"]))
    if not peer:
        lines += ["", "fogleman/sdf is not installed here (`pip install sdfcad`): its rows "
                  "are missing."]
    lines += [
        "",
        "mitsdf's vertices are moved onto the zero set (Newton, |F| <= 1e-4 step before the "
        "float32 rounding of the written vertex); with dual contouring (the default) a "
        "vertex lies on the crease or corner of its cell's crossings' tangent planes, so the "
        "surface-to-mesh distance at creases is the chord error of a curved crease, where "
        "marching cubes (`--no-creases`, and fogleman/sdf) cuts every crease.",
        "",
    ]
    return "\n".join(lines)


def main(argv=None):
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--out", help="markdown report (docs/bench/meshes.md)")
    p.add_argument("--steps", default="0.05,0.02,0.01")
    p.add_argument("--runs", type=int, default=3)
    p.add_argument("--samples", type=int, default=100_000,
                   help="surface points for the surface-to-mesh distance")
    p.add_argument("--scenes", help="indices into SCENES, e.g. 0,2 (default: all)")
    args = p.parse_args(argv)
    only = None if args.scenes is None else {int(i) for i in args.scenes.split(",")}
    run([float(s) for s in args.steps.split(",")], args.runs, args.out, args.samples, only)


if __name__ == "__main__":
    main()
