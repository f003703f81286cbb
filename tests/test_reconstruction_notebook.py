"""The reconstruction notebook ``docs/reconstruction.ipynb`` (issue 28, item 3): a superquadric
mesh rendered by Mitsuba's own ``path`` from 8 views, recovered from a sphere as an ``sdf_grid``
(``sdf_path`` with ``warp``, Adam on the grid's data, coarse to fine). The committed copy must
hold the outputs of a run at the notebook's default size, ending within 2% of the object's size
(Chamfer distance, in units of the longest side of the true mesh's bounding box) at 64^3; and
the notebook must run at a tiny size (16^3 only, 16x16 images, a few iterations) without error,
show its images, and move the Chamfer distance below the starting sphere's."""

import json
import os

import nbformat
from nbclient import NotebookClient

NOTEBOOK = os.path.join(os.path.dirname(__file__), os.pardir, "docs", "reconstruction.ipynb")
DEFAULT = "RES=48 SPP=4 GRIDS=16,32,64 ITERS=40,30,20 VIEWS=8"
TINY = {"MITSDF_RECON_RES": "16", "MITSDF_RECON_SPP": "2", "MITSDF_RECON_GRIDS": "16",
        "MITSDF_RECON_ITERS": "12", "MITSDF_RECON_VIEWS": "8"}
MARK = "RECON_RESULT"


def stdout(nb):
    return "".join(o.get("text", "") for c in nb.cells if c.cell_type == "code"
                   for o in c.get("outputs", []) if o.get("name") == "stdout")


def result(nb):
    lines = [ln for ln in stdout(nb).splitlines() if ln.startswith(MARK)]
    assert len(lines) == 1, f"expected one {MARK} line, got {lines}"
    return json.loads(lines[0][len(MARK):])


def images(nb):
    return sum("image/png" in o.get("data", {}) for c in nb.cells if c.cell_type == "code"
               for o in c.get("outputs", []))


def test_committed_notebook_has_outputs_of_the_default_size():
    nb = nbformat.read(NOTEBOOK, as_version=4)
    assert DEFAULT in stdout(nb)
    assert images(nb) >= 3                 # the targets, start/target/recovered, loss, meshes
    r = result(nb)
    assert r["grids"] == [16, 32, 64] and r["views"] >= 8, r
    assert [s["grid"] for s in r["stages"]] == [16, 32, 64], r
    assert r["final_chamfer"] < 0.02, r    # within 2% of the object's size at 64^3
    assert r["final_chamfer"] < 0.5 * r["start_chamfer"], r


def test_notebook_runs_at_a_tiny_size(monkeypatch):
    for k, v in TINY.items():
        monkeypatch.setenv(k, v)            # the kernel is a child process: it inherits them
    nb = nbformat.read(NOTEBOOK, as_version=4)
    for cell in nb.cells:
        if cell.cell_type == "code":
            cell.outputs = []
    NotebookClient(nb, kernel_name="python3", timeout=300,
                   resources={"metadata": {"path": os.path.dirname(NOTEBOOK)}}).execute()
    errors = [o for c in nb.cells if c.cell_type == "code" for o in c.outputs
              if o.get("output_type") == "error"]
    assert not errors, errors
    assert "RES=16 SPP=2 GRIDS=16 ITERS=12 VIEWS=8" in stdout(nb)
    assert images(nb) >= 3
    r = result(nb)
    assert [s["grid"] for s in r["stages"]] == [16], r
    # from the sphere towards the superquadric: a check that fails if the gradients do not
    # move the surface (e.g. warp off: interior derivatives alone) or move it the wrong way
    assert r["final_chamfer"] < 0.85 * r["start_chamfer"], r
