"""mitsdf's Mitsuba plugins, one class per module; each module registers its plugin for the
active variant on import (``mitsdf.register`` re-imports them for another variant)."""

SHAPES = ("sdf_sphere", "sdf_box", "sdf_torus", "sdf_ellipsoid", "sdf_plane", "sdf_capsule",
          "sdf_cylinder", "sdf_cone", "sdf_octahedron", "sdf_composite", "sdf_grid")
BSDFS = ("phong",)
EMITTERS = ("sky_emitter", "firework", "ghost_sky")
INTEGRATORS = ("sdf_phong", "sdf_path")
MODULES = ("sdf_shape",) + SHAPES + BSDFS + EMITTERS + INTEGRATORS
