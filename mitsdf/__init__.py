"""mitsdf: signed-distance-function shapes as Mitsuba 3 plugins, sphere-traced with Dr.Jit.

``import mitsdf`` after ``mi.set_variant(...)`` registers every mitsdf plugin for that variant;
call ``mitsdf.register()`` again after switching variants (it registers the shapes made by
``mitsdf.register_sdf`` again too). The variants served are
``mitsdf.SUPPORTED`` (``llvm_ad_*`` and ``cuda_ad_*``, each in rgb, spectral and mono); on any
other, importing or registering raises ``mitsdf.UnsupportedVariant``, which names them.
"""

import importlib
import importlib.util
import os
import sys

import mitsuba as mi

from mitsdf.llvm import SUPPORTED, UnsupportedVariant, UnusableLLVM, check_llvm, check_variant

_AD = "mitsuba.python.ad.integrators"   # what Mitsuba reloads on each mi.set_variant
_AD_ALIAS = "mitsuba.ad.integrators"      # what ``from mitsuba.ad.integrators... import`` reads


def _current_ad_integrators():
    """Make ``mitsuba.ad.integrators`` (and its submodules) the modules Mitsuba reloads for
    each variant.

    Why: Mitsuba 3.9.1's ``mi.set_variant`` reloads ``mitsuba.python.ad.integrators``, but a
    ``from mitsuba.ad.integrators.common import RBIntegrator`` (mitsdf.warp's) imports a second
    copy of that package under the name ``mitsuba.ad.integrators``, which no switch reloads:
    its classes stay subclasses of the first variant's ``mi.SamplingIntegrator``. Measured
    (issue 26): after llvm_ad_rgb -> llvm_ad_spectral, sdf_path and sdf_phong subclassed
    llvm_ad_rgb's classes and a scene loaded with them had no integrator ("No integrator
    specified!"). Called before mitsdf.warp is first imported and by each ``register``."""
    current = sys.modules.get(_AD)
    if current is None:
        return
    for key, module in list(sys.modules.items()):
        if key == _AD or key.startswith(_AD + "."):
            sys.modules[_AD_ALIAS + key[len(_AD):]] = module
    for parent in (sys.modules.get("mitsuba.ad"), getattr(mi, "ad", None)):
        if parent is not None:
            parent.integrators = current


# Before anything below touches the variant's types: a scalar variant would fail there, or
# later at the first load, with a message that does not say what to do.
if mi.variant() is not None:
    check_variant(mi.variant())
    _current_ad_integrators()

from mitsdf.query import (ray_intersect, ray_intersect_preliminary, ray_test,  # noqa: E402
                          sdf_shapes, soft_shadow)
from mitsdf.tracer import TracerSettings  # noqa: E402
from mitsdf.animation import render_frames  # noqa: E402  (Ray and imageio only when asked)
from mitsdf.user_sdf import SDFDefinitionError, estimate_lipschitz, register_sdf  # noqa: E402
from mitsdf.mesh.bake import bake  # noqa: E402
from mitsdf.grids_io import (eikonal_loss, grid_from_mesh, grid_from_shape,  # noqa: E402
                              laplacian_loss, redistance, resample)  # (Open3D, scikit-fmm when used)

__version__ = "0.1.0"

# Mitsuba instantiates a scene's plugins as parallel tasks, and a thread that waits for Dr.Jit
# (an SDF shape's constructor does, when kernels are pending) runs other tasks meanwhile: the
# constructors of a scene's SDF shapes can nest on one thread, a few Python frames each. The
# default limit of 1000 frames was reached near 200 shapes; this one holds thousands.
if sys.getrecursionlimit() < 20000:
    sys.setrecursionlimit(20000)
__all__ = ["register", "ray_intersect", "ray_intersect_preliminary", "ray_test", "soft_shadow",
           "sdf_shapes", "TracerSettings", "render_frames", "UnusableLLVM", "UnsupportedVariant", "SUPPORTED",
           "register_sdf", "estimate_lipschitz", "SDFDefinitionError", "bake",
           "grid_from_shape", "grid_from_mesh", "redistance", "resample", "eikonal_loss",
           "laplacian_loss"]

_registered_for = None


def _bind_plugins():
    """Make ``mitsdf.plugins`` the plugins of this very tree.

    Installed, the plugins are ``mitsdf/plugins``. In a checkout they are the top-level
    ``plugins/`` beside this package: bind them here by path, so that a copy of the checkout
    loads its own plugins, never those of another tree an editable install points to.
    """
    if "mitsdf.plugins" in sys.modules:
        return
    here = os.path.dirname(os.path.abspath(__file__))
    checkout = os.path.join(os.path.dirname(here), "plugins")
    if os.path.isdir(os.path.join(here, "plugins")) or not os.path.isfile(
            os.path.join(checkout, "__init__.py")):
        return
    spec = importlib.util.spec_from_file_location(
        "mitsdf.plugins", os.path.join(checkout, "__init__.py"),
        submodule_search_locations=[checkout])
    module = importlib.util.module_from_spec(spec)
    sys.modules["mitsdf.plugins"] = module
    spec.loader.exec_module(module)
    globals()["plugins"] = module


def register(variant=None):
    """Register the plugins for ``variant`` (default: the active one). Idempotent."""
    global _registered_for
    if variant is not None:
        check_variant(variant)  # before switching: a refused variant leaves the active one
        mi.set_variant(variant)
    variant = mi.variant()
    if variant is None:
        raise RuntimeError("mitsdf: call mi.set_variant(...) before mitsdf.register()")
    check_variant(variant)
    check_llvm(variant)
    if _registered_for == variant:
        return
    _current_ad_integrators()
    if _registered_for is not None and "mitsdf.warp" in sys.modules:
        # Its WarpedRBIntegrator subclasses the variant's RBIntegrator: made again, before
        # the integrators that subclass it.
        importlib.reload(sys.modules["mitsdf.warp"])
    _bind_plugins()
    from mitsdf import plugins
    for name in plugins.MODULES:
        module = f"mitsdf.plugins.{name}"
        # The classes subclass the active variant's mi.Mesh: a new variant needs new classes.
        if module in sys.modules:
            importlib.reload(sys.modules[module])
        else:
            importlib.import_module(module)
    # mi.render warns once per scene whose integrator cannot see SDF shapes.
    from mitsdf import integrator_check
    integrator_check.install()
    _registered_for = variant
    # Then the register_sdf shapes, made again on this variant's plugins: the user's, and the
    # shipped examples (registered through register_sdf on the first import, like a user's).
    from mitsdf import user_sdf
    user_sdf.reregister()
    importlib.import_module("mitsdf.fractals")


if mi.variant() is not None:
    register()
