"""uv on SDF hits (issue 8, section 3): each primitive's parameterisation (mitsdf.shapes.parameterisations)
fills si.uv, si.dp_du and si.dp_dv. sdf_sphere and sdf_box agree with Mitsuba's ``sphere`` and
``cube``; on every primitive, dp_du and dp_dv are the derivatives of the parameterisation
(finite differences) and uv lies where documented; and a checkerboard bitmap renders on
sdf_sphere under sdf_path as on Mitsuba's sphere under path, within Monte Carlo error."""

import mitsuba as mi
import numpy as np
import pytest

import mitsdf
from mitsdf.platform import kernel_data
from mitsdf.plugins.sdf_sphere import SDFSphere
from mitsdf.trace import shape_trace
from mitsdf_studies.rays import to_mi_ray
from montecarlo import assert_equal_within_noise, compare, renders, T_MAX

T = mi.ScalarTransform4f
N_RAYS = 4096


def a(v):
    """A Dr.Jit array as numpy, lanes last -> lanes first."""
    return np.array(v, dtype=np.float64).T if np.ndim(np.array(v)) > 1 else np.array(v)


def rays_at(target, spread, rng, n=N_RAYS, dist=6.0):
    """Rays from a sphere of radius ``dist`` around ``target`` toward points within ``spread``."""
    o = rng.normal(size=(n, 3))
    o = target + dist * o / np.linalg.norm(o, axis=1, keepdims=True)
    aim = target + spread * rng.uniform(-1, 1, size=(n, 3))
    d = aim - o
    d /= np.linalg.norm(d, axis=1, keepdims=True)
    return to_mi_ray(o, d)


def fields(si):
    """The interaction's fields as numpy (read while its scene is alive: Dr.Jit is lazy)."""
    return {k: a(getattr(si, k)) for k in ("p", "n", "uv", "dp_du", "dp_dv")} | {
        "s": a(si.sh_frame.s), "valid": np.array(si.is_valid())}


def sdf_hits(shape_dict, ray):
    scene = mi.load_dict({"type": "scene", "s": shape_dict})
    return scene, fields(mitsdf.ray_intersect(scene, ray))


def native_hits(shape_dict, ray):
    scene = mi.load_dict({"type": "scene", "s": shape_dict})
    return fields(scene.ray_intersect(ray))


def wrapped(x):
    """x modulo 1, in [-0.5, 0.5)."""
    return (x + 0.5) % 1.0 - 0.5


def close(x, y, tol):
    """Vectors equal relative to their size."""
    scale = np.maximum(np.linalg.norm(y, axis=-1), 1e-6)
    return np.linalg.norm(x - y, axis=-1) <= tol * scale


# ---- (1) sdf_sphere is Mitsuba's sphere, sdf_box Mitsuba's cube -----------------------------
SPHERES = {
    "centred": dict(center=[0.3, -0.2, 0.1], radius=0.8),
    "rotated_scaled": dict(center=[0.2, 0.1, -0.3], radius=0.7,
                           to_world=T().translate([0.5, 1.0, -0.5]).rotate(
                               [0.6, 0.0, 0.8], 35).scale(1.4)),
}


@pytest.mark.parametrize("kw", SPHERES.values(), ids=SPHERES.keys())
def test01_sdf_sphere_uv_is_mitsubas(kw, rng):
    world_c = np.array((kw.get("to_world", T()) @ mi.ScalarPoint3f(kw["center"])))
    ray = rays_at(world_c, 1.5 * kw["radius"], rng)
    _, ours = sdf_hits({"type": "sdf_sphere", **kw}, ray)
    theirs = native_hits({"type": "sphere", **kw}, ray)
    # Clear crossings only: the hit points themselves are tests/test_sphere_vs_analytic.py's
    # business; at a graze the two points, and so their uv, may differ.
    d = a(ray.d)
    hit = ours["valid"] & theirs["valid"] & (np.abs(np.sum(theirs["n"] * d, 1)) > 0.2)
    assert hit.sum() > N_RAYS // 4
    assert np.allclose(ours["p"][hit], theirs["p"][hit], atol=1e-4)
    # Away from the poles (where u is undefined), u agrees modulo 1 (the seam) and v exactly.
    away = hit & (np.sin(np.pi * theirs["uv"][:, 1]) > 0.05)
    assert np.all(np.abs(wrapped(ours["uv"][away, 0] - theirs["uv"][away, 0])) < 1e-4)
    assert np.allclose(ours["uv"][hit, 1], theirs["uv"][hit, 1], atol=1e-4)
    for k in ("dp_du", "dp_dv", "s"):
        assert np.all(close(ours[k][away], theirs[k][away], 1e-3)), k
    assert np.all((ours["uv"][hit] >= 0) & (ours["uv"][hit] <= 1)) and np.all(
        ours["uv"][hit, 0] < 1)


def test02_sdf_box_uv_is_mitsubas_cube(rng):
    b = [0.9, 0.5, 0.3]
    m = T().translate([0.2, -0.3, 0.4]).rotate([0.0, 0.6, 0.8], 25)
    ray = rays_at(np.array(m @ mi.ScalarPoint3f(0, 0, 0)), 1.2, rng)
    _, ours = sdf_hits({"type": "sdf_box", "half_extents": b, "to_world": m}, ray)
    theirs = native_hits({"type": "cube", "to_world": m @ T().scale(b)}, ray)
    hit = ours["valid"] & theirs["valid"]
    assert hit.sum() > N_RAYS // 4
    # Away from the edges, where the two may pick different faces.
    inv = np.array(m.inverse().matrix, dtype=np.float64)
    q = (ours["p"] @ inv[:3, :3].T + inv[:3, 3]) / b
    second = np.sort(np.abs(q), axis=1)[:, 1]
    inner = hit & (second < 0.995)
    assert inner.sum() > N_RAYS // 5
    assert np.allclose(ours["uv"][inner], theirs["uv"][inner], atol=1e-4)
    for k in ("dp_du", "dp_dv", "s"):
        assert np.all(close(ours[k][inner], theirs[k][inner], 1e-3)), k


# ---- (2) dp_du, dp_dv are the derivatives of uv; uv's range ---------------------------------
ROT = T().translate([0.3, 0.2, -0.1]).rotate([0.48, 0.6, 0.64], 40)
SQUASH = ROT @ T().scale([1.3, 0.8, 1.1])          # non-uniform: dp_du maps by to_world
DISTORT = {"distort_alpha": 3.0, "distort_beta": 0.04}
SHAPES = {
    "sphere": ({"type": "sdf_sphere", "radius": 0.8, "center": [0.1, 0, 0], "to_world": ROT},
               "angles"),
    "sphere_distorted": ({"type": "sdf_sphere", "radius": 0.8, **DISTORT}, "angles"),
    "ellipsoid": ({"type": "sdf_ellipsoid", "radii": [1.0, 0.5, 0.7], "to_world": SQUASH},
                  "angles"),
    "torus": ({"type": "sdf_torus", "major_radius": 0.8, "minor_radius": 0.3,
               "to_world": SQUASH}, "turns"),
    "torus_distorted": ({"type": "sdf_torus", "major_radius": 0.8, "minor_radius": 0.3,
                         **DISTORT}, "turns"),
    "box": ({"type": "sdf_box", "half_extents": [0.9, 0.5, 0.3], "to_world": SQUASH}, "face"),
    "box_distorted": ({"type": "sdf_box", "half_extents": [0.9, 0.5, 0.3], **DISTORT}, "face"),
    "plane": ({"type": "sdf_plane", "normal": [0.2, 1.0, -0.3], "offset": 0.2,
               "uv_scale": 0.7, "to_world": ROT}, "plane"),
}


def uv_at(record, p):
    uv, _, _ = shape_trace.surface_uv(record, kernel_data.from_numpy(mi.Point3f, *np.asarray(p).T))
    return a(uv)


@pytest.mark.parametrize("name", SHAPES.keys())
def test03_derivatives_match_finite_differences(name, rng):
    shape, kind = SHAPES[name]
    scene, f = sdf_hits(shape, rays_at(np.zeros(3), 1.0, rng))
    hit = f["valid"]
    assert hit.sum() > N_RAYS // 5
    record = mitsdf.sdf_shapes(scene)[0].record
    p, uv = f["p"][hit], f["uv"][hit]
    assert np.allclose(uv_at(record, p), uv, atol=1e-6)   # the query fills what surface_uv gives
    h = 1e-3
    keep = np.ones(len(p), bool)
    if kind == "angles":            # u is undefined at the poles
        keep &= np.sin(np.pi * uv[:, 1]) > 0.05
    if kind == "plane":             # grazing hits far out, where float uv has few digits
        keep &= np.abs(uv).max(axis=1) < 20
    if kind == "face":              # a step across an edge changes face
        keep &= (np.minimum(uv, 1 - uv) > 2 * h).all(axis=1)
    assert keep.sum() > len(keep) // 2
    for k, e in (("dp_du", [1, 0]), ("dp_dv", [0, 1])):
        step = h * f[k][hit]
        duv = (uv_at(record, p + step) - uv_at(record, p - step)) / (2 * h)
        if kind in ("angles", "turns"):
            duv[:, 0] = wrapped(duv[:, 0] * 2 * h) / (2 * h)
        if kind == "turns":
            duv[:, 1] = wrapped(duv[:, 1] * 2 * h) / (2 * h)
        err = np.abs(duv[keep] - e).max()
        assert err < 2e-3, (k, err)
    if "distort" not in name:       # tangent to the surface
        for k in ("dp_du", "dp_dv"):
            dot = np.abs(np.sum(f["n"][hit] * f[k][hit], axis=1))
            assert np.all(dot[keep] <= 1e-3 * np.linalg.norm(f[k][hit][keep], axis=1)), k
    # The shading frame: s along dp_du, orthogonal to n.
    s = f["s"][hit][keep]
    assert np.allclose(np.linalg.norm(s, axis=1), 1, atol=1e-4)
    assert np.all(np.abs(np.sum(s * f["n"][hit][keep], axis=1)) < 1e-4)
    assert np.all(np.sum(s * f["dp_du"][hit][keep], axis=1) > 0)
    # The documented ranges.
    if kind == "angles":
        assert np.all((uv >= 0) & (uv <= 1)) and np.all(uv[:, 0] < 1)
    elif kind == "turns":
        assert np.all((uv >= 0) & (uv < 1))
    elif kind == "face":
        assert np.all((uv >= 0) & (uv <= 1))
        assert uv.std(axis=0).min() > 0.15           # spread over the square, not a corner


def test04_documented_values():
    """Known points of the torus, the box and the plane (object frame = world here)."""
    def rec(d):
        return mitsdf.sdf_shapes(mi.load_dict({"type": "scene", "s": d}))[0].record
    R, r = 1.0, 0.25
    torus = rec({"type": "sdf_torus", "major_radius": R, "minor_radius": r})
    pts = [[R + r, 0, 0], [0, r, R], [-(R - r), 0, 0], [0, -r, -R]]
    assert np.allclose(uv_at(torus, pts), [[0, 0], [0.25, 0.25], [0.5, 0.5], [0.75, 0.75]],
                       atol=1e-6)
    box = rec({"type": "sdf_box", "half_extents": [1.0, 2.0, 4.0]})
    pts = [[1, 1, -2], [-1, 1, -2], [0.5, 2, -2], [0.5, -2, -2], [-0.5, 1, 4], [-0.5, 1, -4]]
    expect = [[0.75, 0.75], [0.75, 0.25], [0.25, 0.75], [0.25, 0.75], [0.75, 0.25],
              [0.25, 0.25]]
    assert np.allclose(uv_at(box, pts), expect, atol=1e-6)
    plane = rec({"type": "sdf_plane", "offset": -1.0, "uv_scale": 0.5,
                 "center": [0.0, 0.0, 0.0]})
    assert np.allclose(uv_at(plane, [[1.0, -1.0, 2.0], [-3.0, -1.0, -0.25]]),
                       [[2.0, -4.0], [-6.0, 0.5]], atol=1e-6)     # (x, -z) / 0.5, unwrapped


def test05_uv_scale_is_a_checked_parameter():
    scene = mi.load_dict({"type": "scene", "s": {"type": "sdf_plane", "uv_scale": 2.0}})
    params = mi.traverse(scene)
    key = [k for k in params.keys() if k.endswith("uv_scale")][0]
    params[key] = 4.0
    params.update()
    assert np.allclose(uv_at(mitsdf.sdf_shapes(scene)[0].record, [[2.0, 0.0, 1.0]]),
                       [[0.5, -0.25]], atol=1e-6)
    with pytest.raises(Exception, match="uv_scale"):
        mi.load_dict({"type": "sdf_plane", "uv_scale": 0.0})


# ---- (3) a checkerboard on sdf_sphere renders as on Mitsuba's sphere ------------------------
class NoUVSphere(SDFSphere):
    """sdf_sphere as it was before uv: every hit at uv = 0."""
    UV = None


mi.register_shape("test_sdf_sphere_no_uv", NoUVSphere)
RUNS = 8
BALL = dict(center=[0.1, 0.0, 0.0], radius=1.0,
            to_world=T().rotate([1.0, 0.0, 0.0], 60).rotate([0.0, 0.0, 1.0], 20))


def checker(tmp_path, nu=8, nv=4):
    i, j = np.meshgrid(np.arange(nv), np.arange(nu), indexing="ij")
    c = np.where((i + j) % 2 == 0, 0.85, 0.15).astype(np.float32)
    path = str(tmp_path / "checker.png")
    mi.Bitmap(np.stack([c, c, c], -1)).convert(
        mi.Bitmap.PixelFormat.RGB, mi.Struct.Type.UInt8, srgb_gamma=False).write(path)
    return {"type": "bitmap", "filename": path, "filter_type": "nearest", "raw": True}


def ball_scene(kind, integrator, texture):
    return mi.load_dict({
        "type": "scene", "integrator": {"type": integrator},
        "sensor": {"type": "perspective", "fov": 30,
                   "to_world": T().look_at([0, 0, 5], [0.1, 0, 0], [0, 1, 0]),
                   "film": {"type": "hdrfilm", "width": 48, "height": 48,
                            "rfilter": {"type": "box"}}},
        "sky": {"type": "constant", "radiance": {"type": "rgb", "value": [1.0, 1.0, 1.0]}},
        "ball": {"type": kind, **BALL,
                 "bsdf": {"type": "diffuse", "reflectance": texture}}})


def test06_checkerboard_on_sdf_sphere_matches_native_sphere(tmp_path):
    tex = checker(tmp_path)
    ours = renders(ball_scene("sdf_sphere", "sdf_path", tex), 16, RUNS)
    theirs = renders(ball_scene("sphere", "path", tex), 16, RUNS, seed0=7)
    assert_equal_within_noise(ours, theirs)
    # The checker shows: lit only by a white sky, the ball's pixels are its texels.
    img = ours.mean(axis=0)[..., 0]
    ball = img < 0.95
    assert ball.sum() > 300
    assert (img[ball] < 0.3).mean() > 0.25 and (img[ball] > 0.7).mean() > 0.25
    # And the comparison would catch uv = 0 (one texel over the whole ball).
    flat = renders(ball_scene("test_sdf_sphere_no_uv", "sdf_path", tex), 16, RUNS)
    assert compare(flat, theirs)[1] > T_MAX
    img = flat.mean(axis=0)[..., 0]
    assert min((img[ball] < 0.3).mean(), (img[ball] > 0.7).mean()) < 0.05
