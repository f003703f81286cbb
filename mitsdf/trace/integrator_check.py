"""Never silent about an integrator that cannot see SDF shapes.

Mitsuba 3.9.1's C++ integrators (``path``, ``direct``, ``aov``'s own channels, ...) intersect
through ``scene.ray_intersect``, which sees an SDF shape's carrier mesh only: one degenerate
face that is never hit. Such a scene renders as if its SDF shapes were not there. This module
says so:

- ``mitsdf render`` refuses the scene (``refusal``), naming the integrator and the shapes;
- from Python, ``mi.render`` warns once per scene. The hook: ``install`` (called when mitsdf
  registers its plugins) replaces ``mitsuba.render``, a Python function in 3.9.1, by a
  wrapper that checks the integrator the render will use and then calls the original with
  the same arguments. A C++ integrator's own ``render`` method called directly
  (``scene.integrator().render(scene, sensor)``) bypasses it: Mitsuba calls no Python code of
  an SDF shape during such a render, so nothing else could notice.

An ``aov`` integrator around mitsdf integrators renders their channels right (measured: the
image of a nested ``sdf_path`` matches ``sdf_path`` alone), but its own channels (``depth``,
``sh_normal``, ...) come from ``scene.ray_intersect`` and miss the SDF shapes: it counts as
mitsdf's only without channels of its own. ``sdf_phong``'s ``aovs`` parameter gives depth,
normals and step counts of SDF shapes.
"""

import functools
import re
import weakref

import mitsuba as mi

from mitsdf.shapes.shape_record import is_sdf_shape

MITSDF_INTEGRATORS = ("SDFPath", "SDFPhong")   # the class names in their to_string
# (id of the scene, id of the integrator) -> a weak reference to the scene's first SDF shape,
# for the scenes checked already: mi.Scene takes no weak reference, and an id is reused once
# its scene is gone, so an entry counts only while that shape lives.
_checked = {}


def _nested(integrator):
    """The class names of the integrators nested in an ``aov`` integrator (read from its
    description: Mitsuba 3.9.1 exposes them to Python in no other way)."""
    text = str(integrator)
    block = text.split("integrators = [", 1)[1] if "integrators = [" in text else ""
    return re.findall(r"^    (\w+)\[", block, flags=re.M)


def _own_channels(integrator, nested):
    """The ``aov`` integrator's own channels: those not prefixed by a nested integrator's."""
    names = list(integrator.aov_names())
    per_nested = 4     # R, G, B, A of each nested integrator's image, first in the list
    return names[per_nested * len(nested):]


def blind_part(integrator):
    """What of ``integrator`` (not None) cannot see SDF shapes (a phrase), or None where it
    can."""
    if type(integrator).__name__ in MITSDF_INTEGRATORS or hasattr(integrator, "settings"):
        return None
    name = integrator.class_name()
    if name == "AOVIntegrator":
        nested = _nested(integrator)
        blind = [n for n in nested if n not in MITSDF_INTEGRATORS]
        if blind:
            return f"the integrator nested in aov ({', '.join(blind)})"
        own = _own_channels(integrator, nested)
        if own:
            return (f"aov's own channels ({', '.join(own)}; use sdf_phong's aovs parameter "
                    "for depth and normals of SDF shapes)")
        return None
    return f"integrator {name}"


def shape_names(shapes):
    """How messages name ``shapes`` (SDF shapes, in the order given): by id, or, for a shape
    without one (an XML shape without ``id``), by plugin and index among the unnamed shapes
    of that plugin, e.g. ``sdf_sphere #0``. Named shapes first, sorted, then the unnamed."""
    named, unnamed, count = [], [], {}
    for s in shapes:
        if s.id():
            named.append(s.id())
            continue
        kind = getattr(getattr(s, "record", None), "kind", None) or s.class_name()
        unnamed.append(f"{kind} #{count.setdefault(kind, 0)}")
        count[kind] += 1
    return sorted(named) + unnamed


def refusal(scene, integrator=None):
    """The message refusing ``scene`` rendered by ``integrator`` (default: the scene's), or
    None where it can be rendered: it has no SDF shapes, or an integrator that sees them."""
    shapes = shape_names([s for s in scene.shapes() if is_sdf_shape(s)])
    if not shapes:
        return None
    integrator = scene.integrator() if integrator is None else integrator
    listed = ", ".join(shapes[:5]) + (f" and {len(shapes) - 5} more" if len(shapes) > 5 else "")
    if integrator is None:
        return (f"the scene has no integrator (Mitsuba renders none): for its SDF shapes "
                f"({listed}) give it sdf_path (what path does, physically based) or sdf_phong "
                "(the seed's look)")
    part = blind_part(integrator)
    if part is None:
        return None
    return (f"{part} cannot see SDF shapes ({listed}): Mitsuba's C++ integrators render them "
            "as if they were not there; use sdf_path (what path does, physically based) or "
            "sdf_phong (the seed's look); or bake the SDF shapes into meshes this "
            "integrator can see: mitsdf render --bake STEP (mitsdf.bake(scene, step) from "
            "Python)")


def warn_once(scene, integrator=None):
    """Log a warning the first time ``scene`` is rendered by an integrator blind to its SDF
    shapes (each scene and integrator checked once; scenes without SDF shapes each time,
    which costs a look at their shape list). Returns the message logged, or None."""
    key = (id(scene), id(integrator if integrator is not None else scene.integrator()))
    known = _checked.get(key)
    if known is not None and known() is not None:
        return
    first = next((s for s in scene.shapes() if is_sdf_shape(s)), None)
    if first is None:
        return
    for k in [k for k, ref in _checked.items() if ref() is None]:
        del _checked[k]
    _checked[key] = weakref.ref(first)
    message = refusal(scene, integrator)
    if message is not None:
        mi.Log(mi.LogLevel.Warn, f"mitsdf: {message}")
    return message


def install():
    """Wrap ``mitsuba.render`` (once) so that its first render of each scene is checked."""
    if getattr(mi.render, "_mitsdf_checked", False):
        return
    original = mi.render

    @functools.wraps(original)
    def render(scene, *args, **kwargs):
        integrator = kwargs.get("integrator", args[2] if len(args) > 2 else None)
        if isinstance(scene, mi.Scene):
            warn_once(scene, integrator)
        return original(scene, *args, **kwargs)

    render._mitsdf_checked = True
    mi.render = render
