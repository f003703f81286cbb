"""Gradients where features meet (issue 26), as a property: random scenes of 2 to 4 SDF shapes
(spheres, rounded boxes, tori, a smooth union, a ``register_sdf`` shape under a modifier),
placed in a small region so that their boxes overlap and often their solids too, one
parameter of one shape, ``sdf_path`` or ``sdf_phong`` with ``warp``, forward or reverse mode.
The derivative of sum(image * W) (W a fixed smooth weight) against central differences of
the same loss (``tests/image_derivatives.py``).

The rule (``agrees``): AD over three seeds, finite differences over two at higher spp;
|mean AD - mean FD| <= rel |FD| + 3 s + floor, s the standard error of that difference from
the seeds' spread (at least ``NOISE_MIN`` of the largest of the two: two seeds can agree by
chance), floor ``FLOOR`` of the image derivative's scale (a parameter of a hidden shape has
a derivative of 0). rel is what the warp's documented biases allow in these scenes: a crease
where two solids meet is not differentiated (all shapes share one BSDF, so a crease is no edge
of colour; under ``sdf_path``'s one bounce it is an edge of shading: measured +9% on the
sphere sunk into a box of ``mitsdf_studies.overlap_derivatives``). Boxes are rounded: a
sharp edge is the warp's other documented bias (-15%).

Hypothesis is derandomized (the examples follow from this file), so the test is as
repeatable as the renders; ``test02`` shows that the rule fails on wrong gradients (the
plain derivative without the warp, and the warp's scaled by 1.3) for the fixed scenes.
"""

import statistics

import drjit as dr
import mitsuba as mi
import numpy as np
import pytest
from hypothesis import given, settings, strategies as st

from mitsdf_studies import image_derivatives
import mitsdf
import mitsdf.shapes.primitives

RES = 32
SPP = {"sdf_phong": 32, "sdf_path": 96}   # sdf_path's first bounce is noisier
FD_SPP = 256
AD_SEEDS = (11, 12, 13)
FD_SEEDS = (21, 22)
FD_H = 2e-2
REL = {"sdf_phong": 0.06, "sdf_path": 0.15}
NOISE_MIN = 0.01
FLOOR = 0.002
T = mi.ScalarTransform4f
GREY = {"type": "diffuse", "reflectance": {"type": "rgb", "value": 0.5}}


def _user_box(q, half, rounding):
    """A user's distance: a box's exact distance less a rounding radius."""
    return mitsdf.shapes.primitives.box(q, half) - rounding


mitsdf.register_sdf("test_combined_user_box", _user_box,
                    params={"half": [0.2, 0.15, 0.15], "rounding": 0.06},
                    bounds=lambda v: ([-(h + v["rounding"]) for h in v["half"]],
                                      [h + v["rounding"] for h in v["half"]]))


def _shape(kind, c, size, angle):
    """(shape dict, its differentiable keys) of one kind, centred at c."""
    c = [float(x) for x in c]
    rot = T().rotate([0.3, 1.0, 0.2], angle)
    if kind == "sphere":
        return {"type": "sdf_sphere", "radius": size, "center": c}, ["radius", "center"]
    if kind == "box":      # a rounded box: the modifier ``round``
        return ({"type": "sdf_box", "half_extents": [0.7 * size] * 3, "round": 0.3 * size,
                 "center": c, "to_world": rot}, ["round", "center"])
    if kind == "torus":
        return ({"type": "sdf_torus", "major_radius": size, "minor_radius": 0.3 * size,
                 "center": c, "to_world": T().rotate([1, 0, 0], 50 + angle)},
                ["minor_radius", "center"])
    if kind == "blend":    # a composite: a smooth union of two spheres
        return ({"type": "sdf_union", "smoothness": 0.15, "center": c,
                 "a": {"type": "sdf_sphere", "radius": 0.7 * size, "center": [-0.5 * size, 0, 0]},
                 "b": {"type": "sdf_sphere", "radius": 0.6 * size, "center": [0.5 * size, 0, 0]}},
                ["smoothness", "child0.radius", "center"])
    # a register_sdf shape under a modifier (twist)
    return ({"type": "test_combined_user_box", "twist": 0.5, "center": c, "to_world": rot},
            ["rounding", "center"])


KINDS = ("sphere", "box", "torus", "blend", "user")
SHAPE = st.tuples(st.sampled_from(KINDS),
                  st.tuples(st.floats(-0.45, 0.45), st.floats(-0.35, 0.35),
                            st.floats(-0.3, 0.3)),
                  st.floats(0.2, 0.35), st.floats(0.0, 90.0))
SCENES = st.tuples(st.lists(SHAPE, min_size=2, max_size=4), st.integers(0, 100),
                   st.sampled_from(["sdf_phong", "sdf_path"]),
                   st.sampled_from(["forward", "reverse"]))


def scene(shapes, integrator, warp, spp):
    integ = ({"type": "sdf_path", "max_depth": 2} if integrator == "sdf_path" else
             {"type": "sdf_phong", "ambient": {"type": "rgb", "value": 1.0}, "shadows": "none"})
    d = {"type": "scene", "integrator": dict(integ, warp=warp),
         "env": {"type": "constant", "radiance": {"type": "rgb", "value": 1.0}},
         "sensor": {"type": "perspective", "fov": 40,
                    "to_world": T().look_at([0.3, 0.5, 4], [0, 0, 0], [0, 1, 0]),
                    "film": {"type": "hdrfilm", "width": RES, "height": RES,
                             "pixel_format": "rgb", "rfilter": {"type": "gaussian"}},
                    "sampler": {"type": "independent", "sample_count": spp}}}
    for i, s in enumerate(shapes):
        d[f"s{i}"] = dict(s, bsdf=GREY)
    return mi.load_dict(d)


def _case(example):
    shapes, pick, integrator, mode = example
    made = [_shape(*s) for s in shapes]
    i = pick % len(made)
    keys = made[i][1]
    key = f"s{i}.{keys[(pick // len(made)) % len(keys)]}"
    return [m[0] for m in made], key, integrator, mode


def derivatives(shapes, key, integrator, mode, warp=True):
    w = image_derivatives.weights(RES)
    fd = [image_derivatives.finite_difference(scene(shapes, integrator, False, FD_SPP), key, w,
                                              FD_H, seed, FD_SPP) for seed in FD_SEEDS]
    fn = image_derivatives.forward if mode == "forward" else image_derivatives.reverse
    ad = [fn(scene(shapes, integrator, warp, SPP[integrator]), key, w, seed) for seed in AD_SEEDS]
    return ad, fd


def _scale(shapes, integrator):
    """The image derivative's scale: the weighted image sum (a derivative of order one
    image per unit of the parameter)."""
    img = mi.render(scene(shapes, integrator, False, 8), seed=1)
    return float(np.sum(np.array(img, np.float64) * image_derivatives.weights(RES)))


def agrees(ad, fd, integrator, scale):
    a, f = statistics.fmean(ad), statistics.fmean(fd)
    s = (statistics.variance(ad) / len(ad) + statistics.variance(fd) / len(fd)) ** 0.5
    s = max(s, NOISE_MIN * max(abs(a), abs(f)))
    return abs(a - f) <= REL[integrator] * abs(f) + 3.0 * s + FLOOR * scale


@settings(max_examples=8, deadline=None, derandomize=True, database=None)
@given(SCENES)
def test01_combined_scenes_match_finite_differences(example):
    shapes, key, integrator, mode = _case(example)
    ad, fd = derivatives(shapes, key, integrator, mode)
    scale = _scale(shapes, integrator)
    print(f"{example}\n{key} {integrator} {mode}: AD {np.round(ad, 2)}, "
          f"FD {np.round(fd, 2)}, scale {scale:.1f}")
    assert agrees(ad, fd, integrator, scale), (ad, fd, scale)


FIXED = [  # a sphere sunk into a rounded box; a torus beside a blend, their boxes overlapping
    ([("sphere", (0.0, 0.0, 0.0), 0.3, 0.0), ("box", (0.3, 0.05, 0.0), 0.25, 20.0)],
     0, "sdf_phong", "forward"),
    ([("torus", (-0.3, 0.0, 0.0), 0.3, 10.0), ("blend", (0.35, 0.0, -0.2), 0.3, 0.0)],
     0, "sdf_path", "reverse"),
]


@pytest.mark.parametrize("example", FIXED, ids=["sphere_in_box", "torus_blend"])
def test02_the_rule_catches_wrong_gradients(example):
    """On fixed scenes: the warp's derivative passes, the plain one (no silhouettes) and the
    warp's times 1.3 do not."""
    shapes, key, integrator, mode = _case(example)
    ad, fd = derivatives(shapes, key, integrator, mode)
    scale = _scale(shapes, integrator)
    assert agrees(ad, fd, integrator, scale), (ad, fd)
    assert not agrees([1.3 * x for x in ad], fd, integrator, scale), (ad, fd)
    plain, _ = derivatives(shapes, key, integrator, mode, warp=False)
    assert not agrees(plain, fd, integrator, scale), (plain, fd)


def _metaballs(n_side=4, spacing=0.22, radius=0.13, smoothness=0.1):
    """A smooth union of n_side^3 spheres on a grid (64: traced as data, through the cell
    lists and the hierarchy of ``composite_tree``), centred at the origin."""
    d = {"type": "sdf_union", "smoothness": smoothness}
    g = (np.arange(n_side) - 0.5 * (n_side - 1)) * spacing
    for i, (x, y, z) in enumerate((x, y, z) for z in g for y in g for x in g):
        d[f"c{i}"] = {"type": "sdf_sphere", "radius": radius * (1.0 + 0.1 * ((i * 7) % 3)),
                      "center": [float(x), float(y), float(z)]}
    return d


def _union(s):
    """The scene's sdf_union (``scene.shapes()`` is not in file order)."""
    return next(x for x in s.shapes() if type(x).__name__ == "SDFUnion")


def _path_derivative(mode, wide, key="s0.child60.radius"):
    """d sum(image W) / d ``key`` of a 64-child union beside a sphere (their boxes
    overlapping) under ``sdf_path`` (depth 2, no warp: the replay's loop), the union traced
    as data (``wide``) or unrolled (``composite_tree.WIDE_MIN`` raised meanwhile)."""
    from mitsdf.shapes import composite_tree
    shapes = [_metaballs(), {"type": "sdf_sphere", "radius": 0.3, "center": [0.55, 0.1, 0.1]}]
    before = composite_tree.WIDE_MIN
    composite_tree.WIDE_MIN = 64 if wide else 10 ** 6
    try:      # for the whole derivative: each params.update() makes the record again
        s = scene(shapes, "sdf_path", False, 8)
        assert (_union(s).record.stacked is not None) == wide
        fn = image_derivatives.forward if mode == "forward" else image_derivatives.reverse
        return fn(s, key, image_derivatives.weights(RES), 5)
    finally:
        composite_tree.WIDE_MIN = before


def test03_a_wide_unions_child_in_sdf_paths_loop():
    """A child's parameter of a union traced as data, differentiated inside ``sdf_path``'s
    loop (its replay), forward and reverse: the derivative of the unrolled fold, which shares
    none of the data path's code (the walks, the cell lists, the blend slots), and each mode
    the other's. Both modes failed before ``shape_record.attached_once``: the stacked values'
    concatenation was made inside the loop and its adjoint read a gradient accumulated there
    ("remains dirty")."""
    got = {(mode, wide): _path_derivative(mode, wide)
           for mode in ("forward", "reverse") for wide in (True, False)}
    print(got)
    assert abs(got["forward", True]) > 0.5
    for mode in ("forward", "reverse"):
        assert got[mode, True] == pytest.approx(got[mode, False], rel=1e-3), mode
    assert got["forward", True] == pytest.approx(got["reverse", True], rel=1e-3)


@pytest.mark.parametrize("key,mode,smoothness",
                         [("s0.child60.radius", "forward", 0.1), ("s1.radius", "reverse", 0.1),
                          ("s0.child60.radius", "reverse", 0.0)],
                         ids=["child_forward", "sphere_reverse", "hard_child_reverse"])
def test04_a_wide_union_beside_a_sphere_under_the_warp(key, mode, smoothness):
    """Silhouette derivatives (``sdf_phong``, warp) of a 64-child union beside a sphere whose
    box overlaps its box: a child's radius (through the blend slots, the union's outline)
    and the sphere's, against finite differences; without the warp they do not agree.
    Finite differences at h 0.02, 0.01 and 0.005 (1024 spp) agree within 6% for both (not for
    every child: see ``mitsdf.diff.warp``'s measured bias where a child bulges out of the
    blend). The hard union (smoothness 0, also traced as data): the child's finite
    differences -27.4 / -28.2, -27.5 / -28.1, -26.7 / -27.6 at the three steps (two seeds).
    ``sdf_path`` under the warp is left to test03's loop and test01's small unions:
    its three fields evaluate a wide union at every point (100 s per render here)."""
    shapes = [_metaballs(smoothness=smoothness),
              {"type": "sdf_sphere", "radius": 0.3, "center": [0.55, 0.1, 0.1]}]
    assert _union(scene(shapes, "sdf_phong", True, 1)).record.stacked is not None  # data path
    ad, fd = derivatives(shapes, key, "sdf_phong", mode)
    scale = _scale(shapes, "sdf_phong")
    print(f"{key} {mode}: AD {np.round(ad, 3)}, FD {np.round(fd, 3)}, scale {scale:.1f}")
    assert agrees(ad, fd, "sdf_phong", scale), (ad, fd, scale)
    plain, _ = derivatives(shapes, key, "sdf_phong", mode, warp=False)
    assert not agrees(plain, fd, "sdf_phong", scale), (plain, fd)


@pytest.mark.parametrize("integrator,warp", [("sdf_path", False), ("sdf_path", True),
                                             ("sdf_phong", True)],
                         ids=["path_plain", "path_warp", "phong_warp"])   # flat phong: 0
def test05_render_forward_of_a_derived_parameter(integrator, warp):
    """``integrator.render_forward`` called directly, as Mitsuba documents it, with the
    parameter a leaf and with it derived (params[key] = base + theta, theta's gradient set):
    the same derivative. Under the warp the derived one was counted twice over (-6.5 against
    -19.7, found by review: the warp's first traversal keeps its edges, and the records'
    own traversal crossed them again); before ``attached_once`` it raised."""
    def derivative(derived):
        s = scene([{"type": "sdf_sphere", "radius": 0.5, "center": [0.0, 0.0, 0.0]}],
                  integrator, warp, 4)
        params = mi.traverse(s)
        if derived:
            theta = mi.Float(0.0)
            dr.enable_grad(theta)
            dr.set_grad(theta, 1.0)
            params["s0.radius"] = mi.Float(params["s0.radius"]) + theta
        else:
            dr.enable_grad(params["s0.radius"])
            dr.set_grad(params["s0.radius"], 1.0)
        params.update()
        image = s.integrator().render_forward(s, params, seed=3)
        return float(np.sum(np.array(image, np.float64) * image_derivatives.weights(RES)))

    leaf = derivative(False)
    assert abs(leaf) > 1.0
    assert derivative(True) == pytest.approx(leaf, rel=1e-5)
