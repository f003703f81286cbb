"""mitsdf: signed-distance-function shapes as Mitsuba 3 plugins, sphere-traced with Dr.Jit.

``import mitsdf`` after ``mi.set_variant(...)`` registers every mitsdf plugin for that variant;
call ``mitsdf.register()`` again after switching variants (it registers the shapes made by
``mitsdf.register_sdf`` again too). The variants served are
``mitsdf.SUPPORTED`` (``llvm_ad_*`` and ``cuda_ad_*``, each in rgb, spectral and mono); on any
other, importing or registering raises ``mitsdf.UnsupportedVariant``, which names them.

The library is in rooms by layer, each importing only from the rooms below it (checked by
``tests/test_layers.py``), the plugins (``mitsdf.plugins``) above them all, and this package's
public names on top:

- ``mitsdf.platform``: the LLVM and variant checks, kernel data, XML properties, the registry;
- ``mitsdf.shapes`` and ``mitsdf.emitters``: what a shape is (primitives, parameterisations,
  domain distortion, modifiers, composites and their hierarchy, grids, user SDFs, fractals,
  bounds, the record and its table, the shape model) and the procedural skies;
- ``mitsdf.trace``: sphere tracing, shadows and penumbras, closed forms, the broad phase,
  per-shape kernels, the scene query, dispatch;
- ``mitsdf.diff``: the warp (silhouette and shadow-edge derivatives), the film's derivative;
- ``mitsdf.mesh``: SDFs as data out and in: meshes, the bake, grids;
- ``mitsdf.frames``: expressions, frame plans, scenes per frame, the render loop, the cluster;
- ``mitsdf.app``: the command line.
"""

import importlib
import sys

import mitsuba as mi

from mitsdf.platform import registry
from mitsdf.platform.llvm import SUPPORTED, UnsupportedVariant, UnusableLLVM, check_variant

# Before anything below touches the variant's types: a scalar variant would fail there, or
# later at the first load, with a message that does not say what to do.
if mi.variant() is not None:
    check_variant(mi.variant())
    registry.current_ad_integrators()

from mitsdf.frames.animation import render_frames  # noqa: E402  (Ray, imageio when asked)
from mitsdf.mesh.bake import bake  # noqa: E402
from mitsdf.mesh.grids import (eikonal_loss, grid_from_mesh, grid_from_shape,  # noqa: E402
                               laplacian_loss, redistance, resample)  # (Open3D, scikit-fmm)
from mitsdf.shapes.user_sdf import (SDFDefinitionError, estimate_lipschitz,  # noqa: E402
                                    register_sdf)
from mitsdf.trace.query import (ray_intersect, ray_intersect_preliminary,  # noqa: E402
                                ray_test, sdf_shapes, soft_shadow)
from mitsdf.trace.tracer import TracerSettings  # noqa: E402

__version__ = "0.1.0"

register = registry.register

# Mitsuba instantiates a scene's plugins as parallel tasks, and a thread that waits for Dr.Jit
# (an SDF shape's constructor does, when kernels are pending) runs other tasks meanwhile: the
# constructors of a scene's SDF shapes can nest on one thread, a few Python frames each. The
# default limit of 1000 frames was reached near 200 shapes; this one holds thousands.
if sys.getrecursionlimit() < 20000:
    sys.setrecursionlimit(20000)
__all__ = ["register", "ray_intersect", "ray_intersect_preliminary", "ray_test", "soft_shadow",
           "sdf_shapes", "TracerSettings", "render_frames", "UnusableLLVM", "UnsupportedVariant",
           "SUPPORTED", "register_sdf", "estimate_lipschitz", "SDFDefinitionError", "bake",
           "grid_from_shape", "grid_from_mesh", "redistance", "resample", "eikonal_loss",
           "laplacian_loss"]


def _reload_warp():
    # Its WarpedRBIntegrator subclasses the variant's RBIntegrator: made again, before the
    # integrators that subclass it.
    if "mitsdf.diff.warp" in sys.modules:
        importlib.reload(sys.modules["mitsdf.diff.warp"])


def _check_integrators():
    # mi.render warns once per scene whose integrator cannot see SDF shapes.
    from mitsdf.trace import integrator_check
    integrator_check.install()


def _user_shapes():
    # The register_sdf shapes, made again on this variant's plugins: the user's, and the
    # shipped examples (registered through register_sdf on the first import, like a user's).
    from mitsdf.shapes import user_sdf
    user_sdf.reregister()
    importlib.import_module("mitsdf.shapes.fractals")


registry.before_plugins("warp", _reload_warp)
registry.after_plugins("integrator_check", _check_integrators)
registry.after_plugins("user_sdf", _user_shapes)

if mi.variant() is not None:
    register()
