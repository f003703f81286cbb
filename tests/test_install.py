"""The package installs as a library: a non-editable install works from another working
directory, and a copy of the checkout loads its own plugins, never another tree's."""

import os
import shutil
import subprocess
import sys

ROOT = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))
SCENE = os.path.join(ROOT, "scenes", "sphere_on_plane.xml")
PROBE = ("import mitsuba as mi; mi.set_variant('llvm_ad_rgb'); import mitsdf, mitsdf.plugins; "
         "print(mitsdf.__file__); print(mitsdf.plugins.__file__)")


def run(args, cwd, pythonpath=None):
    env = dict(os.environ)
    env.pop("PYTHONPATH", None)
    if pythonpath:
        env["PYTHONPATH"] = pythonpath
    r = subprocess.run([sys.executable] + args, cwd=cwd, env=env, capture_output=True,
                       text=True, timeout=300)
    assert r.returncode == 0, r.stderr[-2000:]
    return r.stdout.split()


def test01_non_editable_install_renders_from_elsewhere(tmp_path):
    source, target, work = tmp_path / "source", tmp_path / "site", tmp_path / "work"
    work.mkdir()
    # Built from a copy, so that setuptools' build/ folder never lands in the checkout (stale
    # files there would leak into later wheels).
    for name in ("pyproject.toml", "README.md"):
        shutil.copy(os.path.join(ROOT, name), source / name if source.exists()
                    else (source.mkdir() or source / name))
    for name in ("mitsdf", "plugins", "mitsdf_studies"):
        shutil.copytree(os.path.join(ROOT, name), source / name,
                        ignore=shutil.ignore_patterns("__pycache__"))
    # A regular (non-editable) build and install; the dependencies are this environment's.
    run(["-m", "pip", "install", "-q", "--no-deps", "--disable-pip-version-check",
         "--target", str(target), str(source)], cwd=tmp_path)
    init, plugins = run(["-c", PROBE], cwd=work, pythonpath=str(target))
    assert init.startswith(str(target)) and plugins.startswith(str(target))
    run(["-m", "mitsdf.app.cli", "render", SCENE, "-o", "out.png", "--spp", "1", "--quiet",
         "-D", "width=32", "-D", "height=24"], cwd=work, pythonpath=str(target))
    assert (work / "out.png").stat().st_size > 0


def test02_a_copy_of_the_checkout_loads_its_own_plugins(tmp_path):
    copy = tmp_path / "copy"
    for name in ("mitsdf", "plugins"):
        shutil.copytree(os.path.join(ROOT, name), copy / name,
                        ignore=shutil.ignore_patterns("__pycache__"))
    init, plugins = run(["-c", PROBE], cwd=copy)
    assert init.startswith(str(copy)) and plugins.startswith(str(copy / "plugins"))
