"""The tracer's settings as an integrator's XML properties: their names, their rows in the
integrators' parameter tables, and their reading (refusals name the plugin and the property)."""

from dataclasses import fields

from mitsdf.platform.props import fail, read_string
from mitsdf.trace.tracer import SettingError, TracerSettings

TRACER_PROPERTIES = ["quality"] + [f.name for f in fields(TracerSettings)]

# Their rows in the integrators' RST parameter tables (columns of 25, 7 and 59 characters).
TRACER_TABLE_ROWS = """``quality``               string  tracer preset: "draft", "preview" or "final" ("final");
                                  the settings below, where given, override it
``max_steps``             integer sphere-tracing step cap per ray and shape (1024)
``epsilon``               float   relative hit tolerance (1e-4)
``relaxation``            float   over-relaxation factor in [1, 2) (1)
``newton_steps``          integer Newton polishing iterations after a hit (2)
``epsilon_mode``          string  "relative" (tolerance epsilon t) or "absolute" (epsilon)
``lipschitz_scale``       float   multiplies the Lipschitz bound, > 0; below 1 is unsafe (1)
``normals``               string  "ad" (exact gradient) or "fd" (central differences)
``fd_step``               float   finite-difference step for ``normals`` "fd", > 0 (1e-4)
``relaxation_fallback``   boolean undo a relaxed step that may have skipped a surface (true)
``closed_form``           boolean intersect the undistorted sphere, box, ellipsoid and plane
                                  in closed form, and take the undistorted sphere's soft
                                  shadow in closed form; false sphere-traces and marches
                                  them too (true)
``warp_points``           integer with ``warp``: quadrature points of the warp field per ray
                                  and shape, >= 1 (16)
``warp_refine``           integer with ``warp``: Newton steps moving each point to its
                                  cell's closest approach to the surface, >= 0 (1)
``warp_epsilon``          float   with ``warp``: the primary rays' field's regulariser
                                  (world units), > 0: smaller is less biased, noisier (1e-2)
``warp_shadow_epsilon``   float   with ``warp``: the same for the shadow edges' field (3e-3)
``warp_grid``             float   with ``warp``: 0 evaluates the primary rays' field at every
                                  sample; > 0 at the nodes of a film grid of this spacing
                                  (pixels), interpolated: cheaper, biased by about g times a
                                  few percent (0)
"""


def read_tracer_settings(props, plugin):
    """The integrator's tracer settings: the ``quality`` preset ("final" unless given), then
    every field of ``TracerSettings`` given as a property of the same name."""
    values = {}
    for f in fields(TracerSettings):
        if f.name not in props:
            continue
        value = props.get(f.name)
        if isinstance(f.default, bool):
            ok = isinstance(value, bool)
        elif isinstance(f.default, int):
            ok = isinstance(value, int) and not isinstance(value, bool)
        elif isinstance(f.default, float):
            ok = isinstance(value, (int, float)) and not isinstance(value, bool)
            value = float(value) if ok else value
        else:
            ok = isinstance(value, str)
        if not ok:
            fail(plugin, f.name, f"must be of type {type(f.default).__name__} (got {value!r})")
        values[f.name] = value
    try:
        return TracerSettings.preset(read_string(props, plugin, "quality", "final"), **values)
    except SettingError as e:
        fail(plugin, e.setting, e.why)
