"""Property-based tests (hypothesis, issue 19): random shapes of every primitive, with random
distortions, remaps and transforms within the documented ranges, hit by random rays, against
the same field evaluated in float64 by NumPy (``mitsdf_studies.reference``: no mitsdf code).

For every drawn scene:
- no NaN in t or the normal, and every normal a unit vector;
- every hit lies on the surface: the float64 field's first-order distance |F| / |grad F| at the
  hit point is within 1e-3 t of zero (ten times the tracer's relative tolerance);
- no normal faces along the ray (n . d < 0: the rays start outside the solid);
- on robust rays (those that keep their crossing, or their miss, when the float64 field's
  surface moves by about 1e-3 t either way), hit and miss agree with the float64 march, and t
  is within 1e-3 relative.

Runs are reproducible: hypothesis is derandomized (its examples follow from the test's code),
and keeps no example database between runs. The settings, strategies, primitives' fields and
the check of one scene are in tests/property_helpers.py (tests/test_properties_composition.py
applies them to composites and modifiers).
"""

import mitsuba as mi
import numpy as np
import pytest
from hypothesis import given
from hypothesis import strategies as st

from mitsdf_studies import reference as ref
from property_helpers import (DISTORTION, PRIMITIVES, PROPERTY, REMAP, TRANSFORM, check_field,
                              field64, matrix)


def world_field(kind, params, distortion, remap, m):
    """F(p) in float64 at world points (n, 3)."""
    local = field64(kind, params)
    inv = np.linalg.inv(m)
    axes = distortion["distort_axes"] if distortion else (remap and "xyz")
    remap_v = (remap["remap_gamma"], remap["remap_delta"], remap["remap_epsilon"]) if remap else None
    alpha = distortion["distort_alpha"] if distortion else 0.0
    beta = distortion["distort_beta"] if distortion else 0.0

    def F(p):
        q = p @ inv[:3, :3].T + inv[:3, 3]
        if distortion or remap:
            q = ref.distort(q, alpha, beta, axes or "xyz", remap_v)
        return local(q)

    return F


def scene_of(kind, params, distortion, remap, m):
    shape = {"type": f"sdf_{kind}", **params, **(distortion or {}), **(remap or {})}
    if remap and not distortion:
        shape["distort_axes"] = "xyz"
    shape["to_world"] = mi.ScalarTransform4f(m.tolist())
    return mi.load_dict({"type": "scene", "shape": shape})


def check(kind, params, distortion, remap, transform, seed, reference_params=None):
    """The properties of one drawn scene; returns the numbers of robust rays and of rays.
    ``reference_params``: the float64 field's parameters, if not the scene's (to show that
    the check fails on a wrong field)."""
    m = matrix(transform)
    scene = scene_of(kind, params, distortion, remap, m)
    F = world_field(kind, reference_params or params, distortion, remap, m)
    return check_field(scene, F, m[:3, 3], seed)


@pytest.mark.parametrize("kind", sorted(PRIMITIVES))
def test01_primitives_distortions_remaps_transforms(kind):
    counts = []

    @PROPERTY
    @given(params=PRIMITIVES[kind], distortion=DISTORTION, remap=REMAP, transform=TRANSFORM,
           seed=st.integers(0, 2 ** 31))
    def run(params, distortion, remap, transform, seed):
        counts.append(check(kind, params, distortion, remap, transform, seed))

    run()
    # The rule was applied to enough robust rays to mean something.
    assert sum(c for c, _ in counts) >= 0.5 * sum(n for _, n in counts)


def test02_the_check_can_fail():
    """A field 5% larger than the scene's sphere is caught."""
    with pytest.raises(AssertionError):
        check("sphere", {"radius": 0.8}, None, None, None, 1, reference_params={"radius": 0.84})
