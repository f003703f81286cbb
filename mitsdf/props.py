"""Reading and validating XML properties of the mitsdf plugins.

Every error names the plugin and the parameter, so a bad scene fails at load with a message a
user can act on. Nothing is clamped: a value out of range is refused.
"""

import math
from dataclasses import fields

import mitsuba as mi
import numpy as np

from mitsdf.tracer import SettingError, TracerSettings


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


def read_string(props, plugin, name, default):
    value = props.get(name, default)
    if not isinstance(value, str):
        fail(plugin, name, f"must be a string (got {type(value).__name__})")
    return value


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


def read_tracer_settings(props, plugin):
    """Every field of ``TracerSettings`` is also an integrator property of the same name."""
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
        return TracerSettings(**values)
    except SettingError as e:
        fail(plugin, e.setting, e.why)
