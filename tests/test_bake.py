"""mitsdf.bake and ``mitsdf render --bake`` (issue 27, item 2): SDF shapes replaced by meshes
so that Mitsuba's own integrators render them.

The references are not the bake itself: ``sdf_path`` on the SDF scene (which agrees with
``path`` sample for sample on native shapes: measured 1.5e-9 mean abs difference here), the
same scene with Mitsuba's analytic ``sphere`` in place of the SDF sphere (``direct``,
``aov``'s depth and normals at the same seed), and the float64 sphere (the mesh's vertices).
"""

import os
import subprocess
import sys

import numpy as np
import pytest

import mitsuba as mi

import mitsdf

T = mi.ScalarTransform4f
ROOT = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))
CENTER, RADIUS = np.array([0.2, 0.0, 0.0]), 0.8
STEP = 0.02
RED = {"type": "diffuse", "reflectance": {"type": "rgb", "value": [0.7, 0.2, 0.2]}}


def scene_dict(integrator, sphere="sdf_sphere", spp=64, size=32):
    """Native shapes (a floor, an area light on a rectangle), an environment, and a sphere of
    radius 0.8 at (0.2, 0, 0): an SDF one (through to_world) or Mitsuba's analytic one."""
    if sphere == "sdf_sphere":
        ball = {"type": "sdf_sphere", "to_world": T().translate(CENTER.tolist()).scale(RADIUS)}
    else:
        ball = {"type": "sphere", "center": CENTER.tolist(), "radius": RADIUS}
    ball["bsdf"] = RED
    return {
        "type": "scene", "integrator": integrator,
        "sensor": {"type": "perspective", "fov": 35,
                   "to_world": T().look_at(origin=[0, 1, -6], target=[0, 0, 0], up=[0, 1, 0]),
                   "sampler": {"type": "independent", "sample_count": spp},
                   "film": {"type": "hdrfilm", "width": size, "height": size,
                            "rfilter": {"type": "box"}}},
        "light": {"type": "rectangle", "to_world": T().translate([0, 3, 0]).rotate([1, 0, 0], 90),
                  "emitter": {"type": "area", "radiance": {"type": "rgb", "value": 5.0}}},
        "env": {"type": "constant", "radiance": {"type": "rgb", "value": 0.2}},
        "floor": {"type": "rectangle", "bsdf": {"type": "diffuse"},
                  "to_world": T().translate([0, -1, 0]).rotate([1, 0, 0], -90).scale(6)},
        "ball": ball,
    }


def render(scene, seed, integrator=None):
    return np.array(mi.render(scene, integrator=integrator, seed=seed), dtype=np.float64)


def mad(a, b):
    return float(np.abs(a - b).mean())


def by_id(scene, name):
    return next(s for s in scene.shapes() if s.id() == name)


@pytest.fixture(scope="module")
def path_scene():
    return mi.load_dict(scene_dict({"type": "path", "max_depth": 4}))


def test01_path_on_the_bake_agrees_with_sdf_path_better_than_two_seeds(path_scene):
    """Measured at 32x32, 64 spp, step 0.02: path on the bake against sdf_path at the same
    seed 7.5e-4 (the mesh, and shading frames that differ: the floor is there at step 0.01
    too), sdf_path seed 0 against seed 1 9.0e-3; path on the unbaked scene 3.3e-2 (the sphere
    missing); a bake at step 0.4 (half the radius) 2.7e-3, which the bound of a quarter of
    the seeds' difference refuses."""
    sdf_path = mi.load_dict({"type": "sdf_path", "max_depth": 4})
    a0, a1 = render(path_scene, 0, sdf_path), render(path_scene, 1, sdf_path)
    baked = mitsdf.bake(path_scene, STEP)
    assert baked.integrator() is path_scene.integrator()
    p0 = render(baked, 0)
    seeds, bake = mad(a0, a1), mad(p0, a0)
    assert a0.mean() > 0.1                               # something is lit
    assert bake < 0.25 * seeds, (bake, seeds)
    unbaked = mad(render(path_scene, 0), a0)
    assert unbaked > seeds, (unbaked, seeds)              # what the test would see unbaked


def test02_direct_and_aov_render_the_bake_as_the_analytic_sphere():
    """Against the same scene with Mitsuba's analytic sphere, same seed (sample for sample
    but for the mesh and the shading frames). Measured at step 0.02: direct 1.1e-3 against
    seeds apart 1.8e-2 (unbaked 3.7e-2; at step 0.4 3.3e-3, over the bound of a tenth); aov
    depth mean 2.1e-5 (the chords, under step^2 / (3 R) = 1.7e-4), normals 1.0e-5 (at step
    0.1 the depth is 4.9e-3 off, over the bound; unbaked 0.64, the sphere missing)."""
    direct = {"type": "direct"}
    baked = mitsdf.bake(mi.load_dict(scene_dict(direct, spp=16)), STEP)
    native = mi.load_dict(scene_dict(direct, "sphere", spp=16))
    d, n0, n1 = render(baked, 0), render(native, 0), render(native, 1)
    assert n0.mean() > 0.05
    assert mad(d, n0) < 0.1 * mad(n0, n1), (mad(d, n0), mad(n0, n1))

    aov = {"type": "aov", "aovs": "dd.y:depth,nn:sh_normal"}
    sdf = mi.load_dict(scene_dict(aov, spp=4))
    baked = mitsdf.bake(sdf, STEP)
    native = mi.load_dict(scene_dict(aov, "sphere", spp=4))
    assert list(baked.integrator().aov_names()) == ["dd.y.T", "nn.X", "nn.Y", "nn.Z"]
    a, b = render(baked, 0), render(native, 0)
    sphere = (b[..., 0] > 0) & (np.abs(b[..., 2]) < 0.99)     # hits, not on the floor
    assert 0.1 < sphere.mean() < 0.6, sphere.mean()
    assert mad(a[..., 0], b[..., 0]) < STEP ** 2 / (2 * RADIUS), mad(a[..., 0], b[..., 0])
    assert mad(a[..., 1:4], b[..., 1:4]) < 1e-3
    unbaked = render(sdf, 0)
    assert mad(unbaked[..., 0], b[..., 0]) > 0.1           # the test can fail


def test03_the_mesh_lies_on_the_float64_sphere(path_scene):
    """Vertices within 1e-3 step of the sphere (measured 1e-4 step), in world space (its
    to_world applied), the normals outward and unit; the faces wound outward."""
    baked = by_id(mitsdf.bake(path_scene, STEP), "ball")
    params = mi.traverse(baked)
    v = np.array(params["vertex_positions"], np.float64).reshape(-1, 3)
    n = np.array(params["vertex_normals"], np.float64).reshape(-1, 3)
    f = np.array(params["faces"], np.int64).reshape(-1, 3)
    assert len(f) > 10000
    r = np.linalg.norm(v - CENTER, axis=1)
    assert np.abs(r - RADIUS).max() <= 1e-3 * STEP, np.abs(r - RADIUS).max() / STEP
    radial = (v - CENTER) / r[:, None]
    assert np.abs(np.linalg.norm(n, axis=1) - 1).max() < 1e-5
    assert (n * radial).sum(1).min() > 0.999
    tri = v[f]
    cross = np.cross(tri[:, 1] - tri[:, 0], tri[:, 2] - tri[:, 0])
    assert ((cross * (tri.mean(1) - CENTER)).sum(1) > 0).all()
    # A coarse step is no such mesh: the same check fails on the vertices' chords' midpoints.
    mid = np.linalg.norm(0.5 * (tri[:, 0] + tri[:, 1]) - CENTER, axis=1)
    assert np.abs(mid - RADIUS).max() > 1e-3 * STEP


def test04_same_bsdf_and_every_other_object_kept(path_scene):
    before = {s.id() for s in path_scene.shapes()}
    baked = mitsdf.bake(path_scene, 0.05)
    ball = by_id(path_scene, "ball")
    mesh = by_id(baked, "ball")
    assert type(mesh).__name__ == "Mesh" and mesh.bsdf() is ball.bsdf()
    for name in ("floor", "light"):
        assert by_id(baked, name) is by_id(path_scene, name)
    assert by_id(baked, "light").is_emitter()
    assert {e.id() for e in baked.emitters()} == {e.id() for e in path_scene.emitters()}
    assert len(baked.emitters()) == 2                      # the area light and the env
    assert baked.sensors()[0] is path_scene.sensors()[0]
    assert baked.sensors()[0].film() is path_scene.sensors()[0].film()
    assert {s.id() for s in path_scene.shapes()} == before   # the scene's ids unchanged
    assert not any(mitsdf.sdf_shapes(baked))


def test05_an_unbounded_shape_is_refused_by_name():
    d = scene_dict({"type": "path"}, spp=1, size=8)
    d["ground"] = {"type": "sdf_plane", "to_world": T().translate([0, -1, 0])}
    scene = mi.load_dict(d)
    with pytest.raises(ValueError, match=r"mitsdf\.bake: sdf_plane 'ground' is unbounded.*box"):
        mitsdf.bake(scene, 0.05)
    with pytest.raises(ValueError, match="step must be"):
        mitsdf.bake(scene, 0.0)
    # With a box: the slab of the plane inside it, its top at y = -1.
    baked = mitsdf.bake(scene, 0.05, box=([-2, -2, -2], [2, 0, 2]))
    v = np.array(mi.traverse(by_id(baked, "ground"))["vertex_positions"]).reshape(-1, 3)
    assert abs(v[:, 1].max() + 1.0) < 1e-3 and v[:, 1].min() > -2.01


SCENE_XML = """<scene version="3.0.0">
    <integrator type="path"><integer name="max_depth" value="3"/></integrator>
    <sensor type="perspective">
        <float name="fov" value="35"/>
        <transform name="to_world"><lookat origin="0, 1, -6" target="0, 0, 0" up="0, 1, 0"/></transform>
        <sampler type="independent"><integer name="sample_count" value="4"/></sampler>
        <film type="hdrfilm"><integer name="width" value="24"/><integer name="height" value="24"/></film>
    </sensor>
    <emitter type="constant"><rgb name="radiance" value="0.5"/></emitter>
    <shape type="rectangle">
        <transform name="to_world"><translate y="3"/></transform>
        <emitter type="area"><rgb name="radiance" value="5"/></emitter>
    </shape>
    <shape type="sdf_sphere" id="ball"><float name="radius" value="0.8"/>
        <bsdf type="diffuse"><rgb name="reflectance" value="0.7, 0.1, 0.1"/></bsdf></shape>
</scene>
"""


def test06_cli_bake_renders_under_path(tmp_path, capsys):
    """``mitsdf render --bake`` (the real entry point): the sphere is there, red in the middle
    of the picture; without --bake the scene is refused (exit 2), --bake 0 too (--bake with
    --workers: tests/test_cluster.py)."""
    scene = tmp_path / "s.xml"
    scene.write_text(SCENE_XML)
    out = tmp_path / "out.png"
    cmd = [sys.executable, "-m", "mitsdf.app.cli", "render", str(scene), "-o", str(out), "--quiet"]
    r = subprocess.run(cmd + ["--bake", "0.05"], capture_output=True, text=True, timeout=300,
                       cwd=ROOT)
    assert r.returncode == 0, r.stderr
    img = np.array(mi.Bitmap(str(out)), dtype=np.float64)
    assert img.shape == (24, 24, 3)
    centre = img[10:14, 10:14].mean((0, 1))
    assert centre[0] > 2 * centre[1], centre                  # the red sphere, not the sky
    edge = img[0, 0]
    assert abs(edge[0] - edge[1]) < 2                           # the grey sky around it

    from mitsdf.app import cli
    for extra, words in (([], "cannot see SDF shapes"), (["--bake", "0"], "--bake must be")):
        code = cli.main(cmd[3:] + extra)
        err = capsys.readouterr().err.strip().splitlines()
        assert code == 2 and len(err) == 1 and words in err[0], (extra, err)


def test07_cli_bakes_a_plane_inside_bake_box(tmp_path, capsys):
    """``--bake-box``: a scene with an sdf_plane floor under ``path`` is refused by --bake
    alone (naming the plane and --bake-box, exit 2), rendered with --bake-box (the floor's
    slab is in the picture: the bottom rows are the floor's green, not the grey sky), and
    --bake-box without --bake or with an empty box is refused."""
    floor = ('<shape type="sdf_plane" id="ground"><vector name="normal" value="0, 1, 0"/>'
             '<float name="offset" value="-0.8"/><bsdf type="diffuse"><rgb name="reflectance" '
             'value="0.1, 0.7, 0.1"/></bsdf></shape>\n</scene>')
    scene = tmp_path / "s.xml"
    scene.write_text(SCENE_XML.replace("</scene>", floor))
    out = tmp_path / "out.png"
    args = ["render", str(scene), "-o", str(out), "--quiet", "--bake", "0.1"]
    from mitsdf.app import cli
    for extra, words in (([], "ground"), ([], "--bake-box"),
                         (["--bake-box=-3,-2,-3,3,-2,3"], "x0 < x1, y0 < y1"),):
        code = cli.main(args + extra)
        err = capsys.readouterr().err.strip().splitlines()
        assert code == 2 and len(err) == 1 and words in err[0], (extra, err)
    code = cli.main(args[:5] + ["--bake-box=-3,-2,-3,3,0,3"])
    err = capsys.readouterr().err.strip().splitlines()
    assert code == 2 and "--bake-box needs --bake" in err[0], err
    assert cli.main(args + ["--bake-box=-3,-2,-3,3,0,3"]) == 0
    img = np.array(mi.Bitmap(str(out)), dtype=np.float64)
    bottom = img[-3:].mean((0, 1))
    assert bottom[1] > 2 * bottom[0], bottom                   # the green floor in front
