"""mitsdf.register_sdf: a user's distance function as a shape (hits against a float64
reference of the same function, alone and under to_world; interior derivatives of its
parameters; XML, traversal, broad phase, variants), each guard, and the shapes shipped on it
(mitsdf.shapes.fractals: the Menger sponge against a float64 union of its cubes, the Mandelbulb
rendered). A composite (issue 13) does not exist yet: not tested here."""

import json
import os
import subprocess
import sys

import drjit as dr
import mitsuba as mi
import numpy as np
import pytest

import mitsdf
from hit_derivatives import dt_ad_and_fd
from mitsdf.platform import kernel_data
from mitsdf.shapes.shape_table import ShapeTable
from mitsdf.trace import query
from mitsdf_studies import reference as ref
from mitsdf_studies.rays import mitsdf_hits

ROOT = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))
T = mi.ScalarTransform4f


# ---- a user's function: two balls in a smooth union (not a built-in primitive) ---------------

def blob(q, offset, radius, blend):
    """Two balls at +-offset, joined by the quadratic smooth minimum (1-Lipschitz)."""
    a = dr.norm(q - offset) - radius
    b = dr.norm(q + offset) - radius
    h = dr.maximum(blend - dr.abs(a - b), 0.0) / blend
    return dr.minimum(a, b) - h * h * blend * 0.25


def blob64(q, offset, radius, blend):
    a = np.linalg.norm(q - offset, axis=1) - radius
    b = np.linalg.norm(q + offset, axis=1) - radius
    h = np.maximum(blend - np.abs(a - b), 0.0) / blend
    return np.minimum(a, b) - h * h * blend * 0.25


def blob_bounds(v):
    # The smooth union lies within blend / 4 outside the two balls.
    ext = [abs(o) + v["radius"] + v["blend"] / 4 for o in v["offset"]]
    return [-e for e in ext], ext


BLOB = dict(offset=[0.5, 0.15, 0.0], radius=0.6, blend=0.3)
mitsdf.register_sdf("test_user_blob", blob, params=BLOB, bounds=blob_bounds, lipschitz=1.0)


def blob_scene(**extra):
    return mi.load_dict({"type": "scene", "s": {"type": "test_user_blob", **extra}})


def compare(t, t_ref, robust):
    """(p99 |dt| / t on rays both hit, hit/miss disagreement rate) over the robust rays."""
    both = robust & np.isfinite(t) & np.isfinite(t_ref)
    disagree = robust & (np.isfinite(t) != np.isfinite(t_ref))
    rel = np.abs(t[both] - t_ref[both]) / t_ref[both]
    return np.percentile(rel, 99), disagree.sum() / robust.sum(), both.sum()


@pytest.mark.parametrize("transformed", [False, True], ids=["alone", "to_world"])
def test01_hits_where_a_float64_reference_of_the_function_crosses(transformed):
    rng = np.random.default_rng(1)
    v64 = {k: np.array(x, np.float64) for k, x in BLOB.items()}
    scale = 1.3
    m = np.array(T().translate([0.3, -0.2, 0.1]).rotate([1, 1, 0], 35).scale(scale).matrix,
                 np.float64) if transformed else np.eye(4)
    inv = np.linalg.inv(m)
    center = np.array([0.05, -0.1, 0.2])

    def F(p):  # the world distance: exact under a uniform scale
        q = p @ inv[:3, :3].T + inv[:3, 3] - center
        return (scale if transformed else 1.0) * blob64(q, **v64)

    scene = blob_scene(center=center.tolist(), **({"to_world": T(m.tolist())} if transformed
                                                    else {}))
    target = m[:3, :3] @ center + m[:3, 3]
    o, d = ref.rays_at(rng, 3000, target, 1.6, 4.0)
    t_ref, _ = ref.march_first_root(F, o, d, 1.5, 6.5, 2e-3)
    robust = ref.clear_rays(F, o, d, t_ref, 6.5, 2e-3, t_start=1.5)
    t, _ = mitsdf_hits(scene, o, d)
    p99, disagree, n = compare(t, t_ref, robust)
    assert n > 800 and robust.sum() > 2500
    assert p99 <= 1e-4, p99
    assert disagree <= 1e-3, disagree


@pytest.mark.parametrize("key", ["radius", "blend", "offset.x"])
def test02_interior_derivatives_of_its_parameters_match_finite_differences(key):
    scene = blob_scene()
    params = mi.traverse(scene)
    name, _, part = key.partition(".")
    name = "s." + name
    assert params.flags(name) & mi.ParamFlags.NonDifferentiable.value == 0
    u, v = np.meshgrid(np.linspace(-0.9, 0.9, 24), np.linspace(-0.6, 0.6, 16))
    ray = mi.Ray3f(kernel_data.from_numpy(mi.Point3f, u.ravel(), v.ravel(), np.full(u.size, -4.0)),
                   dr.normalize(mi.Vector3f(0.1, -0.05, 1.0)))
    ad, fd, ok = dt_ad_and_fd(scene, name, ray, vector_axis=0 if part else None)
    assert ok.sum() > 100
    assert np.abs(fd[ok]).max() > 1e-2
    assert np.allclose(ad[ok], fd[ok], rtol=1e-2, atol=2e-3)


def test03_xml_common_parameters_and_traversal():
    scene = mi.load_string("""<scene version="3.0.0">
        <shape type="test_user_blob" id="s">
            <float name="radius" value="0.5"/>
            <vector name="offset" value="0.4, 0, 0"/>
            <float name="distort_alpha" value="3"/>
            <float name="distort_beta" value="0.05"/>
            <transform name="to_world"><rotate y="1" angle="30"/></transform>
            <bsdf type="conductor"/>
        </shape></scene>""")
    s = mitsdf.sdf_shapes(scene)[0]
    assert "radius=0.5" in str(s) and "Conductor" in str(s.bsdf())
    assert s.record.distortion.distorted
    params = mi.traverse(scene)
    for key in ("s.offset", "s.radius", "s.blend", "s.center", "s.to_world", "s.distort_beta"):
        assert key in params
    ray = mi.Ray3f(mi.Point3f(0, 0, -5), mi.Vector3f(0, 0, 1))
    t0 = float(mitsdf.ray_intersect(scene, ray).t[0])
    params["s.radius"] = 0.6
    params.update()
    assert float(mitsdf.ray_intersect(scene, ray).t[0]) < t0 - 0.05
    with pytest.raises(Exception, match="unknown parameter"):
        blob_scene(radiu=1.0)


def test04_broad_phase_one_family_per_function(monkeypatch):
    shapes = {f"b{i}": {"type": "test_user_blob", "center": [3.0 * i - 6, 0, 0]}
              for i in range(4)}
    for i in range(5):
        shapes[f"m{i}"] = {"type": "sdf_menger", "iterations": 2 + i % 2,
                           "center": [3.0 * i - 6, 3.0, 0]}
    scene = mi.load_dict({"type": "scene", **shapes})
    table = ShapeTable(mitsdf.sdf_shapes(scene))
    # blob; Menger at 2 and at 3 iterations (two functions of one plugin)
    assert len(table.families) == 3
    rng = np.random.default_rng(3)
    o, d = ref.rays_at(rng, 4000, np.array([0.0, 1.5, 0.0]), 6.0, 12.0)
    t_broad, _ = mitsdf_hits(scene, o, d)
    monkeypatch.setattr(query, "BROAD_PHASE_MIN", 10 ** 9)
    t_each, _ = mitsdf_hits(scene, o, d)
    hit = np.isfinite(t_each)
    assert hit.sum() > 300
    assert np.array_equal(hit, np.isfinite(t_broad))
    assert np.allclose(t_broad[hit], t_each[hit], rtol=1e-5)


# ---- the guards ------------------------------------------------------------------------------

def raises_inside(q, r):
    raise ZeroDivisionError("no")


def returns_vector(q, r):
    return q


def returns_number(q, r):
    return 0.5


def nan_inside(q, r):
    return dr.sqrt(q.x) - r      # NaN where x < 0


def steep(q, r):
    return 2.0 * dr.norm(q) - r  # 2-Lipschitz


def fine(q, r):
    return dr.norm(q) - r


BOX = ([-1.0] * 3, [1.0] * 3)
GUARDS = [
    ("raises", raises_inside, {}, "raised ZeroDivisionError"),
    ("vector", returns_vector, {}, "one mi.Float per lane"),
    ("number", returns_number, {}, "one mi.Float per lane"),
    ("nan", nan_inside, {}, "not finite"),
    ("lipschitz", steep, {}, "declared lipschitz 1 is too small: |grad f| reaches 2"),
    ("bounds_inf", fine, {"bounds": ([-1.0] * 3, [1.0, 1.0, float("inf")])}, "finite"),
    ("bounds_order", fine, {"bounds": ([-1.0] * 3, [1.0, -2.0, 1.0])}, "lo <= hi"),
    ("reserved", fine, {"params": {"r": 0.5, "center": 1.0}}, "common SDF parameter"),
    ("bad_default", fine, {"params": {"r": "big"}}, "default must be"),
]


@pytest.mark.parametrize("case, fn, kw, message", GUARDS, ids=[g[0] for g in GUARDS])
def test05_each_guard_refuses_naming_the_function(case, fn, kw, message):
    name = f"test_user_bad_{case}"
    args = dict(params={"r": 0.5}, bounds=BOX, lipschitz=1.0)
    args.update(kw)
    with pytest.raises(mitsdf.SDFDefinitionError) as e:
        mitsdf.register_sdf(name, fn, **args)
    text = str(e.value)
    assert fn.__name__ in text and name in text and message in text, text
    assert name not in mitsdf.shapes.user_sdf.registered()
    with pytest.raises(Exception):      # nothing registered
        mi.load_dict({"type": name})


@pytest.mark.parametrize("name, taken", [("sdf_box", "a mitsdf plugin"),
                                         ("sphere", "a Mitsuba plugin"),
                                         ("test_user_blob", "register_sdf")])
def test06_a_taken_name_is_refused(name, taken):
    with pytest.raises(mitsdf.SDFDefinitionError, match=f"fine.*already taken by {taken}"):
        mitsdf.register_sdf(name, fine, params={"r": 0.5}, bounds=BOX)
    # the built-in box is still the built-in one
    assert type(mitsdf.sdf_shapes(mi.load_dict(
        {"type": "scene", "s": {"type": "sdf_box"}}))[0]).__name__ == "SDFBox"


def test07_estimate_lipschitz():
    assert mitsdf.estimate_lipschitz(steep, {"r": 0.5}, BOX) == pytest.approx(2.0, rel=1e-3)
    assert mitsdf.estimate_lipschitz(blob, BLOB, blob_bounds) <= 1.0 + 1e-3


# ---- variants --------------------------------------------------------------------------------

VARIANTS = r'''
import json, sys
import numpy as np
import drjit as dr
import mitsuba as mi
first, then = sys.argv[1:]
mi.set_variant(first)
mi.set_log_level(mi.LogLevel.Error)
import mitsdf
sys.path.insert(0, "tests")
from test_user_sdf import blob, blob_bounds, BLOB   # registers test_user_blob on `first`

SHAPES = {"a": {"type": "test_user_blob", "center": [-0.6, 0, 0], "radius": 0.4},
          "b": {"type": "sdf_menger", "center": [0.8, 0, 0], "size": 0.5}}
scene = mi.load_dict({
    "type": "scene", "integrator": {"type": "sdf_path", "max_depth": 3},
    "sensor": {"type": "perspective", "fov": 40,
               "to_world": mi.ScalarTransform4f().look_at(origin=[0, 0, -4], target=[0, 0, 0],
                                                          up=[0, 1, 0]),
               "film": {"type": "hdrfilm", "width": 16, "height": 16}},
    "sky": {"type": "constant"}, **SHAPES})
img = np.array(mi.render(scene, spp=4, seed=0))
out = {"render": [float(np.isfinite(img).all()), float(img.mean()), float(img.min())]}
# Switched in-process, the registration holds: the same shapes load and are hit.
mi.set_variant(then)
mitsdf.register()
scene = mi.load_dict({"type": "scene", **SHAPES})
ray = mi.Ray3f(mi.Point3f([-0.1, 0.95], [0.15, 0.3], [-4, -4]), mi.Vector3f(0, 0, 1))
out["switched"] = np.array(mitsdf.ray_intersect(scene, ray).t).tolist()
print(json.dumps(out))
'''


@pytest.mark.parametrize("first, then", [("llvm_ad_mono", "llvm_ad_spectral"),
                                         ("llvm_ad_spectral", "llvm_ad_rgb")])
def test08_renders_on_mono_and_spectral_and_survives_a_switch_of_variant(first, then):
    # (sdf_path itself does not survive an in-process switch of variant, with or without user
    # shapes: the switched variant's scene gets no integrator. The render is therefore made on
    # the first variant, the switch checked with the query.)
    res = subprocess.run([sys.executable, "-c", VARIANTS, first, then],
                         cwd=ROOT, capture_output=True, text=True, timeout=300)
    assert res.returncode == 0, res.stderr[-3000:]
    out = json.loads(res.stdout.strip().splitlines()[-1])
    finite, mean, low = out["render"]
    assert finite == 1.0
    assert 0.2 < mean < 1.0 and low < 0.9 * mean, (mean, low)   # shapes in front of the sky
    # blob: a ball of radius 0.4 about (-0.1, 0.15, 0) (centre -0.6 + offset 0.5, 0.15, 0),
    # entered at z = -0.4 (the smooth union adds nothing that far from the other ball);
    # Menger: size 0.5 at (0.8, 0, 0), its face z = -0.5 solid at (0.95, 0.3)
    t_blob, t_menger = out["switched"]
    assert t_blob == pytest.approx(3.6, abs=1e-4) and t_menger == pytest.approx(3.5, abs=1e-4)


# ---- the shipped shapes ---------------------------------------------------------------------

def menger_cubes(size, iterations):
    """Centres and half-size of the cubes whose union is the sponge."""
    centres, half = np.zeros((1, 3)), size
    for _ in range(iterations):
        half /= 3.0
        k = np.array([(i, j, l) for i in (-1, 0, 1) for j in (-1, 0, 1) for l in (-1, 0, 1)
                      if abs(i) + abs(j) + abs(l) >= 2], np.float64)
        centres = (centres[:, None, :] + 2.0 * half * k[None]).reshape(-1, 3)
    return centres, half


def cubes_t(o, d, centres, half, chunk=64):
    """Nearest entry of each ray into the union of the cubes (float64; inf: miss)."""
    t = np.full(len(o), np.inf)
    with np.errstate(divide="ignore", invalid="ignore"):
        for s in range(0, len(o), chunk):
            oo, inv = o[s:s + chunk, None, :], 1.0 / d[s:s + chunk, None, :]
            ta, tb = (centres - half - oo) * inv, (centres + half - oo) * inv
            t0 = np.nanmax(np.minimum(ta, tb), axis=2)
            t1 = np.nanmin(np.maximum(ta, tb), axis=2)
            t0 = np.where((t0 <= t1) & (t0 > 0), t0, np.inf)
            t[s:s + chunk] = t0.min(axis=1)
    return t


def test09_menger_matches_a_float64_union_of_its_cubes():
    rng = np.random.default_rng(5)
    centres, half = menger_cubes(1.0, 3)
    assert len(centres) == 8000
    o, d = ref.rays_at(rng, 1000, np.zeros(3), 1.3, 4.0)
    # A ray is robust where it and four parallel rays 1e-3 beside it all miss, or all enter
    # through one plane (t of opposite neighbours symmetric about t): no edge near its hit.
    u, v = ref.perpendiculars(d)
    ts = [cubes_t(o + s * e * 1e-3, d, centres, half)
          for e, s in ((u, 0), (u, 1), (u, -1), (v, 1), (v, -1))]
    t_ref = ts[0]
    miss = np.all([~np.isfinite(x) for x in ts], axis=0)
    with np.errstate(invalid="ignore"):
        planar = np.all(np.isfinite(ts), axis=0) & (np.abs(ts[1] + ts[2] - 2 * t_ref) < 1e-9) \
            & (np.abs(ts[3] + ts[4] - 2 * t_ref) < 1e-9)
    robust = miss | planar
    scene = mi.load_dict({"type": "scene", "s": {"type": "sdf_menger"}})
    t, _ = mitsdf_hits(scene, o, d)
    p99, disagree, n = compare(t, t_ref, robust)
    assert n > 400 and robust.sum() > 900
    assert p99 <= 1e-4, p99
    assert disagree <= 1e-3, disagree


def test10_mandelbulb_renders_without_nan():
    scene = mi.load_dict({
        "type": "scene", "integrator": {"type": "sdf_path", "max_depth": 3},
        "sensor": {"type": "perspective", "fov": 35,
                   "to_world": T().look_at(origin=[0, 1.2, -4.5], target=[0, 0, 0], up=[0, 1, 0]),
                   "film": {"type": "hdrfilm", "width": 24, "height": 24}},
        "sky": {"type": "constant"},
        "bulb": {"type": "sdf_mandelbulb",
                 "bsdf": {"type": "roughconductor", "alpha": 0.2}}})
    img = np.array(mi.render(scene, spp=2, seed=0))
    assert np.isfinite(img).all()
    covered = (np.abs(img - 1.0) > 1e-3).any(axis=2).mean()
    assert 0.2 < covered < 0.9, covered


@pytest.mark.parametrize("name", ["sdf_menger", "sdf_mandelbulb", "sdf_gyroid"])
def test11_shipped_shapes_docstrings_are_their_reference(name):
    import docutils.core
    import io
    from mitsdf.shapes import fractals
    doc = {"sdf_menger": fractals.MENGER_DOC, "sdf_mandelbulb": fractals.MANDELBULB_DOC,
           "sdf_gyroid": fractals.GYROID_DOC}[name]
    warnings = io.StringIO()
    docutils.core.publish_doctree(doc, settings_overrides={
        "report_level": 2, "halt_level": 5, "warning_stream": warnings})
    assert warnings.getvalue() == "", warnings.getvalue()
    assert ".. code-block:: xml" in doc and f'type="{name}"' in doc
    shape = mitsdf.sdf_shapes(mi.load_dict({"type": "scene", "s": {"type": name}}))[0]
    assert type(shape).__doc__ == doc


# ---- NaN gradients (issue 26) --------------------------------------------------------------

def norm_rounded_box(q, half_extents, rounding):
    """The README's rounded box with dr.norm for safe_norm: NaN gradient in the inner box."""
    d = dr.abs(q) - half_extents + rounding
    return dr.norm(dr.maximum(d, 0.0)) + dr.minimum(dr.max(d), 0.0) - rounding


def norm_box(q, half_extents):
    """A box with dr.norm: NaN gradient in the whole solid, up to its surface."""
    d = dr.abs(q) - half_extents
    return dr.norm(dr.maximum(d, 0.0)) + dr.minimum(dr.max(d), 0.0)


def norm_sphere(q, r):
    return dr.norm(q) - r      # NaN gradient at q = 0 only


ROUNDED = dict(params={"half_extents": [0.5, 0.4, 0.3], "rounding": 0.1},
               bounds=lambda v: ([-x for x in v["half_extents"]], v["half_extents"]))


def test12_a_nan_gradient_inside_the_solid_is_refused_saying_where_and_why():
    """Strictly inside (distance <= -rounding): refused all the same, since warp's quadrature
    points take gradients there (measured: a NaN warp derivative; see _nan_gradients)."""
    with pytest.raises(mitsdf.SDFDefinitionError) as e:
        mitsdf.register_sdf("test_user_nan_rounded", norm_rounded_box, **ROUNDED)
    text = str(e.value)
    assert "at 1686 of 4096 points" in text, text
    assert "distance is from -0.299 to -0.1 " in text, text
    assert "strictly inside the solid" in text and "warp" in text, text
    assert "dr.norm" in text and "divides by 0" in text and "safe_norm" in text, text
    assert "test_user_nan_rounded" not in mitsdf.shapes.user_sdf.registered()


def test13_a_nan_gradient_at_the_surface_is_refused_as_such():
    with pytest.raises(mitsdf.SDFDefinitionError) as e:
        mitsdf.register_sdf("test_user_nan_box", norm_box, params={"half_extents": [0.5] * 3},
                            bounds=BOX)
    text = str(e.value)
    assert "on or near the surface" in text and "safe_norm" in text, text
    # The shallowest point found with a NaN gradient is at the surface (to 1e-3 of 0.5).
    shallowest = float(text.split("e.g. ")[1].split(" at q")[0])
    assert -1e-3 < shallowest <= 0.0, text


def test14_a_norm_sphere_is_accepted_its_centre_met_by_no_ray():
    """dr.norm(q) - r: NaN gradient at the centre only, a point no sample or ray meets. Its
    warp derivative is finite and that of sdf_sphere (safe_norm, a closed-form hit and a uv
    frame) in expectation: at 16^2, 64 spp, seeds 0-2, 0.13%, 0.28% and 0.13% apart. Not at
    2 spp: there the same random numbers give the two shapes different bounce directions
    (the BSDF samples in the shading frame, which follows sdf_sphere's uv and not the user
    sphere's), and the estimates differ by sample noise, up to 1.1% over seeds 0-5 before
    0119e01 and up to 2.1% after."""
    mitsdf.register_sdf("test_user_norm_sphere", norm_sphere, params={"r": 0.5}, bounds=BOX,
                        replace=True)
    grads = []
    for kind in ("test_user_norm_sphere", "sdf_sphere"):
        shape = {"type": kind, ("r" if kind != "sdf_sphere" else "radius"): 0.5}
        scene = mi.load_dict({
            "type": "scene", "integrator": {"type": "sdf_path", "max_depth": 2, "warp": True},
            "sensor": {"type": "perspective", "fov": 35,
                       "to_world": T().look_at(origin=[0, 0, -3], target=[0, 0, 0], up=[0, 1, 0]),
                       "film": {"type": "hdrfilm", "width": 16, "height": 16,
                                "rfilter": {"type": "gaussian"}}},
            "sky": {"type": "constant"}, "s": shape})
        params = mi.traverse(scene)
        key = "s.r" if kind != "sdf_sphere" else "s.radius"
        dr.enable_grad(params[key])
        params.update()
        dr.backward(dr.mean(mi.render(scene, params, spp=64, seed=0), axis=None))
        grads.append(float(dr.grad(params[key])[0]))
    assert np.isfinite(grads).all() and grads[0] == pytest.approx(grads[1], rel=1e-2), grads
