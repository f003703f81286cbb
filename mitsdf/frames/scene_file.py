"""Loading a scene file for the command line: XML checked first, so malformed input is
reported with its file and line, and -D defines filled in as Mitsuba's own CLI does; a scene
whose integrator cannot see its SDF shapes is refused (``mitsdf.trace.integrator_check``)."""

import os
import xml.etree.ElementTree as ET

import mitsuba as mi


class SceneFileError(Exception):
    pass


def load_scene(path, defines, bake=None, bake_box=None):
    """The loaded scene, refused where its integrator cannot see its SDF shapes; with
    ``bake`` (a grid step), its SDF shapes replaced by meshes first (``mitsdf.bake``; an
    unbounded one baked inside ``bake_box`` = (lo, hi))."""
    if not os.path.isfile(path):
        raise SceneFileError(f"{path}: no such file")
    try:
        tree = ET.parse(path)
    except ET.ParseError as e:
        line, col = e.position
        raise SceneFileError(f"{path}:{line}:{col}: malformed XML ({e.msg if hasattr(e, 'msg') else e})") from None
    refuse_instanced_sdf(tree.getroot(), path)
    try:
        scene = mi.load_file(path, **defines)
    except Exception as e:
        raise SceneFileError(summarise_error(e)) from None
    if bake is not None:
        from mitsdf.mesh.bake import bake as bake_scene
        try:
            scene = bake_scene(scene, bake, box=bake_box)
        except ValueError as e:
            hint = " (from the command line: --bake-box)" if "box=(lo, hi)" in str(e) else ""
            raise SceneFileError(f"{path}: {e}{hint}") from None
    from mitsdf.trace import integrator_check  # after the variant is set (it reads its types)
    refusal = integrator_check.refusal(scene)
    if refusal is not None:   # Mitsuba's own integrators would render the SDF shapes as absent
        raise SceneFileError(f"{path}: {refusal}")
    return scene


def refuse_instanced_sdf(root, path):
    """SDF shapes are traced by mitsdf's query, which cannot see inside a shapegroup (Mitsuba
    3.9.1 gives Python no access to a group's shapes): instances of one would render nothing.
    Includes are not followed; ``mitsdf.ray_intersect`` warns about what this misses."""
    for group in root.iter("shape"):
        if group.get("type") != "shapegroup":
            continue
        for shape in group.iter("shape"):
            if (shape.get("type") or "").startswith("sdf_"):
                raise SceneFileError(
                    f"{path}: {shape.get('type')} inside shapegroup '{group.get('id', '')}' is "
                    "not supported: mitsdf cannot trace instanced SDF shapes; place each "
                    "instance as its own SDF shape with a to_world")


def summarise_error(error):
    """One line from a Mitsuba error: its location line and, where a Python plugin raised, the
    exception at the end of the nested traceback."""
    lines = [ln.strip() for ln in str(error).splitlines() if ln.strip()]
    if not lines:
        return type(error).__name__
    first = lines[0].replace(": Traceback (most recent call last):", "")
    if len(lines) <= 3:
        return " ".join([first] + lines[1:])
    return f"{first}: {lines[-1]}"
