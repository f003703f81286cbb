"""Mesh writers: binary little-endian PLY (with per-vertex normals and uv), OBJ, binary STL.

NumPy writers, no dependency: each file is written to a temporary file in the same folder and
renamed onto ``path`` (``os.replace``), so a failed or interrupted write leaves nothing
half-written under that name.
"""

import os
import tempfile

import numpy as np

FORMATS = (".ply", ".obj", ".stl")


def _check(vertices, faces, normals, uv=None):
    v = np.asarray(vertices, np.float64)
    f = np.asarray(faces)
    if v.ndim != 2 or v.shape[1] != 3:
        raise ValueError(f"vertices must be (N, 3) (got {v.shape})")
    if f.ndim != 2 or f.shape[1] != 3 or (f.size and (f.min() < 0 or f.max() >= len(v))):
        raise ValueError(f"faces must be (M, 3) indices into the {len(v)} vertices")
    n = None
    if normals is not None:
        n = np.asarray(normals, np.float64)
        if n.shape != v.shape:
            raise ValueError(f"normals must be (N, 3) like the vertices (got {n.shape})")
    t = None
    if uv is not None:
        t = np.asarray(uv, np.float64)
        if t.shape != (len(v), 2):
            raise ValueError(f"uv must be (N, 2), one per vertex (got {t.shape})")
    return v, f.astype(np.int64), n, t


def _ply(out, v, f, n, t):
    props = ["x", "y", "z"] + (["nx", "ny", "nz"] if n is not None else []) + (
        ["u", "v"] if t is not None else [])
    header = ["ply", "format binary_little_endian 1.0", "comment mitsdf mesh",
              f"element vertex {len(v)}"]
    header += [f"property float {p}" for p in props]
    header += [f"element face {len(f)}", "property list uchar int vertex_indices",
               "end_header"]
    out.write(("\n".join(header) + "\n").encode("ascii"))
    data = np.hstack([a for a in (v, n, t) if a is not None])
    out.write(np.ascontiguousarray(data, "<f4").tobytes())
    rec = np.empty(len(f), dtype=[("n", "u1"), ("i", "<i4", (3,))])
    rec["n"] = 3
    rec["i"] = f
    out.write(rec.tobytes())


def _obj(out, v, f, n, t):
    out.write(b"# mitsdf mesh\n")
    np.savetxt(out, v, fmt="v %.9g %.9g %.9g")
    if t is not None:
        np.savetxt(out, t, fmt="vt %.9g %.9g")
    if n is not None:
        np.savetxt(out, n, fmt="vn %.6g %.6g %.6g")
    i = f + 1
    if n is not None and t is not None:
        np.savetxt(out, np.repeat(i, 3, axis=1), fmt="f" + " %d/%d/%d" * 3)
    elif n is not None:
        np.savetxt(out, np.repeat(i, 2, axis=1), fmt="f" + " %d//%d" * 3)
    elif t is not None:
        np.savetxt(out, np.repeat(i, 2, axis=1), fmt="f" + " %d/%d" * 3)
    else:
        np.savetxt(out, i, fmt="f %d %d %d")


def _stl(out, v, f, n, t):
    tri = v[f]                                  # (M, 3, 3)
    normal = np.cross(tri[:, 1] - tri[:, 0], tri[:, 2] - tri[:, 0])
    length = np.linalg.norm(normal, axis=1, keepdims=True)
    normal = np.divide(normal, length, out=np.zeros_like(normal), where=length > 0)
    rec = np.zeros(len(f), dtype=[("n", "<f4", (3,)), ("v", "<f4", (3, 3)), ("a", "<u2")])
    rec["n"] = normal
    rec["v"] = tri
    header = b"mitsdf mesh (binary STL)".ljust(80, b" ")
    out.write(header)
    out.write(np.uint32(len(f)).astype("<u4").tobytes())
    out.write(rec.tobytes())


def write(path, vertices, faces, normals=None, uv=None):
    """Write the mesh to ``path``: .ply (binary little-endian, normals as nx ny nz and uv as
    u v where given, the names Mitsuba's ``ply`` reads), .obj (normals as vn, uv as vt where
    given) or .stl (binary; face normals from the winding; no uv).
    Atomic: a temporary file in the same folder, renamed onto ``path``."""
    ext = os.path.splitext(path)[1].lower()
    if ext not in FORMATS:
        raise ValueError(f"cannot write {path!r}: the format is chosen by the extension, one "
                         f"of {', '.join(FORMATS)}")
    v, f, n, t = _check(vertices, faces, normals, uv)
    writer = {".ply": _ply, ".obj": _obj, ".stl": _stl}[ext]
    folder = os.path.dirname(os.path.abspath(path))
    fd, tmp = tempfile.mkstemp(dir=folder, prefix="." + os.path.basename(path) + ".",
                               suffix=".part")
    try:
        with os.fdopen(fd, "wb") as out:
            writer(out, v, f, n, t)
        os.chmod(tmp, 0o666 & ~_umask())
        os.replace(tmp, path)
    except BaseException:
        try:
            os.unlink(tmp)
        except OSError:
            pass
        raise
    return path


def _umask():
    mask = os.umask(0)
    os.umask(mask)
    return mask
