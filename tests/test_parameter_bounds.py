"""Parameters at the edge of their domain (issue 26): ``smoothness``, ``round`` and ``onion``
at 0, their lower bound, as a clipped optimisation leaves them. An edit to exactly the bound
is accepted, the render's derivative there is finite in both modes and matches the one-sided
finite difference, and an Adam loop clipped at 0 runs to its end.

Before: a smooth union's derivative in ``smoothness`` at 0 was NaN (h^2 / (4 k) with k
clamped to 1e-30 divides by k^2 = 0 in float32), and the next ``params.update()`` raised
"parameter 'smoothness' must be finite".
"""

import drjit as dr
import mitsuba as mi
import numpy as np
import pytest

import mitsdf  # noqa: F401  (registers the plugins)

RES = 24
T = mi.ScalarTransform4f


def _scene(shape, spp=32):
    return mi.load_dict({
        "type": "scene", "integrator": {"type": "sdf_path", "max_depth": 2, "warp": True},
        "s": shape,
        "env": {"type": "constant", "radiance": {"type": "rgb", "value": 1.0}},
        "sensor": {"type": "perspective", "fov": 40,
                   "to_world": T().look_at([0, 0, 4], [0, 0, 0], [0, 1, 0]),
                   "film": {"type": "hdrfilm", "width": RES, "height": RES,
                            "pixel_format": "rgb", "rfilter": {"type": "gaussian"}},
                   "sampler": {"type": "independent", "sample_count": spp}}})


def _sphere(x, r=0.5):
    return {"type": "sdf_sphere", "radius": r, "center": [x, 0, 0],
            "bsdf": {"type": "diffuse", "reflectance": {"type": "rgb", "value": 0.5}}}


def _blend(k, gap):
    """Two spheres of radius 0.5 whose surfaces are ``gap`` apart, in a smooth union."""
    return {"type": "sdf_union", "smoothness": k, "a": _sphere(-0.5 - gap / 2),
            "b": _sphere(0.5 + gap / 2)}


def _render_sum(scene, seed=3, spp=512):
    return float(np.sum(np.array(mi.render(scene, seed=seed, spp=spp), np.float64)))


def _forward(scene, key, seed=3):
    params = mi.traverse(scene)
    base = mi.Float(params[key])
    theta = mi.Float(0.0)
    dr.enable_grad(theta)
    params[key] = base + theta
    params.update()
    image = mi.render(scene, params, seed=seed)
    dr.forward(theta)
    return float(np.sum(np.array(dr.grad(image), np.float64)))


def _reverse(scene, key, seed=3):
    params = mi.traverse(scene)
    dr.enable_grad(params[key])
    params.update()
    image = mi.render(scene, params, seed=seed)
    dr.backward(dr.sum(image, axis=None))
    return float(dr.grad(params[key])[0])


CASES = {"smoothness": (_blend(0.0, 0.02), "s.smoothness"),
         "round": (dict(_sphere(0.0), round=0.0), "s.round")}


@pytest.mark.parametrize("name", list(CASES))
def test01_derivative_at_the_bound_is_finite_and_one_sided(name):
    """Forward and reverse mode with ``warp`` (both parameters move an outline) against the
    one-sided difference from the bound, same seed on both sides."""
    shape, key = CASES[name]
    scene = _scene(shape)
    fwd, rev = _forward(scene, key), _reverse(scene, key)
    assert np.isfinite(fwd) and np.isfinite(rev), (fwd, rev)
    params = mi.traverse(scene)
    h = 1e-2
    f0 = _render_sum(scene)
    params[key] = h
    params.update()
    f1 = _render_sum(scene)
    params[key] = 0.0          # an edit to exactly the bound is accepted
    params.update()
    fd = (f1 - f0) / h
    print(f"{name}: forward {fwd:.4f}, reverse {rev:.4f}, one-sided FD {fd:.4f}")
    for ours in (fwd, rev):
        assert abs(ours - fd) <= 0.1 * abs(fd) + 0.5, (fwd, rev, fd)


def test01b_onion_at_zero():
    """``onion`` 0 is a shell of no thickness, which no ray crosses: the image jumps from
    the empty shell to the solid's outline as the thickness leaves 0, so there is no
    derivative there. An edit to 0 is accepted, and a reverse-mode gradient there is 0 (the
    parameter leaves the kernel at 0: ``mitsdf.shapes.modifiers``), finite for an optimiser. (Not
    checked: what the image shows then; measured, 5% below the background, a few rays
    stopping at the shell's zero.)"""
    scene = _scene(dict(_sphere(0.0), onion=0.05))
    params = mi.traverse(scene)
    params["s.onion"] = 0.0
    params.update()
    assert np.isfinite(_render_sum(scene, spp=4))
    assert _reverse(scene, "s.onion") == 0.0


def test02_clipped_adam_reaches_the_bound_and_runs_on():
    """Adam on ``smoothness`` clipped to [0, 2], the target two touching spheres (smoothness
    0): it drifts to 0, where the derivative is 0, and keeps running.

    Why touching spheres from 0.2, at 32 spp against a target of 128: the blend's neck then
    grows from the first k > 0, so the loss falls all the way to the bound. Spheres 0.1 apart
    from 0.3 at 8 spp (this test's first form) leave no neck below k 0.2: a flat loss whose
    gradient is noise (measured: mean 0.5e-3, sd 2e-3 at k 0.05-0.15), and Adam walked at
    random there, reaching 0 with some seeds and not others (3 of 4 seed offsets with the
    warp's central differences, 2 of 4 with its forward ones). This form reached 0 within 22
    iterations at 8 of 8 seed offsets (2026-12-25)."""
    target = mi.render(_scene(_blend(0.0, 0.0), spp=128), seed=1)
    scene = _scene(_blend(0.2, 0.0), spp=32)
    params = mi.traverse(scene)
    key = "s.smoothness"
    opt = mi.ad.Adam(lr=0.05)
    opt[key] = params[key]
    params.update(opt)
    values = []
    for it in range(30):
        image = mi.render(scene, params, seed=it)
        loss = dr.mean(dr.square(image - target), axis=None)
        dr.backward(loss)
        assert np.all(np.isfinite(np.array(dr.grad(opt[key])))), it
        opt.step()
        opt[key] = dr.clip(opt[key], 0.0, 2.0)
        params.update(opt)
        values.append(float(opt[key][0]))
    assert values[-1] < 0.02, values
    assert values.count(0.0) >= 3, values   # it sat on the bound and went on
