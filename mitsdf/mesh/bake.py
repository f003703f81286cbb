"""``mitsdf.bake(scene, step)``: the scene with every SDF shape replaced by its triangle mesh,
so that Mitsuba's own integrators (``path``, ``direct``, ``aov``, ``volpath``,
``prb_projective``) render it (issue 27, its second part).

Each SDF shape becomes a ``mi.Mesh`` of the same id: ``mitsdf.mesh.mesh(shape, step,
normals=True)`` in world space (its ``to_world`` already applied), per-vertex normals from the
field's gradient (smooth shading), uv from the shape's parameterisation where it has one
(``mitsdf.mesh.uv``: textures read it), and the SDF shape's own BSDF object (not a copy: a
parameter edited through one scene's ``mi.traverse`` is edited in both). Everything else is
the very objects of the scene, handed to ``mi.load_dict``: the integrator, the sensors (with
their films and samplers), the native shapes (with their area emitters and media) and the
emitters not attached to a shape (environment, point, directional lights).

What a bake loses: the exact surface. The mesh's vertices lie on the zero set (within 1e-4
step) and on its creases (dual contouring), but its flat triangles cut inside a curved
surface between them (up to about step^2 / (3 R) on a sphere of radius R, measured at the
triangles' centroids; a curved crease by a few hundredths of a step, docs/bench/meshes.md);
a hit, a shadow or a normal on the mesh carries that error; a triangle across a uv seam
interpolates uv across the whole range. Derivatives with respect to the SDF
shape's parameters are gone too (the mesh is a constant; ``prb_projective`` differentiates
its vertices, not the field).

An unbounded SDF shape (``sdf_plane``, an infinite repetition) has no finite mesh: it is
refused, naming the shape, unless ``box`` = (lo, hi) (world) is given, which bakes the part
of those shapes inside the box (a closed solid cut to it).
"""

import math

import mitsuba as mi
import numpy as np

from mitsdf.mesh.extract import mesh as extract_mesh, uv as extract_uv
from mitsdf.shapes.shape_record import is_sdf_shape


def _name(shape):
    return f"{shape.record.kind} '{shape.id()}'"


def _unbounded(shape):
    return shape.record.bound[0] != "box"


def baked_mesh(shape, step, box=None):
    """The ``mi.Mesh`` of one SDF shape: world-space triangles at ``step``, per-vertex normals
    from the field's gradient, uv where the shape has a parameterisation, the shape's own
    BSDF, the shape's id."""
    kwargs = {"box": box} if box is not None and _unbounded(shape) else {}
    v, f, n = extract_mesh(shape, step=step, normals=True, **kwargs)
    uv = extract_uv(shape, v, **kwargs)
    props = mi.Properties()
    if shape.bsdf() is not None:
        props["bsdf"] = shape.bsdf()
    m = mi.Mesh(shape.id(), len(v), len(f), props, has_vertex_normals=True,
                has_vertex_texcoords=uv is not None)
    m.set_id(shape.id())
    params = mi.traverse(m)
    params["vertex_positions"] = mi.Float(np.ascontiguousarray(v, np.float32).ravel())
    params["vertex_normals"] = mi.Float(np.ascontiguousarray(n, np.float32).ravel())
    params["faces"] = mi.UInt32(np.ascontiguousarray(f, np.uint32).ravel())
    if uv is not None:
        params["vertex_texcoords"] = mi.Float(np.ascontiguousarray(uv, np.float32).ravel())
    params.update()
    return m


def bake(scene, step, box=None):
    """A new scene: ``scene`` with each SDF shape replaced by its mesh at grid ``step`` (world
    units), with the same BSDF object; every other object of ``scene`` kept as it is.

    ``box`` = (lo, hi): the region an unbounded SDF shape (``sdf_plane``) is baked in; without
    it such a shape is refused. Raises ValueError naming mitsdf.bake and the shape."""
    if not isinstance(scene, mi.Scene):
        raise ValueError(f"mitsdf.bake: not a scene: {type(scene).__name__}")
    if not (isinstance(step, (int, float)) and not isinstance(step, bool)
            and math.isfinite(step) and step > 0):
        raise ValueError(f"mitsdf.bake: step must be a finite number > 0 (got {step!r})")
    from mitsdf.trace.query import sdf_shapes
    sdf = sdf_shapes(scene)
    if box is None:
        unbounded = [s for s in sdf if _unbounded(s)]
        if unbounded:
            names = ", ".join(_name(s) for s in unbounded)
            raise ValueError(
                f"mitsdf.bake: {names} is unbounded and has no finite mesh: bake the part "
                "inside a box (mitsdf.bake(scene, step, box=(lo, hi))), or make it a bounded "
                "shape (an sdf_box, a native rectangle)")
    native = [s for s in scene.shapes() if not is_sdf_shape(s)]
    attached = [s.emitter() for s in native if s.emitter() is not None]
    free = [e for e in scene.emitters() if not any(e is a for a in attached)]
    # mi.load_dict gives an object passed as a value the id of its key: each object is keyed
    # by its own id, a new key only where it has none, and the ids are put back afterwards
    # (the objects are shared with ``scene``, whose ids must not change).
    d = {"type": "scene"}
    ids = []

    def put(obj, fallback):
        ids.append((obj, obj.id()))
        key = obj.id()
        if not key or key in d:
            key = fallback
            while key in d:
                key += "_"
        d[key] = obj

    if scene.integrator() is not None:
        put(scene.integrator(), "integrator")
    for i, sensor in enumerate(scene.sensors()):
        put(sensor, f"sensor_{i}")
    for i, emitter in enumerate(free):
        put(emitter, f"emitter_{i}")
    for i, shape in enumerate(native):
        put(shape, f"shape_{i}")
    for i, shape in enumerate(sdf):
        try:
            put(baked_mesh(shape, step, box), f"baked_{i}")
        except ValueError as e:
            raise ValueError(f"mitsdf.bake: {_name(shape)}: {e}") from None
    try:
        return mi.load_dict(d)
    finally:
        for obj, oid in ids:
            obj.set_id(oid)
