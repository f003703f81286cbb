"""Meshes: ``mitsdf mesh`` against fogleman/sdf (``pip install sdfcad``) on fogleman/sdf's
README example, ``sphere(1) & box(1.5)`` minus cylinders of radius 0.5 along x, y and z
(mitsdf: mitsdf_studies/scenes/mesh_fogleman.xml), at three steps.

Each side runs as a whole process writing a binary STL (wall time, interleaved, the median of
``--runs``); mitsdf also once with an empty Dr.Jit kernel cache (HOME in a fresh folder: the
first run on a machine compiles its kernels). Both STLs are then read and measured against a
float64 NumPy field of the shape: triangles, watertightness (every edge in two faces once the
STL's corners are welded by position), vertex error |F(v)| and face-centroid error in steps,
and the distance from points of the true surface (random points moved onto it by float64
Newton steps) to the mesh, in steps. Results as markdown to ``--out`` (docs/bench/meshes.md).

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


def field64(p):
    """The example's field in float64 (the same CSG of exact distances as both sides)."""
    sph = np.linalg.norm(p, axis=1) - 1.0
    q = np.abs(p) - 0.75
    box = np.linalg.norm(np.maximum(q, 0.0), axis=1) + np.minimum(q.max(axis=1), 0.0)
    cx = np.hypot(p[:, 1], p[:, 2]) - 0.5
    cy = np.hypot(p[:, 0], p[:, 2]) - 0.5
    cz = np.hypot(p[:, 0], p[:, 1]) - 0.5
    return np.maximum(np.maximum(sph, box), -np.minimum(np.minimum(cx, cy), cz))


def gradient64(p, eps=1e-7):
    g = np.empty_like(p)
    for a in range(3):
        e = np.zeros(3)
        e[a] = eps
        g[:, a] = (field64(p + e) - field64(p - e)) / (2 * eps)
    return g


def surface_points(n, rng):
    """Points on the true surface: random points near it, moved by float64 Newton steps;
    those that converged (|F| < 1e-12)."""
    p = rng.uniform(-0.8, 0.8, size=(n * 4, 3))
    for _ in range(60):
        f = field64(p)
        g = gradient64(p)
        p = p - (f / np.maximum((g * g).sum(1), 1e-12))[:, None] * g
    ok = np.abs(field64(p)) < 1e-12
    return p[ok][:n]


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


def measure(path, h, surface):
    verts, faces = read_stl(path)
    closed, degenerate = watertight(faces)
    ve = np.abs(field64(verts)) / h
    ce = np.abs(field64(verts[faces].mean(axis=1))) / h
    sm = surface_to_mesh(surface, verts, faces) / h
    return {"triangles": len(faces), "watertight": closed, "degenerate": degenerate,
            "vertex_max": ve.max(), "vertex_p99": np.percentile(ve, 99),
            "centroid_p99": np.percentile(ce, 99), "s2m_max": sm.max(),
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


def run(steps, runs, out, samples):
    rng = np.random.default_rng(7)
    surface = surface_points(samples, rng)
    peer = have_peer()
    work = tempfile.mkdtemp(prefix="mesh_bench_")
    peer_py = os.path.join(work, "peer.py")
    with open(peer_py, "w") as fh:
        fh.write(PEER)
    rows = []
    load = [os.getloadavg()[0]]
    for h in steps:
        ours = os.path.join(work, f"mitsdf_{h}.stl")
        theirs = os.path.join(work, f"sdf_{h}.stl")
        mine = [sys.executable, "-m", "mitsdf.cli", "mesh", SCENE, "-o", ours, "--step",
                str(h), "--quiet"]
        env = dict(os.environ, HOME=tempfile.mkdtemp(prefix="home_", dir=work))
        cold = wall(mine, env)
        times = {"mitsdf": [], "sdf": []}
        for _ in range(runs):
            times["mitsdf"].append(wall(mine))
            if peer:
                times["sdf"].append(wall([sys.executable, peer_py, theirs, str(h)]))
        row = {"step": h, "mitsdf_cold": cold, "mitsdf": statistics.median(times["mitsdf"]),
               "mitsdf_m": measure(ours, h, surface)}
        if peer:
            row["sdf"] = statistics.median(times["sdf"])
            row["sdf_m"] = measure(theirs, h, surface)
        rows.append(row)
        sys.stderr.write(f"mesh_bench: step {h} done\n")
    load.append(os.getloadavg()[0])
    text = report(rows, runs, peer, len(surface), load)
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
        "fogleman/sdf's README example, `sphere(1) & box(1.5)` minus `cylinder(0.5)` along x, "
        "y and z; mitsdf: `mitsdf_studies/scenes/mesh_fogleman.xml` (sdf_difference of an "
        "sdf_intersection and three sdf_cylinder). Each side is a whole process writing a "
        f"binary STL: wall time, median of {runs} interleaved runs (Dr.Jit kernel cache warm); "
        "mitsdf cold: one run with an empty kernel cache (a fresh HOME), as on a new machine.",
        "",
        "Errors in steps against a float64 field of the shape: vertex |F| (max, p99), face "
        f"centroids |F| (p99), and surface to mesh: {samples:,} points of the true surface "
        "(float64 Newton) to the nearest triangle (max, p99; the largest are at creases). "
        "Watertight: every edge in exactly two faces, once each way, after welding the STL's "
        "corners by position.",
        "",
        "| step | tool | time (s) | triangles | watertight | vertex max | vertex p99 | "
        "centroid p99 | surface-to-mesh max | p99 | STL MB |",
        "| --- | --- | --- | --- | --- | --- | --- | --- | --- | --- | --- |",
    ]

    def line(step, tool, t, m):
        closed = "yes" if m["watertight"] else "no"
        if m["degenerate"]:
            closed += f" ({m['degenerate']} degenerate)"
        return (f"| {step} | {tool} | {t} | {m['triangles']:,} | {closed} | "
                f"{m['vertex_max']:.2e} | {m['vertex_p99']:.2e} | {m['centroid_p99']:.3f} | "
                f"{m['s2m_max']:.3f} | {m['s2m_p99']:.3f} | {m['bytes'] / 1e6:.1f} |")
    for r in rows:
        lines.append(line(r["step"], "mitsdf", f"{r['mitsdf']:.2f} (cold {r['mitsdf_cold']:.2f})",
                          r["mitsdf_m"]))
        if peer:
            lines.append(line(r["step"], "fogleman/sdf", f"{r['sdf']:.2f}", r["sdf_m"]))
    if not peer:
        lines += ["", "fogleman/sdf is not installed here (`pip install sdfcad`): its rows "
                  "are missing."]
    lines += [
        "",
        "mitsdf's vertices are moved onto the zero set (Newton, |F| <= 1e-4 step); its creases "
        "are not placed on the crease yet (no dual contouring): a triangle across a crease "
        "cuts it, which the surface-to-mesh column shows.",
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
    args = p.parse_args(argv)
    run([float(s) for s in args.steps.split(",")], args.runs, args.out, args.samples)


if __name__ == "__main__":
    main()
