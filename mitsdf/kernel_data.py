"""The values a kernel reads, made in one fixed order.

Dr.Jit orders a kernel's inputs by the creation of the variables it reads and hashes the
kernel with that order: the same values made in another order compile a new kernel. So every
value a mitsdf kernel reads (a shape's parameters, transform, bounds and Lipschitz factor, a
distortion's coefficients, a sky's colours) is made here, from an ordered list, as an opaque
variable: editing a parameter changes values and compiles nothing, and loading the same scene
again compiles nothing either.
"""

import drjit as dr
import mitsuba as mi


def opaque_values(spec):
    """``spec``: (name, Dr.Jit type, Python value) triples. Returns name -> opaque value,
    created in the order of ``spec``."""
    out = {}
    for name, kind, value in spec:
        if kind is mi.Transform4f:
            value = mi.Transform4f(value)
            dr.make_opaque(value)
        else:
            value = dr.opaque(kind, value)
        out[name] = value
    return out
