"""Reading and validating XML properties of the mitsdf plugins.

Every error names the plugin and the parameter, so a bad scene fails at load with a message a
user can act on. Nothing is clamped: a value out of range is refused.
"""

import math
from dataclasses import dataclass

import drjit as dr
import mitsuba as mi
import numpy as np


class ParameterError(ValueError):
    """A refused parameter: ``plugin``, ``parameter`` and ``why`` are kept apart, so that a
    caller can name the parameter as its user knows it without parsing the text."""

    def __init__(self, plugin, parameter, why):
        self.plugin, self.parameter, self.why = plugin, parameter, why
        super().__init__(f"{plugin}: parameter '{parameter}' {why}")


def fail(plugin, name, why):
    raise ParameterError(plugin, name, why)


def check_finite(plugin, name, values):
    if not all(math.isfinite(v) for v in values):
        fail(plugin, name, f"must be finite (got {list(values)})")


def check_invertible(plugin, name, matrix):
    """A transform (4x4, rows) whose linear part has a non-zero determinant (a plain cofactor
    expansion: no LAPACK call, see ``kernel_data.inverse``)."""
    a = [[float(v) for v in row[:3]] for row in matrix[:3]]
    det = (a[0][0] * (a[1][1] * a[2][2] - a[1][2] * a[2][1])
           - a[0][1] * (a[1][0] * a[2][2] - a[1][2] * a[2][0])
           + a[0][2] * (a[1][0] * a[2][1] - a[1][1] * a[2][0]))
    if not abs(det) > 1e-30:
        fail(plugin, name, "must be invertible")


def check_value(plugin, name, value, positive=False):
    """The checks of a float or a 3-vector, at load and again after an edit."""
    comps = [value] if isinstance(value, float) else list(value)
    check_finite(plugin, name, comps)
    if positive and not all(c > 0 for c in comps):
        what = "be > 0" if isinstance(value, float) else "have every component > 0"
        fail(plugin, name, f"must {what} (got {value})")
    return value


def read_float(props, plugin, name, default, positive=False):
    value = props.get(name, default)
    if isinstance(value, bool) or not isinstance(value, (int, float)):
        fail(plugin, name, f"must be a float (got {type(value).__name__})")
    return check_value(plugin, name, float(value), positive)


def read_vector(props, plugin, name, default, positive=False):
    """A point or vector given as <point>, <vector> or a single <float> (all three components)."""
    value = props.get(name, default)
    if isinstance(value, (int, float)) and not isinstance(value, bool):
        value = [float(value)] * 3
    try:
        comps = [float(value[i]) for i in range(3)]
    except Exception:
        fail(plugin, name, f"must be a point or vector (got {type(value).__name__})")
    return check_value(plugin, name, comps, positive)


def read_rgb(props, plugin, name, default):
    """A non-negative constant colour (<rgb> or a single <float>) as an ``mi.Color3f``."""
    value = props.get(name, default)
    if isinstance(value, (int, float)) and not isinstance(value, bool):
        value = [value] * 3
    try:
        rgb = [float(value[i]) for i in range(3)]
    except Exception:
        fail(plugin, name, "must be an rgb colour")
    check_finite(plugin, name, rgb)
    if min(rgb) < 0:
        fail(plugin, name, f"must be non-negative (got {rgb})")
    return mi.Color3f(rgb)


# ---- colours in the active variant's spectrum ------------------------------------------------
# mitsdf keeps its colour parameters in RGB (what the XML gives and what mi.traverse edits), and
# turns them into the variant's spectrum where a ray's wavelengths are known, the way Mitsuba
# upsamples an <rgb> for its own plugins: in RGB variants the colour itself, in mono variants
# its luminance, in spectral variants the sRGB model of Jakob and Hanika (``srgb`` texture) for
# a reflectance, and that model times the D65 illuminant (``d65`` spectrum with a ``color``) for
# an emission, so that an rgb emitter of (1, 1, 1) still renders white.

def d65():
    """Mitsuba's normalised D65 spectrum of the active (spectral) variant, made once."""
    key = mi.variant()
    if _D65.get("variant") != key:
        _D65.update(variant=key, texture=mi.load_dict({"type": "d65"}))
    return _D65["texture"]


_D65 = {}


def eval_d65(wavelengths):
    si = dr.zeros(mi.SurfaceInteraction3f)
    si.wavelengths = wavelengths
    return d65().eval(si)


@dataclass(init=False, eq=False)
class ConstantColor:
    """A constant rgb colour (3 floats) as the active variant's spectrum, upsampled as Mitsuba's
    ``srgb`` texture (``emissive=False``) or ``d65`` spectrum with a ``color`` (``emissive=True``)
    would. Its values are opaque: a new colour of the same kind gives the same kernel. A
    dataclass, so that Dr.Jit's traversal (``dr.freeze``) finds its values in the objects that
    hold it."""
    value: object
    scale: object
    emissive: bool

    def __init__(self, rgb, emissive):
        rgb = [float(c) for c in rgb]
        self.emissive = emissive
        self.scale = None
        if mi.is_spectral:
            # The sRGB model needs a reflectance in [0, 1]: as the d65 spectrum does, an emission
            # is fetched at half its largest component and scaled back.
            scale = 2.0 * max(rgb) if emissive else 1.0
            norm = [c / scale for c in rgb] if scale > 0 else rgb
            self.value = dr.opaque(mi.Vector3f, list(mi.srgb_model_fetch(mi.ScalarColor3f(norm))))
            self.scale = dr.opaque(mi.Float, scale)
        elif mi.is_monochromatic:
            self.value = dr.opaque(mi.Float, mi.luminance(mi.Color3f(rgb))[0])
        else:
            self.value = dr.opaque(mi.Color3f, rgb)

    def eval(self, wavelengths, whitepoint=True):
        """The spectrum at ``wavelengths`` (ignored outside spectral variants), unpolarised;
        an emission without its D65 factor where ``whitepoint`` is false (for a caller that
        samples the wavelengths from D65, as Mitsuba's ``envmap`` does)."""
        if mi.is_spectral:
            s = mi.srgb_model_eval(self.value, wavelengths)
            if not self.emissive:
                return s
            s = s * self.scale
            return s * eval_d65(wavelengths) if whitepoint else s
        return mi.UnpolarizedSpectrum(self.value)

    def mean(self):
        """Mean over the channels (spectral: over wavelengths, of the reflectance model)."""
        if mi.is_spectral:
            return float(mi.srgb_model_mean(self.value)[0]) * float(self.scale[0])
        if mi.is_monochromatic:
            return float(self.value[0])
        return sum(float(self.value[i][0]) for i in range(3)) / 3


_PRIMARIES = {}


def rgb_to_emission(rgb, wavelengths, whitepoint=True):
    """A radiance computed per ray in RGB (``mi.Color3f``) as the active variant's spectrum.

    Spectral variants: the sRGB model is a table lookup Mitsuba does once per colour, at load
    (``mi.srgb_model_fetch`` takes scalars only), so a colour that changes from ray to ray is
    written on the three emissive primaries instead, sum_c rgb_c * d65-upsampled(e_c): linear
    (blends of colours stay blends), non-negative for a non-negative colour, and its sRGB is the
    colour's within 0.3% (white included). Mono: the luminance; RGB: the colour itself.
    """
    if mi.is_spectral:
        key = mi.variant()
        if _PRIMARIES.get("variant") != key:
            _PRIMARIES.update(variant=key, colors=[ConstantColor(e, emissive=True) for e in
                                                   ([1, 0, 0], [0, 1, 0], [0, 0, 1])])
        p = _PRIMARIES["colors"]
        return (rgb[0] * p[0].eval(wavelengths, whitepoint)
                + rgb[1] * p[1].eval(wavelengths, whitepoint)
                + rgb[2] * p[2].eval(wavelengths, whitepoint))
    if mi.is_monochromatic:
        return mi.UnpolarizedSpectrum(mi.luminance(mi.Color3f(rgb)))
    return mi.Color3f(rgb)


def read_string(props, plugin, name, default):
    value = props.get(name, default)
    if not isinstance(value, str):
        fail(plugin, name, f"must be a string (got {type(value).__name__})")
    return value


# Read by Mitsuba's C++ SamplingIntegrator but ignored by its Python AD integrators' render
# (mi.ad.integrators.common.ADIntegrator: one wavefront, no time limit), which mitsdf's are.
IGNORED_BY_AD_RENDER = {
    "samples_per_pass": "renders every sample in one pass (mitsdf render splits long "
                        "renders into passes by itself)",
    "timeout": "has no time limit",
}


def refuse_ignored_by_ad_render(props, plugin):
    for name, why in IGNORED_BY_AD_RENDER.items():
        if name in props:
            fail(plugin, name, f"is not honoured: {plugin} {why}")


def reject_unknown(props, plugin, known):
    """Mitsuba would also refuse them, but later and without saying what is accepted."""
    unknown = [k for k in props.unqueried() if not k.startswith("_arg_")]
    if unknown:
        raise UnknownParameterError(plugin, unknown, known)


class UnknownParameterError(ValueError):
    def __init__(self, plugin, unknown, known):
        self.plugin, self.parameters = plugin, list(unknown)
        super().__init__(f"{plugin}: unknown parameter(s) {', '.join(repr(k) for k in unknown)}; "
                         f"accepted: {', '.join(sorted(known))}")


def read_transform(props, plugin, name="to_world"):
    """An opaque-ready ``mi.Transform4f``; XML gives float transforms, Python dicts may give
    double ones."""
    value = props.get(name, mi.ScalarTransform4f())
    matrix = np.array(value.matrix, dtype=np.float64)
    check_finite(plugin, name, matrix.ravel().tolist())
    return mi.Transform4f(matrix.astype(np.float32))


def read_int(props, plugin, name, default, minimum):
    value = props.get(name, default)
    if isinstance(value, bool) or not isinstance(value, int):
        fail(plugin, name, f"must be an integer (got {value!r})")
    if value < minimum:
        fail(plugin, name, f"must be >= {minimum} (got {value})")
    return value


def read_bool(props, plugin, name, default):
    value = props.get(name, default)
    if not isinstance(value, bool):
        fail(plugin, name, f"must be a boolean (got {value!r})")
    return value
