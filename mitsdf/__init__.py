"""mitsdf: signed-distance-function shapes as Mitsuba 3 plugins, sphere-traced with Dr.Jit.

``import mitsdf`` after ``mi.set_variant(...)`` registers every mitsdf plugin for that variant;
call ``mitsdf.register()`` again after switching variants.
"""

import importlib
import sys

import mitsuba as mi

from mitsdf.llvm import UnusableLLVM, check_llvm
from mitsdf.tracer import TracerSettings

__version__ = "0.1.0"
__all__ = ["register", "ray_intersect", "sdf_shapes", "TracerSettings", "UnusableLLVM"]

_registered_for = None


def register(variant=None):
    """Register the plugins for ``variant`` (default: the active one). Idempotent."""
    global _registered_for
    if variant is not None:
        mi.set_variant(variant)
    variant = mi.variant()
    if variant is None:
        raise RuntimeError("mitsdf: call mi.set_variant(...) before mitsdf.register()")
    check_llvm(variant)
    if _registered_for == variant:
        return
    from mitsdf import plugins
    for name in plugins.MODULES:
        module = f"mitsdf.plugins.{name}"
        # The classes subclass the active variant's mi.Mesh: a new variant needs new classes.
        if module in sys.modules:
            importlib.reload(sys.modules[module])
        else:
            importlib.import_module(module)
    _registered_for = variant


from mitsdf.query import ray_intersect, sdf_shapes  # noqa: E402

if mi.variant() is not None:
    register()
