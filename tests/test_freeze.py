"""``dr.freeze`` of a render: a replay equals a fresh render, edits of parameters included,
and a steady scene replays without recording again (README: "Frozen renders")."""

import gc

import numpy as np
import pytest

import drjit as dr
import mitsuba as mi

from mitsdf.trace import query

T = mi.ScalarTransform4f


def _rgb(v):
    return {"type": "rgb", "value": v}


def _scene(integrator, shapes):
    d = {"type": "scene", "integrator": integrator,
         "sensor": {"type": "perspective", "to_world": T().look_at([0, 2, 6], [0, 0, 0], [0, 1, 0]),
                    "film": {"type": "hdrfilm", "width": 16, "height": 16}},
         "sun": {"type": "directional", "direction": [0.3, -1, -0.5]},
         "sky": {"type": "constant", "radiance": _rgb([0.2, 0.3, 0.4])}}
    d.update(shapes)
    return mi.load_dict(d)


SHAPES = {
    "one sphere": {"ball": {"type": "sdf_sphere", "radius": 0.8,
                            "bsdf": {"type": "phong", "diffuse_reflectance": _rgb([0.6, 0.3, 0.2])}}},
    "mixed": {"ball": {"type": "sdf_sphere", "radius": 0.8},
              "box": {"type": "sdf_box", "center": [1.8, 0, 0], "half_extents": [0.5, 0.5, 0.5],
                      "bsdf": {"type": "roughconductor"}},
              "native": {"type": "sphere", "center": [-1.8, 0, 0], "radius": 0.6,
                         "bsdf": {"type": "diffuse", "reflectance": _rgb([0.2, 0.7, 0.3])}},
              "floor": {"type": "sdf_plane", "offset": -1.0,
                        "bsdf": {"type": "phong", "diffuse_reflectance": _rgb([0.5, 0.5, 0.5])}}},
    # An emitter on a native shape: the emitter tables of mitsdf.trace.dispatch.
    "area light": {"ball": {"type": "sdf_sphere", "radius": 0.8},
                   "lamp": {"type": "rectangle",
                            "emitter": {"type": "area", "radiance": _rgb([3, 3, 3])},
                            "to_world": T().look_at([0, 3, 1], [0, 0, 0], [0, 0, 1]).scale(0.5)}},
    # Enough shapes for the broad phase outside the recording (not inside: see query).
    "grid": {f"s{i}": {"type": "sdf_sphere", "center": [i % 4 - 1.5, 0, i // 4 - 1.0],
                       "radius": 0.3} for i in range(query.BROAD_PHASE_MIN + 4)},
}
@pytest.fixture(autouse=True)
def no_collection_while_frozen():
    """Dr.Jit's frozen functions traverse every Mitsuba object alive, and break when one is
    freed during a call (an abort while recording; seen in the suite: "FlatVariables::assign():
    ... the number of variables ... did not match", on a torus of an earlier test): collect the
    earlier tests' garbage first, and none during the calls (README: "Frozen renders")."""
    gc.collect()
    gc.disable()
    yield
    gc.enable()


INTEGRATORS = {"sdf_phong": {"type": "sdf_phong", "shadows": "soft", "ambient": 0.1,
                             "fog_density": 0.05},
               "sdf_path": {"type": "sdf_path", "max_depth": 3}}


@pytest.mark.parametrize("shapes", SHAPES)
@pytest.mark.parametrize("integrator", INTEGRATORS)
def test01_frozen_render_replays_the_render(integrator, shapes):
    scene = _scene(INTEGRATORS[integrator], SHAPES[shapes])
    frozen = dr.freeze(lambda scene, seed: mi.render(scene, spp=2, seed=seed))

    def check(seed):
        np.testing.assert_allclose(np.array(frozen(scene, mi.UInt32(seed))),
                                   np.array(mi.render(scene, spp=2, seed=seed)), atol=2e-6)
    for seed in (1, 2, 3):
        check(seed)
    recorded = frozen.n_recordings
    check(4)
    assert frozen.n_recordings == recorded   # replayed, not recorded again
    # An edit of a shape's parameter reaches the replay (recorded again where it must be).
    params = mi.traverse(scene)
    key = next(k for k in params.keys() if k.endswith(".radius"))
    params[key] = 0.5
    params.update()
    check(5)
    check(6)
    if "integrator.ambient" in params:   # a value held in a ConstantColor (sdf_phong)
        params["integrator.ambient"] = mi.Color3f(0.4, 0.1, 0.0)
        params.update()
        check(7)


@pytest.mark.parametrize("warp", [False, True, "grid"], ids=["interior", "warp", "warp-grid"])
@pytest.mark.parametrize("integrator", INTEGRATORS)
def test02_frozen_gradient_render_replays_the_gradient(integrator, warp):
    """Reverse mode through a frozen render, the silhouette warp included: the replay's
    gradient is the fresh one's. On one thread: with two, the adjoint's atomic sums add up in
    varying order, and fresh renders themselves differ by up to 1e-4 relative."""
    threads = dr.thread_count()
    dr.set_thread_count(1)
    try:
        _gradients_agree(integrator, warp)
    finally:
        dr.set_thread_count(threads)


def _gradients_agree(integrator, warp):
    grid = {"warp_grid": 0.5} if warp == "grid" else {}
    scene = _scene({**INTEGRATORS[integrator], "warp": bool(warp), **grid}, SHAPES["mixed"])
    params = mi.traverse(scene)

    def loss(scene, params, seed):
        dr.backward(dr.mean(mi.render(scene, params, spp=2, seed=seed), axis=None))

    frozen = dr.freeze(loss)

    def gradient(fn, seed):
        dr.enable_grad(params["ball.radius"])
        params.update()
        fn(scene, params, seed)
        g = float(dr.ravel(dr.grad(params["ball.radius"]))[0])
        dr.disable_grad(params["ball.radius"])
        params.update()
        return g
    for seed in (1, 2, 3, 4):
        fresh, replayed = gradient(loss, seed), gradient(frozen, mi.UInt32(seed))
        assert fresh != 0.0
        assert replayed == pytest.approx(fresh, rel=1e-6)
    assert frozen.n_recordings <= 3   # the later calls replay
