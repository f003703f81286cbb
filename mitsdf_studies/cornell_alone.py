"""``sdf_path`` against ``path`` on the Cornell box with each scene alone in a process of its
own, as a user's first render is, and what ``mitsdf.trace.dispatch``'s lookup of the native
surface interactions costs there: the same ``sdf_path`` render with Mitsuba's own call
forced (``SceneCalls.surface_interaction`` replaced by ``pi.compute_surface_interaction``).

Three worker processes, each told in turn to render one frame, so that the ratios are of
interleaved runs. Run alone: ``python -m mitsdf_studies.cornell_alone``.
"""

import json
import statistics
import subprocess
import sys
import time


def _worker(kind, mitsuba_call, size, spp):
    import drjit as dr
    import mitsuba as mi
    mi.set_variant("llvm_ad_rgb")
    import mitsdf  # noqa: F401  (the plugins)
    from mitsdf.trace import dispatch
    from mitsdf_studies.cornell import cornell_box
    if mitsuba_call:
        # Study only: Mitsuba's call for the native interactions.
        def forced(self, pi, ray, ray_flags=mi.RayFlags.All, active=True):
            return pi.compute_surface_interaction(ray, ray_flags, active)
        dispatch.SceneCalls.surface_interaction = forced
    scene = mi.load_dict(cornell_box(kind == "sdf_path", {"type": kind, "max_depth": 5},
                                     size=size))

    def frame():
        dr.eval(mi.render(scene, spp=spp, seed=0))
        dr.sync_thread()
    frame()                                            # trace and compile
    print("ready", flush=True)
    for line in sys.stdin:
        if line.strip() != "frame":
            break
        t0 = time.perf_counter()
        frame()
        print((time.perf_counter() - t0) * 1e3, flush=True)


FORCED = "sdf_path, Mitsuba's call"
WORKERS = {"path": ("path", 0), "sdf_path": ("sdf_path", 0), FORCED: ("sdf_path", 1)}


def run(size=256, spp=16, runs=7):
    procs = {name: subprocess.Popen(
        [sys.executable, "-m", "mitsdf_studies.cornell_alone", "--worker", kind,
         str(forced), str(size), str(spp)], stdin=subprocess.PIPE, stdout=subprocess.PIPE,
        text=True) for name, (kind, forced) in WORKERS.items()}
    try:
        for p in procs.values():
            if p.stdout.readline().strip() != "ready":
                raise RuntimeError("cornell_alone: a worker did not start")
        times = {name: [] for name in procs}
        for _ in range(runs):
            for name, p in procs.items():
                p.stdin.write("frame\n")
                p.stdin.flush()
                times[name].append(float(p.stdout.readline()))
    finally:
        for p in procs.values():
            if p.stdin:
                p.stdin.close()
            p.wait(timeout=60)
    ms = {name: statistics.median(t) for name, t in times.items()}
    return {"size": size, "spp": spp, "runs": runs, "ms": ms}


if __name__ == "__main__":
    if len(sys.argv) > 1 and sys.argv[1] == "--worker":
        _worker(sys.argv[2], int(sys.argv[3]), int(sys.argv[4]), int(sys.argv[5]))
    else:
        print(json.dumps(run(), indent=1))
