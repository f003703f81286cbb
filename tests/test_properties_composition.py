"""Property-based tests (hypothesis, issue 19) of composition, against the same trees
evaluated in float64 by NumPy (``mitsdf_studies.reference``: the operators written out from
the formulas in composite.py's and modifiers.py's docstrings, no mitsdf code):
- composites (test01): sdf_union, sdf_intersection, sdf_difference of 2-3 random children
  (primitives, planes included, or composites), each with its own to_world (scaled per axis
  too) and center, its distortion and modifiers; smoothness 0 or random; the composite
  distorted and placed at random;
- modifiers (test02, test03) on primitives: repeat (infinite), repeat with repeat_count,
  elongate, twist, bend, round, onion, each alone and 2-4 together, within their documented
  ranges (twist and bend kept moderate), with distortion and placement;
- modifiers on composites (test04): 1-3 of them (limited repetition only).
Each scene is hit by random rays and checked for tests/test_properties.py's properties
(``property_helpers.check_field``): no NaN, unit normals not along the ray, hits on the
float64 field's surface (|F| / |grad F| <= 1e-3 t), and on robust rays hit/miss and t
(1e-3 relative) as the float64 march finds them. test05 shows that the check fails on a
wrong tree.

The float64 tree follows mitsdf's documented conversions: a child's value in its parent's
units is v_i = f_i s_i / L_i (s_i its to_world's smallest singular value, L_i its Lipschitz
factor), and a shape's modifiers apply in their documented order (the repetition of the copy
made by elongate, twist, bend and the distortion; round and onion on the value). A hard fold's
surface does not depend on the v_i's scale; what reads the values does (a smooth blend, round
and onion on a composite), so below such a node the trees hold only what has a written-out
factor: distortion (1 + sqrt(axes) |alpha beta|), elongate, round and onion (1); no twist,
bend (whose factor is not written out here; test07 writes it out for its cases) or
repetition. test06 and test07 hold the reproducers of two bugs these tests found, fixed since:
a composite's box cut the surface of scaled or distorted children off, and a twisted child's
guard made flat faces under a parent's round, onion or blend. A child scaled non-uniformly
makes the field a bound only: the surface is what must agree.

Runs are reproducible: hypothesis keeps no example database, and each case has its own fixed
seed (``run_property``).
"""

import math
import zlib

import mitsuba as mi
import numpy as np
import pytest
from hypothesis import assume, given, seed, settings
from hypothesis import strategies as st

from mitsdf_studies import reference as ref
from mitsdf_studies.rays import mitsdf_hits
from property_helpers import (DISTORTION, PRIMITIVES, PROPERTY, check_field, field64, floats,
                              matrix, vec)

BOUNDED = ["sphere", "box", "torus", "ellipsoid"]
MARGIN = 0.05     # the float64 field is exact where it is below MARGIN (> SHIFT)


def signed(lo, hi):
    return st.tuples(floats(lo, hi), st.booleans()).map(lambda v: v[0] if v[1] else -v[0])


AXIS_SETS = ["x", "y", "z", "xy", "xz", "yz", "xyz"]


def on_axes(axes, values):
    """``values`` on the named axes, 0 on the others."""
    return [v if a in axes else 0.0 for a, v in zip("xyz", values)]


def lattice(axis_sets, most, spacing=(0.5, 2.0)):
    """repeat with repeat_count: random spacings (copies wider than their cell too), 0 to
    ``most`` copies each side (1 on three axes)."""
    return st.tuples(st.sampled_from(axis_sets), vec(*spacing),
                     st.lists(st.integers(0, most), min_size=3, max_size=3)).map(
        lambda v: {"repeat": on_axes(v[0], v[1]), "repeat_count": on_axes(
            v[0], [float(min(n, 1 if len(v[0]) == 3 else most)) for n in v[2]])})


# Modifier values (documented ranges; twist and bend kept moderate).
MODIFIER = {
    "repeat": st.tuples(st.sampled_from(["x", "z", "xz", "xy"]), vec(0.8, 2.5)).map(
        lambda v: {"repeat": on_axes(*v)}),
    "repeat_count": lattice(AXIS_SETS, 2),
    "elongate": st.tuples(st.sampled_from(AXIS_SETS), vec(0.05, 0.4)).map(
        lambda v: {"elongate": on_axes(*v)}),
    "twist": signed(0.2, 1.5).map(lambda k: {"twist": k}),
    "bend": signed(0.1, 0.8).map(lambda k: {"bend": k}),
    "round": floats(0.02, 0.2).map(lambda r: {"round": r}),
    "onion": floats(0.02, 0.1).map(lambda t: {"onion": t}),
}
# On composites and their children: smaller lattices (mitsdf's kernel holds a copy of the
# whole tree per cell of the repetition's window, and compiling it is most of the time).
ON_COMPOSITES = {**MODIFIER, "repeat_count": lattice(["x", "y", "z"], 1,
                                                     (1.0, 2.5))}
SMOOTH_SAFE = ("elongate", "round", "onion")     # documented factor 1: any composite's child
# Placements (axis, angle, scale, move) for ``matrix``. The axis is normalised here:
# ScalarTransform4f.rotate does not normalise it, and a rotation about a non-unit axis a is
# not a rotation (its matrix scales by cos + (1 - cos) |a|^2 along a, singular for some
# angles when |a| < 1).
AXIS = vec(-1, 1).filter(lambda a: np.linalg.norm(a) > 0.2).map(
    lambda a: list(np.array(a) / np.linalg.norm(a)))


def placement(scale, move):
    return st.one_of(st.none(), st.tuples(AXIS, floats(0, 180), scale, move))


WORLD_TRANSFORM = placement(floats(0.6, 1.6), vec(-0.3, 0.3))     # rigid, uniformly scaled
CHILD_TRANSFORM = placement(vec(0.6, 1.5), vec(-0.4, 0.4))        # scaled per axis
SMOOTHNESS = st.one_of(st.just(0.0), floats(0.02, 0.5))


def modifiers(names, table=MODIFIER):
    """A strategy of one dict holding the modifiers ``names``."""
    return st.tuples(*[table[n] for n in names]).map(
        lambda ds: {k: v for d in ds for k, v in d.items()})


def some_modifiers(names, lo, hi, table=MODIFIER):
    """lo to hi of the modifiers ``names`` (repeat and repeat_count not both)."""
    return st.lists(st.sampled_from(names), min_size=lo, max_size=hi, unique=True).filter(
        lambda ns: not {"repeat", "repeat_count"} <= set(ns)).flatmap(
        lambda ns: modifiers(ns, table))


# ---- the drawn trees -------------------------------------------------------------------------
# A node: {"kind": primitive, "params"} or {"op", "k", "children"}, and "center", "m" (4x4
# to_world), "distortion" (dict or None), "mods" (name -> value).

@st.composite
def leaf(draw, kinds, mods=st.just({}), place=CHILD_TRANSFORM, distort=True):
    kind = draw(st.sampled_from(kinds))
    plane = kind == "plane"
    return {"kind": kind, "params": draw(PRIMITIVES[kind]), "center": draw(vec(-0.4, 0.4)),
            "m": matrix(draw(place)), "mods": {} if plane else draw(mods),
            "distortion": draw(DISTORTION) if distort and not plane else None}


@st.composite
def composite(draw, op=None, kinds=BOUNDED + ["plane"], place=CHILD_TRANSFORM, nest=True,
              distort=False, read=False):
    """2-3 children, random smoothness (0 half the time), one child in five a composite
    itself (of bounded children). Where nothing reads the children's values (a hard fold
    under no smooth blend: ``read`` false), children may also be twisted, bent or repeated
    (test07)."""
    op = op or draw(st.sampled_from(["union", "intersection", "difference"]))
    k = draw(SMOOTHNESS)
    read = read or k > 0.0
    names = SMOOTH_SAFE if read else SMOOTH_SAFE + ("twist", "bend", "repeat_count")
    child_mods = st.one_of(st.just({}), some_modifiers(names, 1, 2, ON_COMPOSITES))
    children = []
    for i in range(draw(st.integers(2, 3))):
        if nest and draw(st.integers(0, 4)) == 0:
            children.append(draw(composite(kinds=BOUNDED, nest=False, read=read)))
        else:
            children.append(draw(leaf(kinds, child_mods)))
    return {"op": op, "k": k, "children": children, "center": draw(vec(-0.3, 0.3)),
            "m": matrix(draw(place)), "mods": {},
            "distortion": draw(DISTORTION) if distort else None}


def to_dict(node):
    """The node as Mitsuba's load_dict takes it."""
    if "op" in node:
        d = {"type": f"sdf_{node['op']}", "smoothness": node["k"]}
        for i, c in enumerate(node["children"]):
            d[f"c{i}"] = to_dict(c)
    else:
        d = {"type": f"sdf_{node['kind']}", **node["params"]}
    d["center"] = list(node["center"])
    d["to_world"] = mi.ScalarTransform4f(node["m"].tolist())
    d.update(node["distortion"] or {})
    d.update(node["mods"])
    return d


# ---- the float64 tree ------------------------------------------------------------------------

def lipschitz(node):
    """A child's documented Lipschitz factor (None: not written out here)."""
    if "L" in node:
        return node["L"]     # a reproducer's assumed factor
    if "twist" in node["mods"] or "bend" in node["mods"]:
        return None      # not written out here: such a child is drawn in hard composites only
    dist = node["distortion"]
    if dist is None:
        return 1.0
    return 1.0 + math.sqrt(len(dist["distort_axes"])) * abs(dist["distort_alpha"]
                                                            * dist["distort_beta"])


def reach(node, mu, core=False, copy=False):
    """A radius R with f <= mu only where |x - x0| <= R (mu >= 0): x in the node's parent
    frame, x0 = t + A c its centre there (``core``: in the frame of its core, x0 = 0;
    ``copy``: of one copy of a repetition). Inf: unbounded. Every primitive here is above its
    box's distance, |q| - |corner|; twist and bend keep |q|, elongate moves it by at most |h|,
    the distortion by sqrt(axes) beta; smin(a, b) >= min(a, b) - k / 4, and an intersection
    or a difference is above its first child."""
    mods, dist = node["mods"], node["distortion"]
    if core:
        if "op" not in node:
            p = node["params"]
            return mu + {"sphere": lambda: p["radius"],
                         "box": lambda: np.linalg.norm(p["half_extents"]),
                         "torus": lambda: p["major_radius"] + p["minor_radius"],
                         "ellipsoid": lambda: np.linalg.norm(p["radii"]),
                         "plane": lambda: np.inf}[node["kind"]]()
        children = node["children"]
        if node["op"] == "union":
            mu = mu + (len(children) - 1) * node["k"] / 4
        else:
            children = children[:1]
        return max(np.linalg.norm(centre(c)) + reach(c, mu / unit(c)) for c in children)
    if copy:
        R = reach(node, mu, core=True) + np.linalg.norm(mods.get("elongate", [0.0] * 3))
        if dist:
            R += math.sqrt(len(dist["distort_axes"])) * dist["distort_beta"]
        return R
    mu = mu + mods.get("round", 0.0) + mods.get("onion", 0.0)
    R = reach(node, mu, copy=True)
    if "repeat" in mods:
        count = mods.get("repeat_count")
        R = R + np.linalg.norm(np.asarray(mods["repeat"]) * count) if count else np.inf
    return R * np.linalg.norm(node["m"][:3, :3], 2)


def centre(node):
    """The node's centre in its parent's frame, t + A c."""
    return node["m"][:3, :3] @ np.asarray(node["center"]) + node["m"][:3, 3]


def unit(node):
    """A child's conversion to its composite's units, s / L (L 1 where not written out:
    twist and bend, drawn only where nothing reads the values, and the surface does not
    depend on it)."""
    return ref.smallest_scale64(node["m"]) / (lipschitz(node) or 1.0)


def field(node, level=MARGIN):
    """f(x): the node's value at points x (n, 3) of its parent's frame, in its own units;
    exact where |f| <= ``level``, beyond ``level`` with the exact value's sign elsewhere (a
    repetition evaluates only the copies that can matter: see ``ref.repeat64``)."""
    mods, dist = node["mods"], node["distortion"]
    # The value before round and onion, and the repetition, exact up to ``above``.
    above = level + mods.get("round", 0.0) + mods.get("onion", 0.0)
    if "op" in node:
        smooth, k, n = node["k"] > 0.0, node["k"], len(node["children"])
        parts = []
        for c in node["children"]:
            assert lipschitz(c) is not None or not smooth, "a smooth blend's child without L"
            # A child above this, in its units, leaves the fold above ``above``, blend and all.
            parts.append((field(c, (above + (n - 1) * k / 4 + k) / unit(c)), unit(c)))

        def core(q):
            return ref.fold64(node["op"], [f(q) * u for f, u in parts], k)
    else:
        core = field64(node["kind"], node["params"])

    def copy(q):
        if "elongate" in mods:
            q = ref.elongate64(q, mods["elongate"])
        if "twist" in mods:
            q = ref.twist64(q, mods["twist"])
        if "bend" in mods:
            q = ref.bend64(q, mods["bend"])
        if dist:
            q = ref.distort(q, dist["distort_alpha"], dist["distort_beta"], dist["distort_axes"])
        return core(q)

    count = mods.get("repeat_count")
    far = reach(node, above, copy=True)     # how far from a copy it can be below ``above``

    def f(x):
        q = ref.local64(x, node["m"], node["center"])
        if "repeat" in mods:
            d = ref.repeat64(copy, q, mods["repeat"], count, far, above)
        else:
            d = copy(q)
        if "round" in mods:
            d = d - mods["round"]
        if "onion" in mods:
            d = np.abs(d) - mods["onion"]
        return d

    return f


def world_field(node):
    """F(p) at world points: the root's field, evaluated only in the ball where it can be
    below MARGIN (MARGIN outside it: all that a march, its shifts by SHIFT and the robustness
    rule read there is that it is positive); the float64 march's cost."""
    F, c, R = field(node), centre(node), reach(node, MARGIN)
    if not np.isfinite(R):
        return F

    def culled(p):
        out = np.full(len(p), MARGIN)
        inside = np.linalg.norm(p - c, axis=1) <= R
        if inside.any():
            out[inside] = F(p[inside])
        return out
    return culled


def check(node, seed, reference=None):
    """The properties of the drawn tree's scene against its float64 tree (``reference``: a
    different tree, to show that the check fails on a wrong one)."""
    try:
        scene = mi.load_dict({"type": "scene", "shape": to_dict(node)})
    except Exception as e:      # an intersection whose children's boxes do not overlap
        assume("do not overlap" not in str(e))
        raise
    return check_field(scene, world_field(reference or node), centre(node), seed)


def run_property(tree, examples, label):
    """``examples`` trees drawn from ``tree``, checked. Each case is seeded by its ``label``:
    derandomized alone, the cases of one parametrized test (whose inner test is the same
    code) would all draw from one sequence of choices."""
    counts = []

    @seed(zlib.crc32(label.encode()))
    @settings(PROPERTY, max_examples=examples)
    @given(node=tree, rays=st.integers(0, 2 ** 31))
    def run(node, rays):
        counts.append(check(node, rays))

    run()
    # The rule was applied to enough robust rays to mean something.
    assert sum(c for c, _ in counts) >= 0.5 * sum(n for _, n in counts)


def placed(tree):
    """The tree placed in the world (WORLD_TRANSFORM: rigid, uniformly scaled)."""
    return st.tuples(tree, WORLD_TRANSFORM).map(lambda v: {**v[0], "m": matrix(v[1])})


# ---- the tests ---------------------------------------------------------------------------------

@pytest.mark.parametrize("op", ["union", "intersection", "difference"])
def test01_composites(op):
    run_property(placed(composite(op, distort=True)), 5, op)


@pytest.mark.parametrize("name", sorted(MODIFIER))
def test02_each_modifier_on_a_primitive(name):
    run_property(leaf(BOUNDED, modifiers((name,)), place=WORLD_TRANSFORM), 3, name)


def test03_modifier_combinations_on_primitives():
    tree = leaf(BOUNDED, some_modifiers(sorted(MODIFIER), 2, 4), place=WORLD_TRANSFORM)
    run_property(tree, 6, "combinations")


def with_modifiers(mods):
    """A composite taking ``mods``: with round or onion, which read its value, of children
    without twist, bend or repetition (test07); scaled per axis and distorted (test06)."""
    read = bool({"round", "onion"} & set(mods))
    return composite(kinds=BOUNDED, place=WORLD_TRANSFORM, nest=False,
                     read=read).map(lambda c: {**c, "mods": mods})


def test04_modifiers_on_composites():
    """Limited repetition only (an infinite one's float64 copies are bounded for leaves)."""
    names = sorted(set(MODIFIER) - {"repeat"})
    run_property(some_modifiers(names, 1, 3, ON_COMPOSITES).flatmap(with_modifiers), 8,
                 "composites")


def test05_the_check_can_fail():
    """A smooth union checked against its tree with another smoothness, and a twist checked
    against the opposite twist, are caught."""
    union = composition("union", [sphere(0.5), box([0.3] * 3, center=[0.6, 0, 0])], k=0.3)
    with pytest.raises(AssertionError):
        check(union, 1, reference={**union, "k": 0.2})
    twisted = box([0.6, 0.9, 0.2], twist=0.8)
    with pytest.raises(AssertionError):
        check(twisted, 1, reference={**twisted, "mods": {"twist": -0.8}})


# ---- the bugs found: minimal reproducers ---------------------------------------------------

def sphere(r, center=(0, 0, 0), m=None, **mods):
    return {"kind": "sphere", "params": {"radius": r}, "center": list(center),
            "m": np.eye(4) if m is None else m, "mods": mods, "distortion": None}


def box(h, center=(0, 0, 0), distortion=None, **mods):
    return {"kind": "box", "params": {"half_extents": list(h)}, "center": list(center),
            "m": np.eye(4), "mods": mods, "distortion": distortion}


def composition(op, children, k=0.0, **mods):
    return {"op": op, "k": k, "children": children, "center": [0.0] * 3, "m": np.eye(4),
            "mods": mods, "distortion": None}


def first_hit(node, o, d):
    """(mitsdf's t, the float64 march's t) of the ray o + t d (d normalised here)."""
    o, d = np.array([o], float), ref.unit(np.array([d], float))
    scene = mi.load_dict({"type": "scene", "shape": to_dict(node)})
    t = mitsdf_hits(scene, o, d)[0][0]
    return t, ref.march_first_root(world_field(node), o, d, 0.0, 10.0, 2e-3)[0][0]


def agrees(t, t_ref):
    return bool(np.isfinite(t_ref) and abs(t - t_ref) <= 1e-3 * t_ref)


SCALE_Y2 = matrix(([1, 0, 0], 0.0, [1.0, 2.0, 1.0], [0, 0, 0]))


@pytest.mark.parametrize("case", ["round_scaled_child", "round_distorted_child",
                                  "smooth_union_scaled_children"])
def test06_bounds_of_a_composite_of_scaled_or_distorted_children(case):
    """float64 t: 3.801, 4.316, 3.766. Before the children's boxes were grown by the pad
    times L_i sigma_max / s_i (``composite._child_box``), mitsdf missed each: the box padded
    by round + onion + k / 4 in the composite's units cut the surface off (the ray entered
    it inside the solid). The first case's child alone, rounded by 0.1, is hit at 3.801."""
    node, o, d = {
        "round_scaled_child": (composition("union", [sphere(0.5, m=SCALE_Y2)], round=0.1),
                               [0.01, 5, 0.02], [0, -1, 0]),
        "round_distorted_child": (
            composition("union", [box([0.5] * 3, distortion={
                "distort_alpha": 1.0, "distort_beta": 0.25, "distort_axes": "y"})],
                round=0.0625),
            [0.9441, -0.992, 4.8088], [-0.1374, 0.1425, -0.9802]),
        "smooth_union_scaled_children": (
            composition("union", [sphere(0.5, [0.1, 0, 0], SCALE_Y2),
                                  sphere(0.5, [-0.1, 0, 0], SCALE_Y2)], k=0.5),
            [0.0, 5, 0.01], [0, -1, 0]),
    }[case]
    t, t_ref = first_hit(node, o, d)
    assert agrees(t, t_ref), (t, t_ref)


@pytest.mark.parametrize("case", ["onion", "round", "smooth_union"])
def test07_a_composite_reading_a_twisted_childs_value(case):
    """The child's factor as documented (modifiers.py): L = (m + sqrt(m^2 + 4)) / 2 at m =
    |k| rho, rho the largest distance from the axis over the cell box (the square |x|, |z| <=
    rho0 that the twist can reach, rho0 that of the untwisted box, elongation undone): the
    box, rho0 = |(0.3, 0.3)|, rho = sqrt(2) rho0 = 0.6, L = 1.344; the sphere elongated by
    0.25 on x, rho0 = |(1, 1)|, rho = 2, L = 2.414. float64 t 4.6332, 4.6332, 3.8151. Before
    the guard also read the field outside the cell (``Modifiers.guard``), mitsdf gave 4.526,
    4.526, 3.582: flat faces of normal +z at the cell box, where the guard's value L b + r +
    t fell to 0 after the parent's onion, round or blend."""
    twisted = (sphere(1.0, elongate=[0.25, 0.0, 0.0], twist=-1.0) if case == "smooth_union"
               else box([0.3, 0.5, 0.3], twist=1.0))
    node = (composition("union", [twisted, sphere(1.0)], k=0.5) if case == "smooth_union"
            else composition("union", [twisted], **{case: 0.05}))
    rho = 2.0 if case == "smooth_union" else math.sqrt(2.0) * math.hypot(0.3, 0.3)
    twisted["L"] = 0.5 * (rho + math.sqrt(rho * rho + 4.0))
    t, t_ref = first_hit(node, [0.02, 0.01, 5], [0, 0, -1])
    assert agrees(t, t_ref), (t, t_ref)
