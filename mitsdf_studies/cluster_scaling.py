"""Frames on Ray workers: frames per minute of a 16-frame ``sdf_path`` animation on 1 and 2
local workers, the scaling efficiency, and Ray's own cost per task, measured on this
machine. Writes ``cluster.md`` in the folder given:

    python -m mitsdf_studies.cluster_scaling --out docs/bench

The animation is the path-traced showcase (``scenes/path_showcase.xml``) with its sphere's
distortion moving (``distort_beta`` an expression of ``t``: an in-place edit) and its box
sliding (a ``translate``: a reload every frame), so both ways a frame changes are timed.
"""

import argparse
import os
import platform
import sys
import tempfile
import time

ROOT = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))
SHOWCASE = os.path.join(ROOT, "scenes", "path_showcase.xml")
FRAMES = 16
WIDTH, HEIGHT, SPP = 320, 180, 16
DEFINES = {"beta": "0.05 + 0.2*(1 + sin(2*pi*t))/2", "box_x": "2.4 - 0.1*frame"}


def animated_scene(folder):
    """The showcase with ``$beta`` and ``$box_x`` in it, written to ``folder`` (its sky by
    absolute path, so the copy loads from anywhere)."""
    text = open(SHOWCASE).read()
    for old, new in (('value="textures/', f'value="{os.path.join(ROOT, "scenes", "textures")}/'),
                     ('<float name="distort_beta" value="0.05"/>',
                      '<float name="distort_beta" value="$beta"/>'),
                     ('<translate value="2.4, -0.35, 1.4"/>',
                      '<translate value="$box_x, -0.35, 1.4"/>'),
                     ('<default name="width"', '<default name="beta" value="0.05"/>\n'
                      '    <default name="box_x" value="2.4"/>\n    <default name="width"')):
        if old not in text:
            raise RuntimeError(f"{SHOWCASE} changed: no {old!r} to animate")
        text = text.replace(old, new, 1)
    path = os.path.join(folder, "path_showcase_animated.xml")
    with open(path, "w") as f:
        f.write(text)
    return path


def run_frames(scene, folder, workers):
    """Wall time of the 16 frames through render_frames (actors' start included), and the
    time from the first frame written to the last (the steady rate)."""
    import mitsdf
    from mitsdf.frames.plan import parse_frames
    stamps = []
    t0 = time.perf_counter()
    r = mitsdf.render_frames(scene, os.path.join(folder, f"w{workers}_%02d.exr"),
                             parse_frames(f"0:{FRAMES / 8}:0.125"),
                             dict(DEFINES, width=str(WIDTH), height=str(HEIGHT)), spp=SPP,
                             workers=workers, quiet=True,
                             on_progress=lambda done, *_: stamps.append(
                                 (done, time.perf_counter())))
    wall = time.perf_counter() - t0
    if not r.ok:
        raise RuntimeError(f"frames failed: {r.failed}")
    first = next(t for d, t in stamps if d >= 1)
    return {"wall_s": wall, "frames_per_min": 60 * FRAMES / wall,
            "steady_frames_per_min": 60 * (FRAMES - 1) / (stamps[-1][1] - first),
            "task_s": r.busy_seconds / FRAMES,
            "busy_fraction": r.busy_seconds / (workers * wall), "edited": r.edited}


def task_overhead(ray, n=400):
    """Ray's cost per task here: a no-op actor call (round trip, one at a time, and many in
    flight), and the return of a frame-sized image (1280x720 RGB float32) from an actor."""
    import numpy as np

    @ray.remote(num_cpus=1)
    class Echo:
        def nothing(self):
            return None

        def image(self):
            return np.zeros((720, 1280, 3), np.float32)

    actor = Echo.remote()
    ray.get(actor.nothing.remote())
    t0 = time.perf_counter()
    for _ in range(n):
        ray.get(actor.nothing.remote())
    serial = (time.perf_counter() - t0) / n
    t0 = time.perf_counter()
    ray.get([actor.nothing.remote() for _ in range(n)])
    pipelined = (time.perf_counter() - t0) / n
    ray.get(actor.image.remote())
    t0 = time.perf_counter()
    for _ in range(10):
        ray.get(actor.image.remote())
    image = (time.perf_counter() - t0) / 10
    t0 = time.perf_counter()
    other = Echo.remote()
    ray.get(other.nothing.remote())
    start = time.perf_counter() - t0
    ray.kill(actor)
    ray.kill(other)
    return {"round_trip_ms": serial * 1e3, "pipelined_ms": pipelined * 1e3,
            "image_1280x720_ms": image * 1e3, "actor_start_ms": start * 1e3}


def frame_times(scene, runs=3):
    """One frame in this process without Ray, on 1 and on 2 Dr.Jit threads (interleaved, so
    that both see the same load): the work of a task, and how much a second core gives on
    this machine now (what 2 workers can gain at most)."""
    import drjit as dr
    import mitsuba as mi
    from mitsdf.frames.render import render_batch
    s = mi.load_file(scene, width=str(WIDTH), height=str(HEIGHT), beta="0.1", box_x="2.4")
    render_batch(s, SPP, 0)
    pool = dr.thread_count()
    times = {1: [], 2: []}
    try:
        for seed in range(runs):
            for threads in (1, 2):
                dr.set_thread_count(threads)
                t0 = time.perf_counter()
                render_batch(s, SPP, seed)
                times[threads].append(time.perf_counter() - t0)
    finally:
        dr.set_thread_count(pool)
    return {str(k): min(v) for k, v in times.items()}


def report(res):
    o = res["overhead"]
    eff = res["efficiency"]
    f1, f2 = res["frame_s"]["1"], res["frame_s"]["2"]
    ratio = res["workers"]["2"]["frames_per_min"] / res["workers"]["1"]["frames_per_min"]
    slow = res["workers"]["2"]["task_s"] / res["workers"]["1"]["task_s"]
    lines = [
        "# Frames on Ray workers",
        "",
        f"Measured by `python -m mitsdf_studies.cluster_scaling --out docs/bench` on "
        f"{res['meta']['machine']} ({res['meta']['cpus']} cores, load average "
        f"{res['meta']['load_before']:.2f} before the run; the cores are shared with other "
        f"work), Ray {res['meta']['ray']}.",
        "",
        f"The animation: `scenes/path_showcase.xml` path traced by `sdf_path`, {FRAMES} "
        f"frames at {WIDTH}x{HEIGHT}, {SPP} spp, the sphere's `distort_beta` edited in place "
        f"each frame and the box's `translate` reloaded each frame "
        f"(`-D beta=\"{DEFINES['beta']}\" -D box_x=\"{DEFINES['box_x']}\"`). Each worker is "
        "one Ray actor with 1 CPU (its renders on one Dr.Jit thread); a frame is one task.",
        "",
        "| workers | wall time (s) | frames / min | steady frames / min (first frame to "
        "last) | a frame on its worker (s) | workers' time on tasks / (workers x wall) |",
        "| --- | --- | --- | --- | --- | --- |",
    ]
    for k in ("1", "2"):
        w = res["workers"][k]
        lines.append(f"| {k} | {w['wall_s']:.1f} | {w['frames_per_min']:.1f} | "
                     f"{w['steady_frames_per_min']:.1f} | {w['task_s']:.2f} | "
                     f"{w['busy_fraction']:.0%} |")
    lines += [
        "",
        f"Scaling efficiency (frames per minute with 2 workers / twice those with 1): "
        f"**{eff['wall']:.0%}** over the whole run, {eff['steady']:.0%} at the steady rate. "
        f"Wall times include starting the actors and each worker's first load and compile. "
        f"The last two columns say where the time went: the workers spent "
        f"{res['workers']['2']['busy_fraction']:.0%} of the wall time inside their tasks "
        f"(the frame's edit or reload and its render), and with two at once a frame took "
        f"x{slow:.2f} the time it took one worker alone"
        + (": the two workers did not get a core each (the machine's other work took its "
           "share, see the control below), which is where the efficiency went; Ray's part is "
           "at most the rest of the busy fraction." if slow > 1.2
           else ": the workers ran side by side."),
        "",
        f"Without Ray, one frame in this process takes {f1 * 1e3:.0f} ms on one Dr.Jit "
        f"thread and {f2 * 1e3:.0f} ms on two (the least of 3, before the runs; "
        f"{res['frame_s_after']['1'] * 1e3:.0f} and {res['frame_s_after']['2'] * 1e3:.0f} "
        f"ms after): a second core gave x{f1 / f2:.2f} here, so x{f1 / f2:.2f} is the "
        f"most 2 workers could give; they gave x{ratio:.2f} (load average "
        f"{res['meta']['load_after']:.2f} after the runs). The machine's two cores are "
        "shared with other sessions' test suites, whose load changes within minutes: "
        "the numbers that carry over to other machines are Ray's costs below.",
        "",
        "Ray's own cost per task, here:",
        "",
        "| what | ms |",
        "| --- | --- |",
        f"| a no-op actor call, one at a time (round trip) | {o['round_trip_ms']:.2f} |",
        f"| a no-op actor call, {400} in flight (per call) | {o['pipelined_ms']:.2f} |",
        f"| returning a 1280x720 RGB float32 image (11 MB) from an actor | "
        f"{o['image_1280x720_ms']:.1f} |",
        f"| starting an actor (a new worker process) | {o['actor_start_ms']:.0f} |",
        "",
        f"Reading: a task costs Ray its round trip and its image's return, "
        f"{o['round_trip_ms']:.1f} + {o['image_1280x720_ms']:.0f} ms at 1280x720 (less at "
        f"smaller sizes), against {f1:.1f} s of path tracing for this study's frame on one "
        f"core ({f1 / (f1 + o['round_trip_ms'] / 1e3 + o['image_1280x720_ms'] / 1e3):.1%} "
        "of a task is rendering, even counting a 1280x720 image) and 52 s for the "
        "1280x720, 64 spp showcase on two cores. So W workers (K machines of c cores: "
        "W = K c) give about 60 W / (T1 + overhead) frames per minute, T1 a frame on one "
        "core, once each has started (a new process, the scene's load and its first "
        "compile: the wall times above include them). Frames fewer than workers are split "
        "into passes, which costs a transfer per pass.",
        "",
    ]
    return "\n".join(lines)


def main(argv=None):
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--out", required=True, help="folder for cluster.md")
    args = p.parse_args(argv)
    os.makedirs(args.out, exist_ok=True)
    import mitsuba as mi
    mi.set_variant("llvm_ad_rgb")
    import mitsdf  # noqa: F401
    import ray
    res = {"meta": {"machine": platform.machine() + " " + platform.node(),
                    "cpus": os.cpu_count(), "load_before": os.getloadavg()[0],
                    "ray": ray.__version__, "python": sys.version.split()[0]},
           "workers": {}}
    with tempfile.TemporaryDirectory() as folder:
        scene = animated_scene(folder)
        res["frame_s"] = frame_times(scene)
        for workers in (1, 2):
            ray.init(num_cpus=workers, include_dashboard=False, log_to_driver=False,
                     _node_ip_address="127.0.0.1")
            try:
                res["workers"][str(workers)] = run_frames(scene, folder, workers)
                if workers == 2:
                    res["overhead"] = task_overhead(ray)
            finally:
                ray.shutdown()
            print(f"{workers} worker(s): {res['workers'][str(workers)]}", file=sys.stderr)
        res["frame_s_after"] = frame_times(scene)
    res["meta"]["load_after"] = os.getloadavg()[0]
    one, two = res["workers"]["1"], res["workers"]["2"]
    res["efficiency"] = {
        "wall": two["frames_per_min"] / (2 * one["frames_per_min"]),
        "steady": two["steady_frames_per_min"] / (2 * one["steady_frames_per_min"])}
    with open(os.path.join(args.out, "cluster.md"), "w") as f:
        f.write(report(res))
    print(os.path.join(args.out, "cluster.md"))
    return 0


if __name__ == "__main__":
    sys.exit(main())
