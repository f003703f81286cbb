"""mitsdf.mesh: SDFs as data, out and in: triangle meshes, the bake, grids.

This room holds the mesher (``mitsdf.mesh.extract``: the world field of a scene's SDF shapes
evaluated with Dr.Jit near the surface only, marching cubes, vertices moved onto the zero set),
the mesh writers (``mitsdf.mesh.files``: binary PLY with per-vertex normals and uv, OBJ, binary
STL, written atomically) and the bake (``mitsdf.mesh.bake``: a scene whose SDF shapes are
meshes, for Mitsuba's own integrators), and grids in (``mitsdf.mesh.grids``: grids from
meshes and shapes, redistancing, resampling, the reconstruction's regularisers).
``mitsdf mesh`` and ``mitsdf render --bake`` (mitsdf/app/cli.py) are the command-line faces.

Imports: the rooms below (``platform``, ``shapes``, ``trace``), never the plugins nor the
integrators: a shape is meshed from its ``ShapeRecord`` alone.

    import mitsuba as mi; mi.set_variant("llvm_ad_rgb"); import mitsdf, mitsdf.mesh
    v, f = mitsdf.mesh.mesh(mi.load_file("scene.xml"), step=0.01)
    mitsdf.mesh.write("out.ply", v, f)
"""

from mitsdf.mesh.bake import bake
from mitsdf.mesh.extract import Field, field, mesh, uv
from mitsdf.mesh.files import FORMATS, write

__all__ = ["mesh", "uv", "field", "Field", "write", "FORMATS", "bake"]
