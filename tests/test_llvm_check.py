"""import mitsdf with an unusable LLVM explains the fix instead of aborting."""

import glob
import os
import subprocess
import sys

import pytest

SCRIPT = "import mitsuba as mi; mi.set_variant('llvm_ad_rgb'); import mitsdf"


def run(env_extra):
    env = dict(os.environ, **env_extra)
    return subprocess.run([sys.executable, "-c", SCRIPT], env=env, capture_output=True,
                          text=True, timeout=120)


@pytest.mark.skipif(not glob.glob("/usr/lib/x86_64-linux-gnu/libLLVM-15.so*"),
                    reason="needs Debian's LLVM 15 to reproduce the bad case")
def test01_llvm15_gives_a_clear_message():
    lib = sorted(glob.glob("/usr/lib/x86_64-linux-gnu/libLLVM-15.so*"))[0]
    r = run({"DRJIT_LIBLLVM_PATH": lib})
    assert r.returncode != 0
    assert "LLVM 15" in r.stderr and "libllvm19" in r.stderr, r.stderr
    assert "Cannot select" not in r.stderr.split("mitsdf:")[0]   # no LLVM abort before it


def test02_the_default_llvm_works():
    r = run({})
    assert r.returncode == 0, r.stderr
