"""The reconstruction notebook ``docs/reconstruction.ipynb`` (issue 28, item 3): a superquadric
mesh rendered by Mitsuba's own ``path`` from 8 views, recovered from a sphere as an ``sdf_grid``
(``sdf_path`` with ``warp``, Adam on the grid's data, coarse to fine). The committed copy must
hold the outputs of a run at the notebook's default size, ending within 2% of the object's size
(Chamfer distance, in units of the longest side of the true mesh's bounding box) at 64^3; and
the notebook must run at a small size (16^3 only, 24x24 images, 8 spp, 20 iterations) without
error, show its images, and bring the Chamfer distance well below the starting sphere's."""

import os

import nbformat

from notebooks import images, result, run, stdout

NOTEBOOK = os.path.join(os.path.dirname(__file__), os.pardir, "docs", "reconstruction.ipynb")
DEFAULT = "RES=48 SPP=4 GRIDS=16,32,64 ITERS=40,30,20 VIEWS=8"
TINY = {"MITSDF_RECON_RES": "24", "MITSDF_RECON_SPP": "8", "MITSDF_RECON_GRIDS": "16",
        "MITSDF_RECON_ITERS": "20", "MITSDF_RECON_VIEWS": "8"}
MARK = "RECON_RESULT"


def test_committed_notebook_has_outputs_of_the_default_size():
    nb = nbformat.read(NOTEBOOK, as_version=4)
    assert DEFAULT in stdout(nb)
    assert images(nb) >= 3                 # the targets, start/target/recovered, loss, meshes
    r = result(nb, MARK)
    assert r["grids"] == [16, 32, 64] and r["views"] >= 8, r
    assert [s["grid"] for s in r["stages"]] == [16, 32, 64], r
    assert r["final_chamfer"] < 0.02, r    # within 2% of the object's size at 64^3
    assert r["final_chamfer"] < 0.5 * r["start_chamfer"], r


def test_notebook_runs_at_a_tiny_size(monkeypatch):
    nb = run(NOTEBOOK, TINY, monkeypatch)
    assert "RES=24 SPP=8 GRIDS=16 ITERS=20 VIEWS=8" in stdout(nb)
    assert images(nb) >= 3
    r = result(nb, MARK)
    assert [s["grid"] for s in r["stages"]] == [16], r
    # from the sphere towards the superquadric: a check that fails if the gradients do not
    # move the surface (warp off: interior derivatives alone) or move it the wrong way.
    # The run is not bit-reproducible (the gradients' atomic sums round differently from run to
    # run, and 20 Adam steps spread that), so the bound sits between two measured distributions,
    # start 0.0618: warp on 0.0291-0.0357 in 17 runs (mean 0.0325, sd 0.0016), warp off
    # 0.0421-0.0424 in 3. The size it replaces (16x16, 2 spp, 12 iterations) could not separate
    # them: on 0.0485-0.0526 in 10 runs (one in CI), off 0.0549; its bound 0.85x (0.0525) failed
    # in CI. Reproduce: `python -m mitsdf_studies.recon_spread --runs 17`.
    assert r["final_chamfer"] < 0.64 * r["start_chamfer"], r
