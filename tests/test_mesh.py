"""mitsdf.mesh and ``mitsdf mesh`` (issue 27): meshes measured against float64 closed forms
written here in NumPy, never against mitsdf's own field. Watertight: every edge in exactly
two faces, once each way (consistent winding); outward: the signed volume is the solid's;
no degenerate face; vertices on the zero set within 1e-3 step."""

import math
import os

import numpy as np
import pytest

import drjit as dr
import mitsuba as mi

import mitsdf
import mitsdf.mesh
from mitsdf.app import cli


def scene(body):
    return mi.load_string(f'<scene version="3.0.0">{body}</scene>')


def check_closed(v, f):
    """Watertight, consistently wound, no degenerate face; returns the signed volume."""
    assert len(f) > 0
    directed = np.concatenate([f[:, [0, 1]], f[:, [1, 2]], f[:, [2, 0]]])
    _, counts = np.unique(directed, axis=0, return_counts=True)
    assert counts.max() == 1, "an edge is used twice the same way: inconsistent winding"
    undirected = np.sort(directed, axis=1)
    _, counts = np.unique(undirected, axis=0, return_counts=True)
    assert np.all(counts == 2), f"edges in {sorted(set(counts.tolist()))} faces, not 2"
    assert np.all((f[:, 0] != f[:, 1]) & (f[:, 1] != f[:, 2]) & (f[:, 0] != f[:, 2]))
    tri = v[f]
    area = 0.5 * np.linalg.norm(np.cross(tri[:, 1] - tri[:, 0], tri[:, 2] - tri[:, 0]), axis=1)
    assert area.min() > 0.0
    return np.einsum("ij,ij->i", tri[:, 0], np.cross(tri[:, 1], tri[:, 2])).sum() / 6.0


def box64(p, half):
    q = np.abs(p) - half
    return np.linalg.norm(np.maximum(q, 0.0), axis=1) + np.minimum(q.max(axis=1), 0.0)


def surface_to_mesh(points, v, f):
    """Distance from each point to the nearest triangle (exact point-triangle distance, over
    the triangles near the point: those with a vertex within ``reach``)."""
    tri = v[f]
    out = np.empty(len(points))
    for i, p in enumerate(points):
        near = np.nonzero(np.min(np.linalg.norm(tri - p, axis=2), axis=1) < 0.2)[0]
        out[i] = min(_point_triangle(p, *tri[j]) for j in near)
    return out


def _point_triangle(p, a, b, c):
    """Ericson's closest point on triangle abc to p: the distance."""
    ab, ac, ap = b - a, c - a, p - a
    d1, d2 = ab @ ap, ac @ ap
    if d1 <= 0 and d2 <= 0:
        return np.linalg.norm(ap)
    bp = p - b
    d3, d4 = ab @ bp, ac @ bp
    if d3 >= 0 and d4 <= d3:
        return np.linalg.norm(bp)
    vc = d1 * d4 - d3 * d2
    if vc <= 0 and d1 >= 0 and d3 <= 0:
        return np.linalg.norm(p - (a + d1 / (d1 - d3) * ab))
    cp = p - c
    d5, d6 = ab @ cp, ac @ cp
    if d6 >= 0 and d5 <= d6:
        return np.linalg.norm(cp)
    vb = d5 * d2 - d1 * d6
    if vb <= 0 and d2 >= 0 and d6 <= 0:
        return np.linalg.norm(p - (a + d2 / (d2 - d6) * ac))
    va = d3 * d6 - d5 * d4
    if va <= 0 and (d4 - d3) >= 0 and (d5 - d6) >= 0:
        w = (d4 - d3) / ((d4 - d3) + (d5 - d6))
        return np.linalg.norm(p - (b + w * (c - b)))
    denom = 1.0 / (va + vb + vc)
    return np.linalg.norm(p - (a + ab * vb * denom + ac * vc * denom))


def test01_sphere_against_its_closed_form():
    h, r, c = 0.05, 0.8, np.array([0.3, -0.2, 0.1])
    s = scene(f'<shape type="sdf_sphere" id="s"><float name="radius" value="{r}"/>'
              f'<point name="center" value="{c[0]}, {c[1]}, {c[2]}"/></shape>')
    v, f, n = mitsdf.mesh.mesh(s, step=h, normals=True)
    assert v.dtype == np.float64 and v.shape[1] == 3 and f.shape[1] == 3
    dist = np.linalg.norm(v - c, axis=1) - r
    assert np.abs(dist).max() <= 1e-3 * h
    volume = check_closed(v, f)
    assert abs(volume / (4.0 / 3.0 * math.pi * r ** 3) - 1.0) < 0.01, volume
    # The normals are the field's gradient: the radial direction.
    radial = (v - c) / np.linalg.norm(v - c, axis=1)[:, None]
    assert np.einsum("ij,ij->i", n, radial).min() > 0.999


def test02_box_creases(capsys):
    """A box: every vertex on a face (float64 box distance), the volume within 1%, and the
    creases measured: surface points along the edges and the faces, distance to the mesh.
    Dual contouring (the default) puts the edges on the mesh (<= 0.01 step); marching cubes
    (creases=False) cuts them by up to 0.75 step."""
    h, half = 0.05, np.array([0.5, 0.3, 0.4])
    s = scene('<shape type="sdf_box"><vector name="half_extents" value="0.5, 0.3, 0.4"/>'
              '</shape>')
    rng = np.random.default_rng(1)
    t = rng.uniform(-1, 1, size=(300, 3))
    # Points on the 12 edges (two coordinates at +-half) and on the faces (one).
    edges = t * half
    k = rng.integers(0, 3, 300)
    for i in range(300):
        for a in range(3):
            if a != k[i]:
                edges[i, a] = np.sign(edges[i, a]) * half[a]
    # Face points a step or more from every edge (nearer, the cut crease is what they see).
    faces = t * (half - h)
    faces[np.arange(300), k] = np.sign(faces[np.arange(300), k]) * half[k]
    corners = np.array([[sx, sy, sz] for sx in (-1, 1) for sy in (-1, 1)
                        for sz in (-1, 1)]) * half
    out = {}
    for creases in (True, False):
        v, f = mitsdf.mesh.mesh(s, step=h, creases=creases)
        assert np.abs(box64(v, half)).max() <= 1e-3 * h
        volume = check_closed(v, f)
        out[creases] = (volume / np.prod(2 * half), surface_to_mesh(edges, v, f) / h,
                        surface_to_mesh(faces, v, f) / h, surface_to_mesh(corners, v, f) / h)
        with capsys.disabled():
            vol, crease, flat, corner = out[creases]
            print(f"\nbox at step {h}, creases={creases}: volume / exact {vol:.5f}, "
                  f"surface-to-mesh distance / step: edges max {crease.max():.3g} (p99 "
                  f"{np.percentile(crease, 99):.3g}), corners max {corner.max():.3g}, faces "
                  f"max {flat.max():.3g}")
    vol, crease, flat, corner = out[True]
    assert abs(vol - 1.0) < 1e-4, vol                      # measured 1 + 5e-8
    assert crease.max() <= 0.01 and corner.max() <= 0.01   # measured 1.2e-7
    assert flat.max() < 0.01
    vol, crease, flat, corner = out[False]
    assert abs(vol - 1.0) < 0.01, vol
    assert 0.5 < crease.max() < 1.0                        # measured 0.75
    assert flat.max() < 0.1


def test02b_dual_contouring_falls_back_where_not_manifold(monkeypatch):
    """Where two cells' patches would meet twice across a face, the mesher uses marching
    cubes: forced here by making every case look so; the mesh is marching cubes' (its
    triangle count) and still closed."""
    from mitsdf.mesh import extract
    s = scene('<shape type="sdf_sphere"><float name="radius" value="0.5"/></shape>')
    v_mc, f_mc = mitsdf.mesh.mesh(s, step=0.1, creases=False)
    table, count, twice = extract._patch_table()
    monkeypatch.setattr(extract, "_PATCHES", (table, count, np.full_like(twice, 63)))
    v, f = mitsdf.mesh.mesh(s, step=0.1)
    assert len(f) == len(f_mc)
    check_closed(v, f)


def test02c_patch_table():
    """The dual marching cubes table: the single-corner case has one patch of 3 crossings,
    two opposite corners two patches, a face-diagonal pair two (inside corners cut off
    alone), the complement of that one (its outside corners joined across the face)."""
    from mitsdf.mesh import extract
    table, count, twice = extract._patch_table()
    assert count[0] == count[255] == 0
    assert count[1] == 1 and (table[1] >= 0).sum() == 3
    assert count[1 | 128] == 2                 # corners 0 and 7: opposite
    assert count[1 | 8] == 2                   # corners 0 and 3 (x + 2y): a face's diagonal
    assert count[255 & ~(1 | 8)] == 1
    assert count.max() == 4


def test03_union_composite_and_scaled_to_world():
    """A hard sdf_union of two spheres (overlapping) placed by a to_world that scales by 1.5
    and translates: vertices on the float64 union, the volume that of two overlapping
    spheres (the lens formula)."""
    h = 0.05
    s = scene('<shape type="sdf_union" id="u">'
              '<transform name="to_world"><scale value="1.5"/><translate value="0.2, 0, 0"/>'
              '</transform>'
              '<shape type="sdf_sphere"><float name="radius" value="0.5"/></shape>'
              '<shape type="sdf_sphere"><float name="radius" value="0.4"/>'
              '<point name="center" value="0.6, 0, 0"/></shape></shape>')
    v, f = mitsdf.mesh.mesh(s, step=h)
    c1, r1 = np.array([0.2, 0, 0]), 0.75
    c2, r2 = np.array([0.2 + 0.9, 0, 0]), 0.6
    dist = np.minimum(np.linalg.norm(v - c1, axis=1) - r1, np.linalg.norm(v - c2, axis=1) - r2)
    assert np.abs(dist).max() <= 1e-3 * h
    d = 0.9
    lens = math.pi * (r1 + r2 - d) ** 2 * (d * d + 2 * d * (r1 + r2) - 3 * (r1 - r2) ** 2) \
        / (12 * d)
    exact = 4.0 / 3.0 * math.pi * (r1 ** 3 + r2 ** 3) - lens
    assert abs(check_closed(v, f) / exact - 1.0) < 0.01


def test04_scaled_sphere_and_several_shapes():
    """A to_world with a non-uniform scale (an ellipsoid from a sphere) beside a box: every
    SDF shape of the scene, in world space; the ellipsoid's vertices satisfy its implicit
    equation (a float64 check of the shape, not of a distance)."""
    h = 0.04
    s = scene('<shape type="sdf_sphere" id="e"><float name="radius" value="1"/>'
              '<transform name="to_world"><scale value="0.6, 0.3, 0.4"/></transform></shape>'
              '<shape type="sdf_box" id="b"><vector name="half_extents" value="0.2, 0.2, 0.2"/>'
              '<point name="center" value="2, 0, 0"/></shape>')
    v, f = mitsdf.mesh.mesh(s, step=h)
    check_closed(v, f)
    ell = v[:, 0] < 1.0
    assert ell.any() and (~ell).any()
    e = v[ell] / [0.6, 0.3, 0.4]
    # |x/a| = 1 + delta: the point is (1 + delta) times one of the ellipsoid's, whose norm
    # is at most the largest semi-axis, so its distance is at most delta * 0.6.
    assert np.abs(np.linalg.norm(e, axis=1) - 1.0).max() * 0.6 <= 1e-3 * h
    assert np.abs(box64(v[~ell] - [2, 0, 0], np.array([0.2] * 3))).max() <= 1e-3 * h
    # One shape by id, and resolution instead of step.
    v2, f2 = mitsdf.mesh.mesh(s, resolution=20, shape_id="b")
    assert np.abs(box64(v2 - [2, 0, 0], np.array([0.2] * 3))).max() <= 1e-3 * 0.4 / 20 * 1.1
    check_closed(v2, f2)


def test05_refusals():
    s = scene('<shape type="sdf_sphere" id="s"/><shape type="sdf_plane" id="floor">'
              '<float name="offset" value="-1"/></shape>')
    with pytest.raises(ValueError, match="sdf_plane 'floor' is unbounded"):
        mitsdf.mesh.mesh(s, step=0.1)
    for bad in (0.0, -1.0, float("nan")):
        with pytest.raises(ValueError, match="step must be"):
            mitsdf.mesh.mesh(s, step=bad, shape_id="s")
    with pytest.raises(ValueError, match="no SDF shape with id 'nope'"):
        mitsdf.mesh.mesh(s, step=0.1, shape_id="nope")
    with pytest.raises(ValueError, match="no SDF shape"):
        mitsdf.mesh.mesh(scene('<shape type="sphere"/>'), step=0.1)
    with pytest.raises(ValueError, match="region to mesh is empty"):
        mitsdf.mesh.mesh(s, step=0.1, shape_id="s", box=((5, 5, 5), (6, 6, 6)))
    tiny = scene('<shape type="sdf_sphere"><float name="radius" value="0.001"/></shape>')
    with pytest.raises(ValueError, match="no surface found"):
        mitsdf.mesh.mesh(tiny, step=0.5)
    for msg in (str(e) for e in _errors(s)):
        assert "\n" not in msg


def _errors(s):
    out = []
    for kw in ({"step": 0.1}, {"step": -1.0, "shape_id": "s"}, {"step": 0.1, "shape_id": "x"}):
        try:
            mitsdf.mesh.mesh(s, **kw)
        except ValueError as e:
            out.append(e)
    assert len(out) == 3
    return out


def test06_plane_in_a_box_is_a_closed_slab():
    """With a box the plane is cut to it: a closed slab from the box's floor to the plane."""
    h = 0.1
    s = scene('<shape type="sdf_plane" id="floor"><float name="offset" value="-0.5"/>'
              '</shape>')
    v, f = mitsdf.mesh.mesh(s, step=h, box=((-1, -1, -1), (1, 1, 1)))
    # The slab's 12 edges are creases, kept by dual contouring (measured: the volume exact to
    # 1e-15); marching cubes cuts them, 1.1% of the volume at this step.
    assert abs(check_closed(v, f) / (2 * 2 * 0.5) - 1.0) < 1e-6
    v_mc, f_mc = mitsdf.mesh.mesh(s, step=h, box=((-1, -1, -1), (1, 1, 1)), creases=False)
    assert 0.005 < 1.0 - check_closed(v_mc, f_mc) / (2 * 2 * 0.5) < 0.02
    top = v[:, 1] > -0.9
    assert np.abs(v[top & (np.abs(v[:, 0]) < 0.9) & (np.abs(v[:, 2]) < 0.9), 1] + 0.5).max() \
        <= 1e-3 * h


def run(capsys, *args):
    code = cli.main([str(a) for a in args])
    out, err = capsys.readouterr()
    return code, out, err


SPHERE = ('<?xml version="1.0"?><scene version="3.0.0"><shape type="sdf_sphere" id="ball">'
          '<float name="radius" value="0.5"/></shape><shape type="sdf_plane" id="floor">'
          '<float name="offset" value="-0.5"/></shape></scene>')


def read_ply(path):
    data = open(path, "rb").read()
    head, body = data.split(b"end_header\n", 1)
    lines = head.decode("ascii").splitlines()
    assert lines[:2] == ["ply", "format binary_little_endian 1.0"]
    nv = int(next(ln for ln in lines if ln.startswith("element vertex")).split()[-1])
    nf = int(next(ln for ln in lines if ln.startswith("element face")).split()[-1])
    props = [ln.split()[-1] for ln in lines if ln.startswith("property float")]
    v = np.frombuffer(body[:nv * 4 * len(props)], "<f4").reshape(nv, len(props))
    rec = np.frombuffer(body[nv * 4 * len(props):], dtype=[("n", "u1"), ("i", "<i4", (3,))])
    assert len(rec) == nf and np.all(rec["n"] == 3)
    return props, v, rec["i"].astype(np.int64)


def test07_cli_writes_ply_obj_stl(tmp_path, capsys):
    xml = tmp_path / "s.xml"
    xml.write_text(SPHERE)
    out = tmp_path / "ball.ply"
    code, stdout, err = run(capsys, "mesh", xml, "-o", out, "--step", "0.05", "--shape", "ball")
    assert code == 0, err
    assert stdout.strip() == str(out)
    props, data, faces = read_ply(out)
    assert props == ["x", "y", "z", "nx", "ny", "nz", "u", "v"]
    v, n = data[:, :3].astype(np.float64), data[:, 3:6].astype(np.float64)
    assert np.abs(np.linalg.norm(v, axis=1) - 0.5).max() <= 1e-3 * 0.05 + 1e-6
    assert np.einsum("ij,ij->i", n, v / np.linalg.norm(v, axis=1)[:, None]).min() > 0.999
    check_closed(v, faces)
    assert not [p for p in os.listdir(tmp_path) if p.endswith(".part")]
    # The whole scene within a box (the plane cut to it), to OBJ and STL.
    for ext in ("obj", "stl"):
        path = tmp_path / f"all.{ext}"
        code, _, err = run(capsys, "mesh", xml, "-o", path, "--resolution", "16", "--quiet",
                           "--box=-1,-1,-1,1,1,1")
        assert code == 0, err
        assert path.stat().st_size > 0
    # --no-creases: marching cubes, the slab's edges cut (more volume lost than with creases).
    volumes = []
    for extra in ([], ["--no-creases"]):
        path = tmp_path / "slab.ply"
        code, _, err = run(capsys, "mesh", xml, "-o", path, "--resolution", "16", "--quiet",
                           "--shape", "floor", "--box=-1,-1,-1,1,1,1", *extra)
        assert code == 0, err
        _, data, fc = read_ply(path)
        volumes.append(check_closed(data[:, :3].astype(np.float64), fc))
    assert abs(volumes[0] - 2.0) < 1e-4 and volumes[1] < 2.0 - 0.01, volumes
    stl = (tmp_path / "all.stl").read_bytes()
    assert len(stl) == 84 + 50 * int(np.frombuffer(stl[80:84], "<u4")[0])
    obj = (tmp_path / "all.obj").read_text().splitlines()
    assert any(ln.startswith("v ") for ln in obj) and any(ln.startswith("f ") for ln in obj)


def test08_cli_bad_input_exit_2_and_no_file(tmp_path, capsys):
    xml = tmp_path / "s.xml"
    xml.write_text(SPHERE)
    out = tmp_path / "m.ply"
    cases = [
        (["--step", "0.1"], "unbounded"),                   # the plane, no --box
        (["--step", "0", "--shape", "ball"], "--step"),
        (["--step", "-0.5", "--shape", "ball"], "--step"),
        (["--step", "0.1", "--shape", "nope"], "no SDF shape with id 'nope'"),
        (["--step", "0.1", "--resolution", "8"], "not allowed with"),
        (["--box", "1,2,3"], "--box must be six numbers"),
    ]
    for extra, words in cases:
        code, _, err = run(capsys, "mesh", xml, "-o", out, *extra)
        assert code == 2, (extra, err)
        lines = err.strip().splitlines()
        assert len(lines) == 1 and lines[0].startswith("mitsdf: error:") and words in lines[0], \
            (extra, err)
        assert os.listdir(tmp_path) == ["s.xml"], (extra, os.listdir(tmp_path))
    for target, words in ((tmp_path / "m.png", "extension"),
                          (tmp_path / "nofolder" / "m.ply", "does not exist")):
        code, _, err = run(capsys, "mesh", xml, "-o", target, "--shape", "ball")
        assert code == 2 and words in err, err
    code, _, err = run(capsys, "mesh", tmp_path / "missing.xml", "-o", out)
    assert code == 2 and "no such file" in err
    empty = tmp_path / "empty.xml"
    empty.write_text('<scene version="3.0.0"><shape type="sphere"/></scene>')
    code, _, err = run(capsys, "mesh", empty, "-o", out)
    assert code == 2 and "no SDF shape" in err
    assert not out.exists()


def test09_writer_leaves_nothing_half_written(tmp_path, monkeypatch):
    v = np.array([[0, 0, 0], [1, 0, 0], [0, 1, 0]], float)
    f = np.array([[0, 1, 2]])
    from mitsdf.mesh import files

    def broken(out, *a):
        out.write(b"half")
        raise OSError("disk full")
    monkeypatch.setattr(files, "_ply", broken)
    with pytest.raises(OSError, match="disk full"):
        mitsdf.mesh.write(str(tmp_path / "x.ply"), v, f)
    assert os.listdir(tmp_path) == []
    with pytest.raises(ValueError, match="extension"):
        mitsdf.mesh.write(str(tmp_path / "x.dae"), v, f)


def sphere_uv64(l):
    """Mitsuba's sphere parameterisation of the local point l, float64: u = atan2(y, x) in
    turns [0, 1), v = acos(z / |l|) / pi."""
    u = np.arctan2(l[:, 1], l[:, 0]) / (2 * math.pi)
    u = np.where(u < 0, u + 1, u)
    return np.stack([u, np.arccos(np.clip(l[:, 2] / np.linalg.norm(l, axis=1), -1, 1))
                     / math.pi], 1)


def test10_uv_in_the_ply_read_by_mitsuba(tmp_path, capsys):
    """``mitsdf mesh`` writes u, v vertex properties where the shape has a parameterisation:
    read back by Mitsuba's ``ply`` loader as vertex_texcoords, equal to the float64
    parameterisation at the vertices. A sphere placed by a rotating and translating to_world
    (uv in its local frame), a union of two spheres (the nearest child's uv), and the Menger
    sponge (no parameterisation: no u, v)."""
    rot = '<rotate x="1" angle="30"/><translate value="0.2, -0.1, 0.3"/>'
    cases = {
        "ball": ('<shape type="sdf_sphere" id="ball"><float name="radius" value="0.5"/>'
                 f'<transform name="to_world">{rot}</transform></shape>'),
        "pair": ('<shape type="sdf_union" id="pair">'
                 '<shape type="sdf_sphere"><float name="radius" value="0.4"/></shape>'
                 '<shape type="sdf_sphere"><float name="radius" value="0.3"/>'
                 '<point name="center" value="0.5, 0.1, 0"/></shape></shape>'),
        "sponge": '<shape type="sdf_menger" id="sponge"><float name="size" value="0.5"/></shape>',
    }
    a = math.radians(30)
    r = np.array([[1, 0, 0], [0, math.cos(a), -math.sin(a)], [0, math.sin(a), math.cos(a)]])
    for name, body in cases.items():
        xml = tmp_path / f"{name}.xml"
        xml.write_text(f'<scene version="3.0.0">{body}</scene>')
        out = tmp_path / f"{name}.ply"
        code, _, err = run(capsys, "mesh", xml, "-o", out, "--step", "0.05", "--quiet")
        assert code == 0, err
        mesh = mi.load_dict({"type": "ply", "filename": str(out)})
        params = mi.traverse(mesh)
        v = np.array(params["vertex_positions"], np.float64).reshape(-1, 3)
        if name == "sponge":
            assert dr.width(params["vertex_texcoords"]) == 0
            assert read_ply(out)[0] == ["x", "y", "z", "nx", "ny", "nz"]
            continue
        uv = np.array(params["vertex_texcoords"], np.float64).reshape(-1, 2)
        assert uv.shape == (len(v), 2)
        if name == "ball":
            local = (v - [0.2, -0.1, 0.3]) @ r      # to_local: the inverse rotation
            ref = sphere_uv64(local)
        else:
            c1, c2 = np.zeros(3), np.array([0.5, 0.1, 0])
            d1 = np.abs(np.linalg.norm(v - c1, axis=1) - 0.4)
            d2 = np.abs(np.linalg.norm(v - c2, axis=1) - 0.3)
            ref = np.where((d1 <= d2)[:, None], sphere_uv64(v - c1), sphere_uv64(v - c2))
            assert (d1 <= d2).any() and (d2 < d1).any()
        du = np.abs(uv - ref)
        du[:, 0] = np.minimum(du[:, 0], 1 - du[:, 0])   # u wraps at the seam
        # Away from the seam where both children are as near (the crease of the union).
        clear = np.ones(len(v), bool) if name == "ball" else np.abs(d1 - d2) > 1e-4
        assert du[clear].max() < 1e-5, (name, du[clear].max())
        assert clear.sum() > 0.9 * len(v)


def test11_against_a_real_fogleman_sdf_run(tmp_path):
    """The peer itself (fogleman/sdf, ``sdfcad`` in the test extra) on its README example at
    step 0.05, and mitsdf on the same shape (``mitsdf_studies/scenes/mesh_fogleman.xml``),
    both measured against the float64 field (``mitsdf_studies.mesh_bench``): both watertight,
    mitsdf's vertices within 1e-3 step of the surface and nearer than the peer's, its creases
    sharper (surface-to-mesh distance). Measured here at step 0.05: vertices 1.0e-4 vs 0.17
    step off the surface, surface to mesh 0.15 vs 0.66 step at most (18 s with the peer's
    process; at step 0.01 in docs/bench/meshes.md)."""
    import subprocess
    import sys

    from mitsdf_studies import mesh_bench as bench

    h = 0.05
    peer_py, theirs, ours = tmp_path / "peer.py", tmp_path / "sdf.stl", tmp_path / "mitsdf.stl"
    peer_py.write_text(bench.PEER)
    subprocess.run([sys.executable, str(peer_py), str(theirs), str(h)], check=True,
                   capture_output=True)
    scene = mi.load_file(bench.SCENE)
    v, f = mitsdf.mesh.mesh(scene, step=h)
    mitsdf.mesh.write(str(ours), v, f)
    surface = bench.surface_points(20000, np.random.default_rng(7), bench.field64, 0.8)
    m, p = bench.measure(str(ours), h, surface, bench.field64), \
        bench.measure(str(theirs), h, surface, bench.field64)
    print("mitsdf", m, "\nsdf", p)
    assert m["watertight"] and p["watertight"] and m["degenerate"] == 0
    assert m["vertex_max"] <= 1e-3 < p["vertex_max"]
    assert m["s2m_max"] < 0.5 * p["s2m_max"], (m["s2m_max"], p["s2m_max"])


def test12_menger_vertices_on_the_surface():
    """The Menger sponge (sdf_menger, 3 levels) at steps 0.05 and 0.02: every vertex within
    1e-3 step of the float64 field (``mitsdf_studies.mesh_bench.menger64``, the sponge's
    1-Lipschitz bound, zero exactly on its surface), closed. Its inner corners are kinks
    where a plain Newton iteration cycled: 387 vertices above 1e-3 step at 0.05, up to 0.58
    step at 0.02, before its steps were safeguarded (kept only where they lower |F|) with a
    bisection to the cell's corner of the other sign behind them; measured after: 1.0e-4."""
    from mitsdf_studies import mesh_bench as bench
    s = mi.load_string(bench.MENGER_XML)
    for h in (0.05, 0.02):
        v, f = mitsdf.mesh.mesh(s, step=h)
        err = np.abs(bench.menger64(v)) / h
        print(f"Menger at step {h}: {len(v)} vertices, |F| max {err.max():.2e} step")
        assert err.max() <= 1e-3, (h, err.max(), int((err > 1e-3).sum()))
        check_closed(v, f)
