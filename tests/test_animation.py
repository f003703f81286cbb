"""Animations in this process (mitsdf.render_frames, no Ray): -D expressions (checked, then
evaluated per frame), in-place edits against reloads (which compile nothing after the first
frame), numbered frames and videos, atomic writes and --resume, a failing frame."""

import os

import keyword
import math

import drjit as dr
import numpy as np
import pytest
from hypothesis import given, settings, strategies as st

import mitsuba as mi

import mitsdf
from mitsdf.frames import expressions, plan as frames
from mitsdf.frames.expressions import ExpressionError

# A distorted ball under a sky, path traced at 16x16: `beta` (its distortion) and `radius`
# are traversable, `x` (inside a transform) and `depth` (an integer) are reload-only.
SCENE = """<scene version="3.0.0">
    <default name="beta" value="0.1"/>
    <default name="radius" value="0.8"/>
    <default name="x" value="0"/>
    <default name="depth" value="3"/>
    <default name="spp" value="2"/>
    <integrator type="sdf_path"><integer name="max_depth" value="$depth"/></integrator>
    <sensor type="perspective">
        <float name="fov" value="40"/>
        <transform name="to_world"><lookat origin="0, 0, -4" target="0, 0, 0" up="0, 1, 0"/>
        </transform>
        <sampler type="independent"><integer name="sample_count" value="$spp"/></sampler>
        <film type="hdrfilm"><integer name="width" value="16"/><integer name="height" value="16"/>
            <rfilter type="box"/></film>
    </sensor>
    <shape type="sdf_sphere" id="ball">
        <float name="radius" value="$radius"/>
        <float name="distort_alpha" value="6"/>
        <float name="distort_beta" value="$beta"/>
        <transform name="to_world"><translate value="$x, 0, 0"/></transform>
        <bsdf type="diffuse"><rgb name="reflectance" value="0.7, 0.3, 0.2"/></bsdf>
    </shape>
    <emitter type="constant"><rgb name="radiance" value="0.8, 0.9, 1.0"/></emitter>
</scene>
"""
TIMES = [0.0, 0.25, 0.5, 0.75]


@pytest.fixture
def scene(tmp_path):
    path = tmp_path / "ball.xml"
    path.write_text(SCENE)
    return str(path)


def exr(path):
    return np.array(mi.Bitmap(str(path)), dtype=np.float32)


def still(scene, out, **defines):
    """One frame with plain values: the reference an animated frame must equal."""
    r = mitsdf.render_frames(scene, str(out), None, {k: str(v) for k, v in defines.items()},
                             quiet=True)
    assert r.ok, r.failed
    return exr(out)


# ---- expressions ------------------------------------------------------------------------

def test01_expressions_plain_values_and_integers():
    d = expressions.parse("beta", "0.25*(1+sin(2*pi*t))/2")
    assert d.is_expression
    assert d.evaluate(0.25, 6) == [pytest.approx(0.25)]
    assert expressions.parse("n", "frame*2").evaluate(0.0, 3) == [6]
    for plain in ("40", "-1.5e-3", "0.5, 0.2, 0.1", "soft", "Au", "textures/sky.exr"):
        d = expressions.parse("v", plain)
        assert not d.is_expression and d.evaluate(1.0, 1) == plain
    vec = expressions.parse("c", "0, 0.5*cos(t), t")
    assert expressions.format_value(vec, vec.evaluate(0.0, 0), False) == "0.0, 0.5, 0.0"
    # An integer where the XML wants one: whole results lose the decimal point.
    whole = expressions.parse("depth", "2*1.5")
    assert expressions.format_value(whole, whole.evaluate(0, 0), True) == "3"
    assert expressions.format_value(whole, whole.evaluate(0, 0), False) == "3.0"
    half = expressions.parse("depth", "t")
    with pytest.raises(ExpressionError, match="wants an integer"):
        expressions.format_value(half, half.evaluate(0.5, 0), True)


@pytest.mark.parametrize("text,named", [
    ("0.5*sinn(t)", "function 'sinn'"),
    ("beta*2", "name 'beta'"),
    ("__import__('os').getcwd()", "call"),
    ("t.__class__", "attribute access"),
    ("[t for t in (1, 2)][0]", "indexing"),
    ("open('x')", "function 'open'"),
    ("(lambda: 1)()", "call"),
    ("'a' * 3", "constant 'a'"),
    ("t if t else x", "name 'x'"),
    ("t @ t", "operator MatMult"),
])
def test02_disallowed_parts_are_named(text, named):
    with pytest.raises(ExpressionError) as e:
        expressions.parse("v", text)
    assert named in str(e.value) and "not allowed" in str(e.value)


# Expressions of the allowed grammar, each built with the function it means (text, f(t,
# frame)): a reference that shares nothing with the checker nor with simpleeval.
_LEAF = st.one_of(
    st.sampled_from([("t", lambda t, n: t), ("frame", lambda t, n: n),
                     ("pi", lambda t, n: math.pi)]),
    st.floats(0.1, 9.0).map(lambda v: round(v, 3)).map(lambda v: (repr(v), lambda t, n: v)))
_UNARY = {"sin": ("sin({})", math.sin), "cos": ("cos({})", math.cos),
          "exp": ("exp(({})*0.1)", lambda x: math.exp(x * 0.1)),
          "sqrt": ("sqrt(abs({}))", lambda x: math.sqrt(abs(x))), "abs": ("abs({})", abs)}
_BINARY = {"+": lambda a, b: a + b, "-": lambda a, b: a - b, "*": lambda a, b: a * b}


def _unary(name, child):
    form, f = _UNARY[name]
    return form.format(child[0]), lambda t, n: f(child[1](t, n))


def _binary(a, op, b):
    return f"({a[0]} {op} {b[0]})", lambda t, n: _BINARY[op](a[1](t, n), b[1](t, n))


def _pair(name, a, b):
    f = min if name == "min" else max
    return f"{name}({a[0]}, {b[0]})", lambda t, n: f(a[1](t, n), b[1](t, n))


def _tree(children):
    return st.one_of(st.builds(_unary, st.sampled_from(sorted(_UNARY)), children),
                     st.builds(_binary, children, st.sampled_from(sorted(_BINARY)), children),
                     st.builds(_pair, st.sampled_from(["min", "max"]), children, children))


EXPRESSIONS = st.recursive(_LEAF, _tree, max_leaves=6)


@settings(max_examples=150, deadline=None, derandomize=True, database=None)
@given(EXPRESSIONS, st.floats(-3, 3), st.integers(0, 500))
def test02b_allowed_expressions_pass_and_agree_with_python(expr, t, frame):
    text, meaning = expr
    d = expressions.parse("v", text)
    if not d.is_expression:                  # a bare number: plain, passed through
        assert d.evaluate(t, frame) == text and float(text) > 0
        return
    try:
        want = meaning(t, frame)
    except OverflowError:                    # exp(exp(89 * 0.1) * 0.1)
        want = math.inf
    if not math.isfinite(want):              # refused, never written to the XML as inf
        with pytest.raises(ExpressionError):
            d.evaluate(t, frame)
        return
    assert d.evaluate(t, frame) == [pytest.approx(want, rel=1e-12, abs=1e-12)]


@settings(max_examples=100, deadline=None, derandomize=True, database=None)
@given(EXPRESSIONS, st.from_regex(r"[a-z_][a-z0-9_]{0,6}", fullmatch=True))
def test02c_any_other_name_is_refused_and_named(expr, name):
    text = expr[0]
    if name in expressions.VARIABLES or name in expressions.NAMES \
            or name in expressions.FUNCTIONS:
        return
    if keyword.iskeyword(name):   # "or", "if": syntax, not a name; refused all the same
        with pytest.raises(ExpressionError):
            expressions.parse("v", f"({text}) * {name} + t")
        return
    with pytest.raises(ExpressionError, match=f"'{name}' is not allowed"):
        expressions.parse("v", f"({text}) * {name} + t")


def test03_frames_and_patterns():
    assert frames.parse_frames("0:1:0.25") == [0.0, 0.25, 0.5, 0.75]
    with pytest.raises(frames.FramesError, match="no frame"):
        frames.parse_frames("1:1:0.5")
    assert frames.frame_path("a/shot_%04d.png", 7) == "a/shot_0007.png"
    assert frames.frame_path("f%d.exr", 12) == "f12.exr"
    assert frames.frame_path("run_%d/f_%03d.exr", 5) == "run_%d/f_005.exr"
    assert frames.check_pattern("one.png", 1) == "image"
    with pytest.raises(frames.FramesError, match="frame number"):
        frames.check_pattern("x.png", 2)
    # The whole plan is evaluated first: sqrt(-1) at the last frame is refused now.
    bad = expressions.parse("r", "sqrt(0.5 - t)")
    with pytest.raises(ExpressionError, match="frame 3"):
        frames.plan_frames(TIMES, [bad])


# ---- edits and reloads ------------------------------------------------------------------

def jit_kernels(history):
    return [k for k in history if k["type"] == dr.KernelType.JIT]


def assert_compiles_nothing_after_the_first(history):
    assert len(history) == len(TIMES)
    first = {k["hash"] for k in jit_kernels(history[0])}
    for i, frame in enumerate(history[1:], 1):
        kernels = jit_kernels(frame)
        assert kernels and {k["hash"] for k in kernels} <= first, i
        assert all(k["cache_hit"] for k in kernels), i


def test04_traversable_define_edited_in_place_others_reload(scene, tmp_path):
    dr.set_flag(dr.JitFlag.KernelHistory, True)
    history = []
    try:
        # The history of each frame (one pass each, serially: on_progress ends a frame).
        dr.kernel_history()
        r = mitsdf.render_frames(
            scene, str(tmp_path / "a_%02d.exr"), TIMES,
            {"beta": "0.05 + 0.2*t", "x": "0.3*frame - 0.4", "spp": "2"}, quiet=True,
            on_progress=lambda *_: history.append(dr.kernel_history()))
    finally:
        dr.set_flag(dr.JitFlag.KernelHistory, False)
    assert r.ok and r.rendered == [0, 1, 2, 3], r.failed
    assert r.edited == ["beta"]                      # x is inside a transform: reloaded
    # Every frame after the first reloads the scene (x changes) and compiles nothing: its
    # kernels are the first frame's (the disk cache aside, a hit means it was in memory).
    assert_compiles_nothing_after_the_first(history)
    # Each frame is the still of its values: the edit and the reload reached the render.
    for i, t in enumerate(TIMES):
        ref = still(scene, tmp_path / f"ref{i}.exr", beta=repr(0.05 + 0.2 * t),
                    x=repr(0.3 * i - 0.4))
        assert np.array_equal(exr(tmp_path / f"a_{i:02d}.exr"), ref), i
    assert np.abs(exr(tmp_path / "a_00.exr") - exr(tmp_path / "a_03.exr")).mean() > 1e-3


def test05_edit_only_animation_compiles_nothing_after_the_first(scene, tmp_path):
    history = []
    dr.set_flag(dr.JitFlag.KernelHistory, True)
    try:
        dr.kernel_history()
        r = mitsdf.render_frames(scene, str(tmp_path / "e_%d.exr"), TIMES,
                                 {"radius": "0.6 + 0.4*t"}, quiet=True,
                                 on_progress=lambda *_: history.append(dr.kernel_history()))
    finally:
        dr.set_flag(dr.JitFlag.KernelHistory, False)
    assert r.ok and r.edited == ["radius"], r.failed
    assert_compiles_nothing_after_the_first(history)
    ref = still(scene, tmp_path / "ref.exr", radius=repr(0.6 + 0.4 * 0.75))
    assert np.array_equal(exr(tmp_path / "e_3.exr"), ref)


def test05b_integer_define_reloads(scene, tmp_path):
    r = mitsdf.render_frames(scene, str(tmp_path / "b_%d.exr"), TIMES[:2],
                             {"radius": "0.6 + 0.4*t", "depth": "2 + frame"}, quiet=True)
    assert r.ok, r.failed
    assert r.edited == ["radius"]
    ref = still(scene, tmp_path / "ref.exr", radius="0.7", depth="3")
    assert np.array_equal(exr(tmp_path / "b_1.exr"), ref)


# ---- outputs ----------------------------------------------------------------------------

@pytest.mark.parametrize("ext", ["gif", "mp4"])
def test06_video_has_every_frame_and_the_first_frame(scene, tmp_path, ext):
    imageio = pytest.importorskip("imageio.v2")
    defines = {"beta": "0.05 + 0.4*t", "x": "-0.8 + 0.6*frame"}
    r = mitsdf.render_frames(scene, str(tmp_path / f"v.{ext}"), TIMES, defines, fps=12,
                             quiet=True)
    assert r.ok and r.outputs == [str(tmp_path / f"v.{ext}")], r.failed
    mitsdf.render_frames(scene, str(tmp_path / "p_%d.png"), TIMES, defines, quiet=True)
    pngs = [imageio.imread(tmp_path / f"p_{i}.png").astype(np.float32) for i in range(4)]
    video = [np.asarray(f, dtype=np.float32)[..., :3] for f in imageio.mimread(
        tmp_path / f"v.{ext}", **({"format": "FFMPEG"} if ext == "mp4" else {}))]
    assert len(video) == len(TIMES)
    assert video[0].shape == pngs[0].shape
    errors = [np.abs(video[0] - p).mean() for p in pngs]
    assert errors[0] < 8 and errors[0] < min(errors[1:]) / 2, errors   # lossy, but frame 0
    assert not [f for f in os.listdir(tmp_path) if ".part" in f]


def test07_interrupted_run_leaves_whole_frames_and_resume_renders_the_rest(scene, tmp_path,
                                                                           capsys):
    out = str(tmp_path / "r_%03d.exr")
    defines = {"beta": "0.05 + 0.2*t"}

    def stop_after_two(done, busy, in_flight):
        if done == 2:
            raise KeyboardInterrupt
    with pytest.raises(KeyboardInterrupt):
        mitsdf.render_frames(scene, out, TIMES, defines, quiet=True, on_progress=stop_after_two)
    assert sorted(os.listdir(tmp_path)) == ["ball.xml", "r_000.exr", "r_001.exr"]
    kept = exr(tmp_path / "r_001.exr")
    mtime = os.path.getmtime(tmp_path / "r_000.exr")
    r = mitsdf.render_frames(scene, out, TIMES, defines, quiet=True, resume=True)
    assert r.ok and r.skipped == [0, 1] and r.rendered == [2, 3]
    assert "2 of 4 frames complete on disk, rendering 2" in capsys.readouterr().err
    assert os.path.getmtime(tmp_path / "r_000.exr") == mtime
    assert np.array_equal(exr(tmp_path / "r_001.exr"), kept)
    full = mitsdf.render_frames(scene, str(tmp_path / "all_%03d.exr"), TIMES, defines,
                                quiet=True)
    for i in range(4):
        assert np.array_equal(exr(tmp_path / f"r_{i:03d}.exr"),
                              exr(tmp_path / f"all_{i:03d}.exr")), i
    assert full.outputs[-1].endswith("all_003.exr")
    again = mitsdf.render_frames(scene, out, TIMES, defines, quiet=True, resume=True)
    assert again.rendered == [] and again.skipped == [0, 1, 2, 3]


def test08_atomic_write_removes_its_temporary_file(tmp_path):
    target = tmp_path / "x.png"
    target.write_bytes(b"old")

    def fail(tmp):
        with open(tmp, "wb") as f:
            f.write(b"half")
        raise OSError("disk full")
    with pytest.raises(OSError):
        frames.write_atomically(str(target), fail)
    assert target.read_bytes() == b"old" and os.listdir(tmp_path) == ["x.png"]


def test09_a_failing_frame_is_reported_and_the_others_go_on(scene, tmp_path, capsys):
    # A negative radius is refused by sdf_sphere: frame 1 fails, 0 and 2 are written.
    r = mitsdf.render_frames(scene, str(tmp_path / "f_%d.exr"), TIMES[:3],
                             {"radius": "-1 if frame == 1 else 0.8"}, quiet=True)
    assert sorted(r.failed) == [1] and r.rendered == [0, 2]
    assert "radius" in r.failed[1]
    err = capsys.readouterr().err
    assert "frame 1 failed" in err and "radius" in err
    assert sorted(os.listdir(tmp_path)) == ["ball.xml", "f_0.exr", "f_2.exr"]


def test10_unnamed_integrator_parameter_is_edited_in_place(tmp_path):
    # The gallery's stage reads $fog_density in an integrator without an id (its scene-level
    # key is an address): edited through the integrator's own parameters.
    firework = os.path.join(os.path.dirname(__file__), "..", "scenes", "firework_t0.xml")
    defines = {"fog_density": "0.02*t", "width": "16", "height": "16"}
    r = mitsdf.render_frames(firework, str(tmp_path / "g_%d.exr"), [0.0, 1.0], defines, spp=1,
                             quiet=True)
    assert r.ok and r.edited == ["fog_density"], r.failed
    ref = mitsdf.render_frames(firework, str(tmp_path / "ref.exr"), [1.0],
                               dict(defines, fog_density="0.02"), spp=1, quiet=True)
    assert ref.ok
    assert np.array_equal(exr(tmp_path / "g_1.exr"), exr(tmp_path / "ref.exr"))
    assert np.abs(exr(tmp_path / "g_0.exr") - exr(tmp_path / "g_1.exr")).mean() > 1e-2


def test11_a_video_missing_a_frame_is_not_written(scene, tmp_path):
    pytest.importorskip("imageio")
    r = mitsdf.render_frames(scene, str(tmp_path / "v.gif"), TIMES[:3],
                             {"radius": "-1 if frame == 1 else 0.8"}, quiet=True)
    assert sorted(r.failed) == [1] and r.outputs == []
    assert os.listdir(tmp_path) == ["ball.xml"]              # no video, no temporary file
