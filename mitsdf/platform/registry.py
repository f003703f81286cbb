"""Registering mitsdf's plugins for a variant: the checks, the plugin layer loaded by name
(as Mitsuba's plugin manager loads its plugins), and the steps the other rooms add.

Why here, at the bottom: every layer may need the plugins registered (a Ray worker before its
first frame, ``register_sdf`` before it makes a class), and none may import the plugins (the
layer above them all). So this module loads ``mitsdf.plugins`` by its name only, and the rooms
that must act on a new variant add their step with ``before_plugins`` / ``after_plugins``
(the package's ``__init__`` adds them, in order). ``mitsdf.register`` is ``register``.
"""

import importlib
import importlib.util
import os
import sys

import mitsuba as mi

from mitsdf.platform.llvm import check_llvm, check_variant

_AD = "mitsuba.python.ad.integrators"   # what Mitsuba reloads on each mi.set_variant
_AD_ALIAS = "mitsuba.ad.integrators"      # what ``from mitsuba.ad.integrators... import`` reads


def current_ad_integrators():
    """Make ``mitsuba.ad.integrators`` (and its submodules) the modules Mitsuba reloads for
    each variant.

    Why: Mitsuba 3.9.1's ``mi.set_variant`` reloads ``mitsuba.python.ad.integrators``, but a
    ``from mitsuba.ad.integrators.common import RBIntegrator`` (mitsdf.diff.warp's) imports a second
    copy of that package under the name ``mitsuba.ad.integrators``, which no switch reloads:
    its classes stay subclasses of the first variant's ``mi.SamplingIntegrator``. Measured
    (issue 26): after llvm_ad_rgb -> llvm_ad_spectral, sdf_path and sdf_phong subclassed
    llvm_ad_rgb's classes and a scene loaded with them had no integrator ("No integrator
    specified!"). Called before mitsdf.diff.warp is first imported and by each ``register``."""
    current = sys.modules.get(_AD)
    if current is None:
        return
    for key, module in list(sys.modules.items()):
        if key == _AD or key.startswith(_AD + "."):
            sys.modules[_AD_ALIAS + key[len(_AD):]] = module
    for parent in (sys.modules.get("mitsuba.ad"), getattr(mi, "ad", None)):
        if parent is not None:
            parent.integrators = current


_registered_for = None
_before, _after = {}, {}


def before_plugins(key, step):
    """Run ``step()`` on each switch of variant, before the plugins are made again (a class
    the plugins subclass, made again first). ``key`` names it: adding it again replaces it."""
    _before[key] = step


def after_plugins(key, step):
    """Run ``step()`` after the plugins are registered for a variant, the first time too."""
    _after[key] = step


def plugins():
    """The plugin layer, ``mitsdf.plugins``: in a checkout the top-level ``plugins/`` beside
    the package, bound by path, so that a copy of the checkout loads its own plugins, never
    those of another tree an editable install points to; installed, ``mitsdf/plugins``."""
    if "mitsdf.plugins" not in sys.modules:
        package = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))
        checkout = os.path.join(os.path.dirname(package), "plugins")
        if not os.path.isdir(os.path.join(package, "plugins")) and os.path.isfile(
                os.path.join(checkout, "__init__.py")):
            spec = importlib.util.spec_from_file_location(
                "mitsdf.plugins", os.path.join(checkout, "__init__.py"),
                submodule_search_locations=[checkout])
            module = importlib.util.module_from_spec(spec)
            sys.modules["mitsdf.plugins"] = module
            spec.loader.exec_module(module)
            sys.modules["mitsdf"].plugins = module
    return importlib.import_module("mitsdf.plugins")


def plugin_names():
    """The names of every mitsdf plugin (shapes, BSDFs, emitters, integrators)."""
    p = plugins()
    return p.SHAPES + p.BSDFS + p.EMITTERS + p.INTEGRATORS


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
    current_ad_integrators()
    if _registered_for is not None:
        for step in list(_before.values()):
            step()
    layer = plugins()
    for name in layer.MODULES:
        module = f"mitsdf.plugins.{name}"
        # The classes subclass the active variant's mi.Mesh: a new variant needs new classes.
        if module in sys.modules:
            importlib.reload(sys.modules[module])
        else:
            importlib.import_module(module)
    _registered_for = variant
    for step in list(_after.values()):
        step()
