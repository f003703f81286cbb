"""Peers of the SDF sphere (Mitsuba's analytic sphere, its sdfgrid at 64^3 and 128^3, a NumPy
tracer) and of sdf_path (Mitsuba's path and prb on the Cornell box): times and errors."""

import functools

import mitsuba as mi
import drjit as dr
import numpy as np

from mitsdf.trace.tracer import TracerSettings
from mitsdf_studies.timing import kernel_ms, render, timed, timed_together
from mitsdf_studies.workloads import ALBEDO, LIGHT, SPHERE_CAM, sphere_workload


def peers(res, runs):
    rows = {}
    analytic = sphere_workload("analytic", res)
    integ = analytic.integrator(TracerSettings())
    ref_img = render(analytic.scene, integ)
    renders = {}
    soft_ref = None
    for kind in ("analytic", "sdf", "sdf_traced", "analytic_soft", "sdf_soft", "grid64",
                 "grid128"):
        # *_soft: sdf_phong's default shadows (soft): the SDF sphere marches its penumbra, a
        # native sphere casts a hard shadow (one ray test), in the same scene and look.
        base = kind.replace("_traced", "").replace("_soft", "")
        work = (analytic if kind == "analytic" else
                sphere_workload(base, res, "soft" if kind.endswith("_soft") else "none"))
        integ = work.integrator(TracerSettings(closed_form=kind != "sdf_traced"))
        renders[kind] = functools.partial(render, work.scene, integ)
        img = renders[kind]()
        if kind == "analytic_soft":
            soft_ref = img
        ref = soft_ref if kind.endswith("_soft") else ref_img
        rows[kind] = {"rmse_vs_analytic": float(np.sqrt(np.mean((img - ref) ** 2)))}
    # The renders of one sphere interleaved (their ratios are the targets); the grids,
    # each several times slower, on their own: interleaved with them, the sphere's renders
    # ran 40% slower (6.6 against 4.6 ms), their caches evicted.
    spheres = ("analytic", "sdf", "sdf_traced", "analytic_soft", "sdf_soft")
    times = timed_together({k: renders[k] for k in spheres}, runs)
    times.update({k: timed(renders[k], runs) for k in renders if k not in spheres})
    for kind, ms in times.items():
        rows[kind]["ms"] = ms
    for kind in spheres:
        rows[kind]["kernel_ms"] = kernel_ms(renders[kind], runs)
    from mitsdf_studies.numpy_peer import render_sphere
    np_runs = 1 if runs <= 2 else 3
    args = dict(width=res, height=res, radius=1.0, albedo=ALBEDO, ambient=0.05,
                light_dir=LIGHT["direction"], irradiance=LIGHT["irradiance"], **SPHERE_CAM)
    ms = timed(lambda: render_sphere(**args), np_runs)
    img = render_sphere(**args)
    rows["numpy"] = {"ms": ms, "rmse_vs_analytic": float(np.sqrt(np.mean((img - ref_img[:, :, :3]) ** 2)))}
    return rows


def path_peer(size, spp, runs):
    """``sdf_path`` on the Cornell box with SDF spheres and box against Mitsuba's ``path`` on
    the native one: same image size, spp, depth and seed."""
    from mitsdf_studies.cornell import cornell_box
    frames = {}
    # prb and sdf_path on the native box split the ratio into what a Python path tracer
    # costs and what the SDF shapes cost.
    for name, sdf, integrator in (("path", False, "path"), ("prb", False, "prb"),
                                  ("sdf_path native", False, "sdf_path"),
                                  ("sdf_path", True, "sdf_path")):
        scene = mi.load_dict(cornell_box(sdf, {"type": integrator, "max_depth": 5}, size=size))

        def frame(scene=scene):
            dr.eval(mi.render(scene, spp=spp, seed=0))
            dr.sync_thread()
        frames[name] = frame
    # Interleaved: the ratios are the target, and the machine's load drifts over a run.
    ms = timed_together(frames, runs)
    rows = {name: {"ms": ms[name], "kernel_ms": kernel_ms(frame, min(runs, 3))}
            for name, frame in frames.items()}
    rows["meta"] = {"size": size, "spp": spp, "max_depth": 5}
    return rows
