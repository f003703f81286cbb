"""What a gradient render costs against its primal render, in time and peak memory."""

import drjit as dr
import mitsuba as mi

from mitsdf.trace.tracer import TracerSettings
from mitsdf_studies.timing import kernel_ms, timed_together
from mitsdf_studies.workloads import sphere_workload


def gradient_cost(res, runs):
    """A gradient render (primal + reverse mode) of the one-sphere workload against its primal
    render, through sdf_phong, and the process's peak memory after each (ru_maxrss)."""
    import resource
    work = sphere_workload("sdf", res)
    integ = work.integrator(TracerSettings())
    params = mi.traverse(work.scene)
    key = "s.radius"

    def primal():
        dr.eval(mi.render(work.scene, integrator=integ, seed=0, spp=1))
        dr.sync_thread()

    def gradient():
        dr.enable_grad(params[key])
        params.update()
        img = mi.render(work.scene, params, integrator=integ, seed=0, spp=1)
        dr.backward(dr.mean(img, axis=None))
        g = dr.grad(params[key])
        dr.eval(g)
        dr.sync_thread()
        dr.disable_grad(params[key])
        params.update()

    peak = lambda: resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024.0  # noqa: E731
    primal()
    primal_peak = peak()
    # Interleaved: the ratio is a target, and the machine's load drifts over a run.
    ms = timed_together({"primal": primal, "gradient": gradient}, runs)
    return {"res": res, "param": key, "primal_ms": ms["primal"], "gradient_ms": ms["gradient"],
            "primal_kernel_ms": kernel_ms(primal, runs),
            "gradient_kernel_ms": kernel_ms(gradient, runs),
            "peak_mb_after_primal": primal_peak, "peak_mb_after_gradient": peak()}
