"""The mitsdf command line: PNG and EXR output, frames, defines, one-line errors."""

import os
import subprocess
import sys

import numpy as np
import pytest

import mitsuba as mi

ROOT = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))
SCENE = os.path.join(ROOT, "scenes", "firework_t0.xml")
SMALL = ["-D", "width=40", "-D", "height=24", "--spp", "2"]


def cli(*args):
    return subprocess.run([sys.executable, "-m", "mitsdf.cli", *args], capture_output=True,
                          text=True, timeout=300, cwd=ROOT)


def test01_png_and_exr(tmp_path):
    for ext in ("png", "exr"):
        out = tmp_path / f"out.{ext}"
        r = cli("render", SCENE, "-o", str(out), *SMALL)
        assert r.returncode == 0, r.stderr
        bmp = mi.Bitmap(str(out))
        assert (bmp.width(), bmp.height()) == (40, 24)
        assert np.isfinite(np.array(bmp, dtype=np.float32)).all()
    assert "[" in r.stderr and "1/1" in r.stderr            # the progress bar


def test02_frames_follow_time_and_passes_add_up(tmp_path):
    out = tmp_path / "f.exr"
    r = cli("render", SCENE, "-o", str(out), *SMALL, "--frames", "0:4:2", "--pass-samples", "960")
    assert r.returncode == 0, r.stderr
    a = np.array(mi.Bitmap(str(tmp_path / "f_0000.exr")))
    b = np.array(mi.Bitmap(str(tmp_path / "f_0001.exr")))
    assert not (tmp_path / "f_0002.exr").exists()
    assert np.abs(a - b).mean() > 1e-3                      # the sky moved
    # --time 2 renders the second frame's instant.
    r = cli("render", SCENE, "-o", str(tmp_path / "t.exr"), *SMALL, "--time", "2",
            "--pass-samples", "960")
    assert r.returncode == 0, r.stderr
    t = np.array(mi.Bitmap(str(tmp_path / "t.exr")))
    assert np.abs(t - b).mean() < 1e-6


@pytest.mark.parametrize("args,words", [
    (["render", "missing.xml", "-o", "x.png"], "no such file"),
    (["render", SCENE, "-o", "x.jpg"], ".png or .exr"),
    (["render", SCENE, "-o", "x.png", "--spp", "0"], "--spp"),
    (["render", SCENE, "-o", "x.png", "--frames", "1:0:1"], "--frames"),
    (["render", SCENE, "-o", "x.png", "--frames", "a:b"], "--frames"),
    (["render", SCENE, "-o", "x.png", "-D", "noequals"], "-D"),
    (["render", SCENE, "-o", "x.png", "-D", "nosuch=1"], "unused"),
    (["render", SCENE, "-o", "x.png", "--bogus"], "unrecognized"),
    (["render", SCENE], "-o"),
])
def test03_bad_arguments_one_line_and_nonzero(args, words):
    r = cli(*args)
    assert r.returncode != 0
    lines = r.stderr.strip().splitlines()
    assert len(lines) == 1 and lines[0].startswith("mitsdf: error:"), r.stderr
    assert words in lines[0]


def test04_bad_scene_names_file_line_and_parameter(tmp_path):
    bad = tmp_path / "bad.xml"
    bad.write_text('<scene version="3.0.0">\n<shape type="sdf_torus">\n'
                   '<float name="minor_radius" value="-1"/>\n</shape>\n</scene>\n')
    r = cli("render", str(bad), "-o", str(tmp_path / "x.png"))
    assert r.returncode != 0
    msg = r.stderr.strip()
    assert "bad.xml" in msg and "line 2" in msg and "sdf_torus" in msg and "minor_radius" in msg
    broken = tmp_path / "broken.xml"
    broken.write_text('<scene version="3.0.0">\n<shape type="sdf_torus">\n</scene>\n')
    r = cli("render", str(broken), "-o", str(tmp_path / "x.png"))
    assert r.returncode != 0 and "broken.xml:3" in r.stderr and "malformed XML" in r.stderr
