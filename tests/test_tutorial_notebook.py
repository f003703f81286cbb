"""The tutorial notebook ``docs/tutorial_user_sdf.ipynb`` (issue 18): executed with nbclient
(kernel ``python3``: the kernel spec that ipykernel installs into the environment, run with
this interpreter) at a tiny size set through its environment variables; it must run without
error, show its renders, and move the radius it recovers towards the target. The committed
copy must hold the outputs of a run at the notebook's default size."""

import os

import nbformat
import pytest

from notebooks import images, result, run, stdout

NOTEBOOK = os.path.join(os.path.dirname(__file__), os.pardir, "docs", "tutorial_user_sdf.ipynb")
TINY = {"MITSDF_TUTORIAL_RES": "16", "MITSDF_TUTORIAL_SPP": "2",
        "MITSDF_TUTORIAL_ITERATIONS": "8"}
MARK = "TUTORIAL_RESULT"


def test_committed_notebook_has_outputs_of_the_default_size():
    nb = nbformat.read(NOTEBOOK, as_version=4)
    assert "RES=48 SPP=4 ITERATIONS=30" in stdout(nb)
    assert images(nb) >= 4
    r = result(nb, MARK)
    assert abs(r["final"] - r["target"]) < 0.05 * r["target"], r


def test_notebook_runs_at_a_tiny_size(monkeypatch):
    nb = run(NOTEBOOK, TINY, monkeypatch)
    assert "RES=16 SPP=2 ITERATIONS=8" in stdout(nb)
    assert images(nb) >= 4                 # the render, start/target, loss plot, result
    r = result(nb, MARK)
    gap0, gap = abs(r["start"] - r["target"]), abs(r["final"] - r["target"])
    # 8 Adam steps of at most ~0.01 from 0.12 towards 0.22: at least a fifth of the way,
    # and not past the target by more than the start was short of it
    assert gap < 0.8 * gap0, r
    assert r["last_loss"] < r["first_loss"], r
