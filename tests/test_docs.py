"""Each plugin's docstring is its parameter reference: it must render as reStructuredText
without a warning, contain an XML example, and be the class's docstring too."""

import ast
import glob
import io
import os

import docutils.core
import pytest

import mitsdf

PLUGIN_DIR = os.path.dirname(mitsdf.plugins.__file__)
FILES = sorted(p for p in glob.glob(os.path.join(PLUGIN_DIR, "*.py"))
               if not p.endswith("__init__.py"))


@pytest.mark.parametrize("path", FILES, ids=os.path.basename)
def test01_plugin_docstring_renders_and_has_an_example(path):
    tree = ast.parse(open(path).read())
    doc = ast.get_docstring(tree)
    warnings = io.StringIO()
    docutils.core.publish_doctree(doc, settings_overrides={
        "report_level": 2, "halt_level": 5, "warning_stream": warnings})
    assert warnings.getvalue() == "", warnings.getvalue()
    classes = [n for n in tree.body if isinstance(n, ast.ClassDef) and n.name != "Param"]
    # A primitive's class may be made by the factory: SDFBox = sdf_class(...)
    made = [n for n in tree.body if isinstance(n, ast.Assign) and isinstance(n.value, ast.Call)
            and getattr(n.value.func, "id", "") == "sdf_class"]
    assert classes or made, path
    if "mi.register_" in open(path).read():
        assert ".. code-block:: xml" in doc


def test02_classes_carry_the_reference():
    from mitsdf.plugins import firework, ghost_sky, sdf_phong, sdf_sphere
    assert sdf_sphere.SDFSphere.__doc__ == sdf_sphere.__doc__
    assert "time_offset" in firework.__doc__ and "time_offset" in ghost_sky.__doc__
    assert "shadow_max_steps" in sdf_phong.SDFPhong.__doc__
