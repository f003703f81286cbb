"""Timing and progress helpers shared by the studies (``bench``, ``frozen``, ``warp_trade``, ...):
one render as NumPy, medians of interleaved runs after a warm-up, and a one-line progress
report on stderr."""

import statistics
import sys
import time

import drjit as dr
import mitsuba as mi
import numpy as np


def render(scene, integrator):
    img = mi.render(scene, integrator=integrator, seed=0, spp=1)
    dr.eval(img)
    dr.sync_thread()
    return np.array(img)


def timed(fn, runs):
    """Median ms of ``runs`` calls of ``fn`` after one warm-up call (trace and compile)."""
    return timed_together({"fn": fn}, runs)["fn"]


def timed_together(fns, runs):
    """``timed`` of each of ``fns`` (name -> function), their runs interleaved, so that a
    ratio of two of them is not skewed by the machine's load drifting between them."""
    for fn in fns.values():
        fn()                               # warm-up: trace and compile
    times = {name: [] for name in fns}
    for _ in range(runs):
        for name, fn in fns.items():
            t0 = time.perf_counter()
            fn()
            times[name].append((time.perf_counter() - t0) * 1e3)
    return {name: statistics.median(t) for name, t in times.items()}


def kernel_ms(fn, runs):
    """Median over ``runs`` calls of ``fn`` (after a warm-up) of the summed execution time of
    the kernels it launched (Dr.Jit's kernel history): a frame's time less its tracing in
    Python and the launches' overhead."""
    fn()
    sums = []
    for _ in range(runs):
        dr.kernel_history()                 # clears the history
        dr.set_flag(dr.JitFlag.KernelHistory, True)
        try:
            fn()
            history = dr.kernel_history()
        finally:
            dr.set_flag(dr.JitFlag.KernelHistory, False)
        sums.append(sum(k["execution_time"] for k in history
                        if k["type"] == dr.KernelType.JIT))
    return statistics.median(sums)


def progress(label):
    sys.stderr.write(f"\rbench: {label[:70]:<70}")
    sys.stderr.flush()
