"""Signed distance of a triangle mesh on a grid: four libraries compared (issue 28 item 2).

An icosphere of radius R = 1 (5 subdivisions: 20,480 triangles, 10,242 vertices) sampled on
the vertices of an N^3 grid over [-1.2, 1.2]^3; each library's distance against the analytic
sphere |p| - R (inside < 0), timed (median of ``repeats`` calls after one warm-up). The
mesh's chords sit inside the sphere by at most R (1 - cos(half the largest edge angle)), so
the distances differ from the analytic sphere's by about that much (``chord``): the error is
reported with that bound beside it, and the sign errors (points whose sign disagrees with the
analytic sphere further than ``chord`` from its surface).

    .venv/bin/python -m mitsdf_studies.mesh_sdf_compare [N [LIBRARY,... [REPEATS]]]

A library that is not installed is reported as such. The numbers are in the docstring of
mitsdf/mesh/grids.py.
"""

import sys
import time

import numpy as np

CHUNK = 16384      # trimesh's points per call


def icosphere(subdivisions=5, radius=1.0):
    """(vertices float64 (V, 3), faces int64 (F, 3)), outward-wound, closed, shared
    vertices: an icosahedron subdivided ``subdivisions`` times, projected onto the sphere."""
    t = (1.0 + 5 ** 0.5) / 2.0
    v = [(-1, t, 0), (1, t, 0), (-1, -t, 0), (1, -t, 0), (0, -1, t), (0, 1, t), (0, -1, -t),
         (0, 1, -t), (t, 0, -1), (t, 0, 1), (-t, 0, -1), (-t, 0, 1)]
    f = [(0, 11, 5), (0, 5, 1), (0, 1, 7), (0, 7, 10), (0, 10, 11), (1, 5, 9), (5, 11, 4),
         (11, 10, 2), (10, 7, 6), (7, 1, 8), (3, 9, 4), (3, 4, 2), (3, 2, 6), (3, 6, 8),
         (3, 8, 9), (4, 9, 5), (2, 4, 11), (6, 2, 10), (8, 6, 7), (9, 8, 1)]
    verts = [np.array(p, float) / np.linalg.norm(p) for p in v]
    faces = np.array(f, np.int64)
    for _ in range(subdivisions):
        cache = {}

        def mid(a, b):
            key = (min(a, b), max(a, b))
            if key not in cache:
                m = verts[a] + verts[b]
                verts.append(m / np.linalg.norm(m))
                cache[key] = len(verts) - 1
            return cache[key]

        out = []
        for a, b, c in faces:
            ab, bc, ca = mid(a, b), mid(b, c), mid(c, a)
            out += [(a, ab, ca), (b, bc, ab), (c, ca, bc), (ab, bc, ca)]
        faces = np.array(out, np.int64)
    return np.array(verts) * radius, faces


def chord_depth(v, f, radius=1.0):
    """How far inside the sphere the mesh's faces reach (at their centroids, an upper bound
    for the flat triangles of an icosphere)."""
    return float(radius - np.linalg.norm(v[f].mean(1), axis=1).min())


def libraries():
    """name -> function(v, f, points) -> signed distance (negative inside)."""
    out = {}
    try:
        import point_cloud_utils as pcu

        def pcu_sd(v, f, p):
            d, _, _ = pcu.signed_distance_to_mesh(np.ascontiguousarray(p),
                                                   np.ascontiguousarray(v),
                                                   np.ascontiguousarray(f))
            return d
        out["point-cloud-utils"] = pcu_sd
    except ImportError:
        pass
    try:
        from pysdf import SDF

        def pysdf_sd(v, f, p):
            return -SDF(v.astype(np.float32), f.astype(np.uint32))(p.astype(np.float32))
        out["pysdf"] = pysdf_sd
    except ImportError:
        pass
    try:
        import trimesh

        def trimesh_sd(v, f, p):
            # In chunks: all 262,144 points at once raise MemoryError (78,701,262 candidate
            # faces over trimesh's _MEMORY_LIMIT).
            m = trimesh.Trimesh(v, f, process=False)
            return np.concatenate([-trimesh.proximity.signed_distance(m, p[s:s + CHUNK])
                                   for s in range(0, len(p), CHUNK)])
        out["trimesh"] = trimesh_sd
    except ImportError:
        pass
    try:
        import open3d as o3d

        def o3d_sd(v, f, p):
            scene = o3d.t.geometry.RaycastingScene()
            scene.add_triangles(o3d.core.Tensor(v.astype(np.float32)),
                                o3d.core.Tensor(f.astype(np.uint32)))
            return scene.compute_signed_distance(
                o3d.core.Tensor(p.astype(np.float32))).numpy()
        out["open3d"] = o3d_sd
    except ImportError:
        pass
    return out


def compare(n=64, repeats=3, names=None, subdivisions=5):
    """The table: (name, median seconds, max |d - analytic|, sign errors) per library."""
    v, f = icosphere(subdivisions)
    chord = chord_depth(v, f)
    x = np.linspace(-1.2, 1.2, n)
    p = np.stack(np.meshgrid(x, x, x, indexing="ij"), -1).reshape(-1, 3)
    exact = np.linalg.norm(p, axis=1) - 1.0
    rows = []
    for name, fn in libraries().items():
        if names and name not in names:
            continue
        try:
            d = np.asarray(fn(v, f, p), np.float64)     # warm-up (and the result)
        except Exception as e:                          # trimesh: MemoryError at 64^3
            rows.append((name, None, f"{type(e).__name__}: {e}", None))
            continue
        times = []
        for _ in range(repeats):
            t0 = time.perf_counter()
            fn(v, f, p)
            times.append(time.perf_counter() - t0)
        err = np.abs(d - exact)
        far = np.abs(exact) > chord + 1e-6
        wrong = int((np.sign(d[far]) != np.sign(exact[far])).sum())
        rows.append((name, float(np.median(times)), float(err.max()), wrong))
    return {"triangles": len(f), "samples": len(p), "chord": chord, "rows": rows}


def main(argv=None):
    argv = sys.argv[1:] if argv is None else argv
    n = int(argv[0]) if argv else 64
    names = argv[1].split(",") if len(argv) > 1 else None
    repeats = int(argv[2]) if len(argv) > 2 else 3
    r = compare(n, repeats, names)
    print(f"{r['triangles']} triangles, {r['samples']} samples ({n}^3), chord depth "
          f"{r['chord']:.2e}")
    for name, t, err, wrong in r["rows"]:
        if t is None:
            print(f"{name:18s} failed: {err}")
            continue
        print(f"{name:18s} {t * 1000:9.1f} ms   max |d - analytic| {err:.2e}   "
              f"sign errors {wrong}")


if __name__ == "__main__":
    main()
