"""The Monte Carlo comparison rule of ``tests/montecarlo.py`` is neither flaky nor blind: two
renders by the same integrator with other seeds pass it, and a 5% brightness change fails it."""

import pytest

from montecarlo import compare, renders, T_MAX
from test_area_light_shadows import scene


@pytest.mark.parametrize("integrator", ["direct", "path"])
def test01_same_integrator_other_seeds_passes(integrator):
    s = scene(False, {"type": integrator})
    worst = 0.0
    for k in range(4):
        a = renders(s, 16, 8, seed0=10 * k + 1)
        b = renders(s, 16, 8, seed0=10 * k + 5)
        whole, blocks, _ = compare(a, b)
        worst = max(worst, whole, blocks)
    assert worst < T_MAX, worst


def test02_a_five_percent_change_fails():
    s = scene(False, {"type": "direct"})
    a = renders(s, 16, 8, seed0=1)
    b = renders(s, 16, 8, seed0=5) * 1.05
    whole, _, _ = compare(a, b)
    assert whole > T_MAX


@pytest.mark.parametrize("lights", ["ENVMAP", "POINT", "OTHERS"])
def test03_caustic_scenes_other_seeds_pass(lights):
    """The scenes of test_sdf_path's BSDF zoo (glass and metal spheres under envmap, point,
    spot, sun and constant light: heavier tails) at the same spp and runs: path vs path."""
    import test_sdf_path as z
    s = z.stage(False, z.path(max_depth=6), getattr(z, lights))
    worst = 0.0
    for k in range(2):
        whole, blocks, _ = compare(renders(s, z.SPP, z.RUNS, seed0=10 * k + 1),
                                   renders(s, z.SPP, z.RUNS, seed0=10 * k + 5))
        worst = max(worst, whole, blocks)
    assert worst < T_MAX, worst
