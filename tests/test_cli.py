"""The mitsdf command line: PNG and EXR output (AOVs and alpha included), frames, defines,
one-line errors (exit 2) before any render, the animation options' bad input included. In-process through ``main(argv)``, so no test pays for a
new interpreter and JIT; test05 alone runs the real entry point."""

import os
import subprocess
import sys

import numpy as np
import pytest

import mitsuba as mi

from mitsdf.app import cli
from mitsdf.frames import scene_file

ROOT = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))
SCENE = os.path.join(ROOT, "scenes", "firework_t0.xml")
SMALL = ["-D", "width=40", "-D", "height=24", "--spp", "2"]


def run(capsys, *args):
    """main(argv): (exit code, stdout, stderr)."""
    code = cli.main([str(a) for a in args])
    out, err = capsys.readouterr()
    return code, out, err


def one_line_error(err):
    lines = err.strip().splitlines()
    assert len(lines) == 1 and lines[0].startswith("mitsdf: error:"), err
    return lines[0]


def test01_png_and_exr(tmp_path, capsys):
    for ext in ("png", "exr"):
        out = tmp_path / f"out.{ext}"
        code, stdout, err = run(capsys, "render", SCENE, "-o", out, *SMALL)
        assert code == 0, err
        assert stdout.strip() == str(out)
        bmp = mi.Bitmap(str(out))
        assert (bmp.width(), bmp.height()) == (40, 24)
        assert np.isfinite(np.array(bmp, dtype=np.float32)).all()
    assert "[" in err and "1/1" in err                      # the progress bar


def test02_frames_follow_time_and_passes_add_up(tmp_path, capsys):
    out = tmp_path / "f_%04d.exr"
    code, _, err = run(capsys, "render", SCENE, "-o", out, *SMALL, "--frames", "0:4:2",
                       "--pass-samples", "960")
    assert code == 0, err
    a = np.array(mi.Bitmap(str(tmp_path / "f_0000.exr")))
    b = np.array(mi.Bitmap(str(tmp_path / "f_0001.exr")))
    assert not (tmp_path / "f_0002.exr").exists()
    assert np.abs(a - b).mean() > 1e-3                      # the sky moved
    # --time 2 renders the second frame's instant.
    code, _, err = run(capsys, "render", SCENE, "-o", tmp_path / "t.exr", *SMALL, "--time", "2",
                       "--pass-samples", "960")
    assert code == 0, err
    t = np.array(mi.Bitmap(str(tmp_path / "t.exr")))
    assert np.abs(t - b).mean() < 1e-6


@pytest.mark.parametrize("args,words", [
    (["render", "missing.xml", "-o", "x.png"], "no such file"),
    (["render", SCENE, "-o", "x.jpg"], ".png, .exr, .mp4 or .gif"),
    (["render", SCENE, "-o", "x.png", "--spp", "0"], "--spp"),
    (["render", SCENE, "-o", "x.png", "--frames", "1:0:1"], "--frames"),
    (["render", SCENE, "-o", "x.png", "--frames", "a:b"], "--frames"),
    (["render", SCENE, "-o", "x.png", "-D", "noequals"], "-D"),
    (["render", SCENE, "-o", "x.png", "-D", "nosuch=1"], "unused"),
    (["render", SCENE, "-o", "x.png", "--bogus"], "unrecognized"),
    (["render", SCENE], "-o"),
])
def test03_bad_arguments_one_line_and_nonzero(args, words, tmp_path, monkeypatch, capsys):
    monkeypatch.chdir(tmp_path)                             # x.png, were it written, lands here
    code, _, err = run(capsys, *args)
    assert code != 0
    assert words in one_line_error(err)
    assert not (tmp_path / "x.png").exists()


def test04_bad_scene_names_file_line_and_parameter(tmp_path, capsys):
    bad = tmp_path / "bad.xml"
    bad.write_text('<scene version="3.0.0">\n<shape type="sdf_torus">\n'
                   '<float name="minor_radius" value="-1"/>\n</shape>\n</scene>\n')
    code, _, err = run(capsys, "render", bad, "-o", tmp_path / "x.png")
    assert code != 0
    msg = one_line_error(err)
    assert "bad.xml" in msg and "line 2" in msg and "sdf_torus" in msg and "minor_radius" in msg
    broken = tmp_path / "broken.xml"
    broken.write_text('<scene version="3.0.0">\n<shape type="sdf_torus">\n</scene>\n')
    code, _, err = run(capsys, "render", broken, "-o", tmp_path / "x.png")
    assert code != 0
    msg = one_line_error(err)
    assert "broken.xml:3" in msg and "malformed XML" in msg


def test05_entry_point_exits_nonzero_with_one_line(tmp_path):
    """The one subprocess: ``python -m mitsdf.app.cli`` turns main's code into the exit status."""
    r = subprocess.run([sys.executable, "-m", "mitsdf.app.cli", "render", SCENE, "-o",
                        str(tmp_path / "x.jpg")], capture_output=True, text=True, timeout=300,
                       cwd=ROOT)
    assert r.returncode == 2
    assert ".png, .exr, .mp4 or .gif" in one_line_error(r.stderr)


def unwritable(tmp_path):
    """A folder this process cannot write to: a read-only one, or /sys for root (whom the
    permission bits do not stop)."""
    ro = tmp_path / "ro"
    ro.mkdir()
    ro.chmod(0o555)
    if os.access(ro, os.W_OK):
        if not os.path.isdir("/sys"):
            pytest.skip("no folder that is read-only for this user")
        return "/sys"
    return str(ro)


def unwritable_output(where, tmp_path):
    if where == "missing folder":
        return str(tmp_path / "nowhere" / "x.exr")
    if where == "a folder":
        (tmp_path / "x.exr").mkdir()
        return str(tmp_path / "x.exr")
    return os.path.join(unwritable(tmp_path), "x.exr")


@pytest.mark.parametrize("where", ["missing folder", "a folder", "read-only folder"])
def test06_unwritable_output_refused_before_loading(where, tmp_path, monkeypatch, capsys):
    out = unwritable_output(where, tmp_path)

    def no_load(*_):
        raise AssertionError("the scene was loaded")
    monkeypatch.setattr(scene_file, "load_scene", no_load)
    code, _, err = run(capsys, "render", SCENE, "-o", out, *SMALL, "--frames", "0:4:2")
    assert code == 2
    msg = one_line_error(err)
    assert "cannot write output" in msg and out in msg


def aov_scene(tmp_path, integrator, pixel_format="rgb"):
    """A unit sphere seen head-on from 4 units: depth 3 at the centre, nothing at the corners."""
    path = tmp_path / "aov.xml"
    path.write_text(f'''<scene version="3.0.0">
    <integrator type="sdf_phong">{integrator}</integrator>
    <sensor type="perspective">
        <float name="fov" value="40"/>
        <transform name="to_world"><lookat origin="0, 0, -4" target="0, 0, 0" up="0, 1, 0"/>
        </transform>
        <sampler type="independent"><integer name="sample_count" value="2"/></sampler>
        <film type="hdrfilm"><integer name="width" value="24"/><integer name="height" value="16"/>
            <string name="pixel_format" value="{pixel_format}"/><rfilter type="box"/></film>
    </sensor>
    <shape type="sdf_sphere"/>
    <emitter type="directional"><vector name="direction" value="0, 0, 1"/></emitter>
</scene>
''')
    return path


def channels(path):
    bmp = mi.Bitmap(str(path))
    names = [field.name for field in bmp.struct_()]
    return names, np.array(bmp, dtype=np.float32)


def test07_exr_keeps_the_integrator_aovs(tmp_path, capsys):
    scene = aov_scene(tmp_path, '<string name="aovs" value="depth,normal,steps"/>')
    out = tmp_path / "aov.exr"
    code, _, err = run(capsys, "render", scene, "-o", out, "--quiet")
    assert code == 0, err
    names, img = channels(out)
    assert sorted(names) == sorted(["R", "G", "B", "depth.T", "normal.X", "normal.Y",
                                    "normal.Z", "steps.N"]), names
    assert img.shape == (16, 24, 8) and np.isfinite(img).all()
    depth = img[:, :, names.index("depth.T")]
    assert 2.99 < depth[7:9, 11:13].min() and depth[7:9, 11:13].max() < 3.05   # 4 - radius 1
    assert depth[0, 0] == 0                                  # a corner ray misses the sphere
    normal_z = img[7:9, 11:13, names.index("normal.Z")]
    assert np.allclose(normal_z, -1, atol=0.02)              # facing the camera
    assert img[7:9, 11:13, names.index("steps.N")].min() >= 0


def test08_exr_keeps_the_alpha_of_an_rgba_film(tmp_path, capsys):
    scene = aov_scene(tmp_path, "", pixel_format="rgba")
    out = tmp_path / "rgba.exr"
    code, _, err = run(capsys, "render", scene, "-o", out, "--quiet")
    assert code == 0, err
    names, img = channels(out)
    assert sorted(names) == ["A", "B", "G", "R"], names
    assert img.shape == (16, 24, 4) and np.isfinite(img).all()
    alpha = img[:, :, names.index("A")]
    assert alpha.min() >= 0 and alpha.max() <= 1 and alpha[7:9, 11:13].min() == 1


def test09_sdf_shape_in_a_shapegroup_is_refused(tmp_path, capsys):
    # Instances of an SDF shape would render nothing (Python cannot see a group's shapes).
    path = tmp_path / "group.xml"
    path.write_text('<scene version="3.0.0"><shape type="shapegroup" id="g">'
                    '<shape type="sdf_sphere"/></shape>'
                    '<shape type="instance"><ref id="g"/></shape></scene>')
    assert cli.main(["render", str(path), "-o", str(tmp_path / "x.png"), "--quiet"]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and "sdf_sphere inside shapegroup 'g'" in err[0]
    assert not (tmp_path / "x.png").exists()


def test10_mono_variant_writes_png_and_exr(tmp_path):
    # A subprocess: the CLI switches the process's variant.
    scene = os.path.join(os.path.dirname(__file__), "..", "scenes", "sphere_on_plane.xml")
    for out in ("m.png", "m.exr"):
        r = subprocess.run([sys.executable, "-m", "mitsdf.app.cli", "render", scene, "-o",
                            str(tmp_path / out), "--variant", "llvm_ad_mono", "--spp", "1",
                            "--quiet", "-D", "width=32", "-D", "height=18"],
                           capture_output=True, text=True, timeout=300)
        assert r.returncode == 0, r.stderr
        img = np.array(mi.Bitmap(str(tmp_path / out)))
        assert img.shape[:2] == (18, 32) and np.isfinite(img).all() and img.max() > 0


def test11_quality_presets(tmp_path, capsys):
    scene = os.path.join(os.path.dirname(__file__), "..", "scenes", "sphere_on_plane.xml")
    images = {}
    for q in ("draft", "final"):
        out = str(tmp_path / f"{q}.exr")
        assert cli.main(["render", scene, "-o", out, "--spp", "1", "--quiet", "--quality", q,
                         "-D", "width=48", "-D", "height=27"]) == 0
        images[q] = np.array(mi.Bitmap(out))
    # Draft differs (looser tolerance, no polish) but stays close to final.
    diff = np.abs(images["draft"] - images["final"])
    assert 0 < diff.mean() < 0.02
    assert cli.main(["render", scene, "-o", str(tmp_path / "x.png"), "--quality", "fast"]) == 2
    path = tmp_path / "native.xml"
    # A native sphere: with an SDF shape, path is refused at load (test_integrator_check.py).
    path.write_text('<scene version="3.0.0"><integrator type="path"/><shape type="sphere"/>'
                    '</scene>')
    assert cli.main(["render", str(path), "-o", str(tmp_path / "y.png"), "--quiet",
                     "--quality", "draft"]) == 2
    assert "needs a mitsdf integrator" in capsys.readouterr().err


def closed_port():
    """A loopback port nothing listens on (bound, then let go)."""
    import socket
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


@pytest.mark.parametrize("args,words", [
    (["-D", "beta=0.5*sinn(t)"], "function 'sinn' is not allowed"),
    (["-D", "beta=__import__('os').system('true')"], "not allowed"),
    (["--frames", "0:4:2", "-D", "look_y=frame*y"], "name 'y' is not allowed"),
    (["--frames", "2:2:1"], "gives no frame"),
    (["--frames", "0:1:0"], "STEP > 0"),
    (["--workers", "0"], "--workers must be >= 1"),
    (["--frames", "0:4:2", "-o", "x.png"], "need a frame number in the output name"),
    (["--frames", "0:4:2", "-D", "spp=1 + t/4"], "wants an integer"),
    (["--frames", "0:4:2", "-D", "look_y=sqrt(1 - t)"], "at frame 1"),
    (["--workers", "2", "--cluster", "127.0.0.1:1"], "not both"),
])
def test12_animation_bad_input_one_line_exit_2_before_rendering(args, words, tmp_path,
                                                                monkeypatch, capsys):
    from mitsdf.frames import render

    def no_render(*_):
        raise AssertionError("a frame was rendered")
    monkeypatch.setattr(render, "render_batch", no_render)
    monkeypatch.chdir(tmp_path)
    code, _, err = run(capsys, "render", SCENE, "-o", "x_%d.png", *SMALL, *args)
    assert code == 2, err
    assert words in one_line_error(err)
    assert os.listdir(tmp_path) == []


def test13_unreachable_cluster_refused_after_the_timeout(tmp_path, capsys):
    pytest.importorskip("ray")
    address = f"127.0.0.1:{closed_port()}"
    code, _, err = run(capsys, "render", SCENE, "-o", tmp_path / "x.png", *SMALL, "--cluster",
                       address, "--connect-timeout", "1")
    assert code == 2
    msg = one_line_error(err)
    assert f"no Ray cluster at {address}" in msg and "within 1 s" in msg
    assert os.listdir(tmp_path) == []


@pytest.mark.parametrize("missing,output", [("imageio", "x.mp4"), ("imageio_ffmpeg", "x.mp4"),
                                            ("imageio", "x.gif")])
def test14_video_without_the_video_extra(missing, output, tmp_path, monkeypatch, capsys):
    monkeypatch.setitem(sys.modules, missing, None)         # import raises ImportError
    code, _, err = run(capsys, "render", SCENE, "-o", tmp_path / output, *SMALL, "--frames",
                       "0:4:2")
    assert code == 2
    msg = one_line_error(err)
    assert "needs the video extra" in msg and "pip install 'mitsdf[video]'" in msg
    assert os.listdir(tmp_path) == []


def test15_workers_without_ray_say_how_to_install(tmp_path, monkeypatch, capsys):
    monkeypatch.setitem(sys.modules, "ray", None)
    code, _, err = run(capsys, "render", SCENE, "-o", tmp_path / "x.png", *SMALL, "--workers",
                       "2")
    assert code == 2
    assert "pip install 'mitsdf[cluster]'" in one_line_error(err)


def test16_expressions_animate_and_resume_from_the_command_line(tmp_path, capsys):
    out = tmp_path / "shot_%03d.png"
    args = ["render", SCENE, "-o", out, *SMALL, "--frames", "0:1:0.25", "--quiet",
            "-D", "look_y=0.2 + 0.3*sin(2*pi*t)", "-D", "spp=1 + frame"]
    code, stdout, err = run(capsys, *args)
    assert code == 0, err
    assert stdout.split() == [str(tmp_path / f"shot_{i:03d}.png") for i in range(4)]
    first = np.array(mi.Bitmap(str(tmp_path / "shot_000.png")))
    assert np.abs(first.astype(float) - np.array(mi.Bitmap(str(tmp_path / "shot_001.png")))
                  ).mean() > 0.5                          # the camera moved
    os.remove(tmp_path / "shot_002.png")
    code, stdout, err = run(capsys, *args, "--resume")
    assert code == 0, err
    assert "3 of 4 frames complete on disk, rendering 1" in err
    assert len(stdout.split()) == 4
