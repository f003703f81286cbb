"""What the notebook tests share: a notebook's stdout, its one result line, its images, and a
run from scratch at a size set by environment variables (the kernel is a child process: it
inherits them)."""

import json
import os

import nbformat
from nbclient import NotebookClient


def stdout(nb):
    return "".join(o.get("text", "") for c in nb.cells if c.cell_type == "code"
                   for o in c.get("outputs", []) if o.get("name") == "stdout")


def result(nb, mark):
    """The JSON after ``mark`` on the notebook's one line that starts with it."""
    lines = [ln for ln in stdout(nb).splitlines() if ln.startswith(mark)]
    assert len(lines) == 1, f"expected one {mark} line, got {lines}"
    return json.loads(lines[0][len(mark):])


def images(nb):
    return sum("image/png" in o.get("data", {}) for c in nb.cells if c.cell_type == "code"
               for o in c.get("outputs", []))


def run(path, env, monkeypatch, timeout=300):
    """The notebook at ``path`` executed from empty outputs with ``env`` set; asserts that no
    cell raised."""
    for k, v in env.items():
        monkeypatch.setenv(k, v)
    nb = nbformat.read(path, as_version=4)
    for cell in nb.cells:
        if cell.cell_type == "code":
            cell.outputs = []
    NotebookClient(nb, kernel_name="python3", timeout=timeout,
                   resources={"metadata": {"path": os.path.dirname(path)}}).execute()
    errors = [o for c in nb.cells if c.cell_type == "code" for o in c.outputs
              if o.get("output_type") == "error"]
    assert not errors, errors
    return nb
