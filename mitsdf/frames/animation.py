"""``mitsdf.render_frames``: a still or an animation, in this process or on a Ray cluster,
to images, numbered frames or a video. ``mitsdf render`` calls it.

Every refusal (a disallowed expression, no frame, no frame number in the output name, no
video extra, no Ray, ``workers < 1``, no cluster at the address) is raised before any frame
renders. A frame that raises is reported (its index and error) and the others go on; the
result lists the failures. A cluster lost mid-run (its node, or every worker) raises
:class:`mitsdf.frames.cluster.ClusterLost` with the frames on disk and those missing.
"""

import math
import os
import sys
import time as clock

import numpy as np

from mitsdf.frames import expressions, plan as fr

DEFAULT_PASS_SAMPLES = 1 << 23


class Progress:
    """One text progress bar on stderr over all the work: frames done, workers busy, ETA.

    total: the frames to render; workers: how many render at once (None: this process);
    quiet: no bar; stream: where it goes.
    """

    def __init__(self, total, workers=None, quiet=False, stream=None):
        self.total, self.workers, self.quiet = total, workers, quiet
        self.stream = stream or sys.stderr
        self.done, self.work_done, self.work_total, self.start = 0, 0, 1, clock.time()
        self.busy, self.shown = 0, False

    def update(self, frames_done=None, work_done=None, work_total=None, busy=None):
        for name, value in (("done", frames_done), ("work_done", work_done),
                            ("work_total", work_total), ("busy", busy)):
            if value is not None:
                setattr(self, name, value)
        if self.quiet:
            return
        frac = self.work_done / max(self.work_total, 1)
        elapsed = clock.time() - self.start
        eta = elapsed / frac - elapsed if frac > 0 else 0.0
        bar = "#" * int(30 * frac)
        busy = f"  {self.busy}/{self.workers} workers busy" if self.workers else ""
        self.stream.write(f"\r[{bar:<30}] {self.done}/{self.total} frames{busy}  "
                          f"{elapsed:6.1f}s  eta {eta:5.1f}s ")
        self.stream.flush()
        self.shown = True

    def say(self, line):
        """A line of its own (a failure, a note), the bar redrawn after it."""
        if self.shown:
            self.stream.write("\n")
            self.shown = False
        self.stream.write(line + "\n")
        self.stream.flush()

    def finish(self):
        if self.shown:
            self.stream.write("\n")
            self.stream.flush()
            self.shown = False


class Result:
    """What :func:`render_frames` did: ``outputs`` (the files written, in order), ``rendered``
    and ``skipped`` (frame indices; skipped: complete on disk with ``resume``), ``failed``
    (index -> "Error: message"), ``edited`` (the defines edited in place, not reloaded),
    ``workers`` (the worker pids, empty when serial), ``seconds`` (the call's wall time) and
    ``busy_seconds`` (the workers' time on their tasks, summed: edits, loads and renders)."""

    def __init__(self):
        self.outputs, self.rendered, self.skipped, self.failed = [], [], [], {}
        self.edited, self.workers, self.seconds, self.busy_seconds = [], [], 0.0, 0.0

    @property
    def ok(self):
        return not self.failed


def parse_defines(defines):
    """``defines`` as :class:`mitsdf.frames.expressions.Define` objects: from a mapping name -> text,
    ``(name, text)`` pairs or ``"name=text"`` strings."""
    if isinstance(defines, dict):
        defines = list(defines.items())
    out = []
    for d in defines or ():
        if isinstance(d, expressions.Define):
            out.append(d)
            continue
        name, text = d.split("=", 1) if isinstance(d, str) else d
        out.append(expressions.parse(name, str(text)))
    return out


def batch_plan(pixels, spp, pass_samples, batch_spp):
    """Samples per pixel of each pass of a frame (pass i has seed i): at most ``batch_spp``
    samples per pixel, and at most ``pass_samples`` samples (pixels x spp) at once."""
    from mitsdf.frames.render import split_passes
    limit = pass_samples if batch_spp is None else min(pass_samples, batch_spp * pixels)
    return split_passes(pixels, spp, limit)


def render_frames(scene, output, times=None, defines=(), *, spp=None, variant="llvm_ad_rgb",
                  workers=None, cluster=None, resume=False, fps=24,
                  pass_samples=DEFAULT_PASS_SAMPLES, batch_spp=None, prepare=None,
                  quiet=False, stream=None, on_progress=None, retries=3,
                  connect_timeout=None, loader=None):
    """Render the frames of a scene file to ``output``; returns a :class:`Result`.

    scene: the XML file. output: ``.png``/``.exr`` (one still, or a pattern with a frame
    number such as ``shot_%04d.png``), ``.mp4``/``.gif`` (a video, the ``video`` extra).
    times: the frames' sensor times (``frames.parse_frames("0:4:0.04")``), None for one still.
    defines: ``-D`` values (name -> text, pairs or ``"name=text"``): plain values, or
    expressions of ``t`` and ``frame`` (:mod:`mitsdf.frames.expressions`).
    spp: samples per pixel (default: the scene's sampler). variant: Mitsuba's.
    workers: render on a local Ray cluster of this many worker processes (or on the running
    Ray session, if there is one); cluster: the address of a Ray cluster to join instead.
    resume: skip the frames already complete on disk. fps: the video's frame rate.
    pass_samples: most samples (pixels x spp) rendered at once; batch_spp: most samples per
    pixel of one pass (a frame's passes are spread over the workers; default: one pass per
    frame when there are at least as many frames as workers, else passes enough to keep them
    all busy). Pass i of a frame has seed i, so the same ``batch_spp`` gives the same bits
    serially and on a cluster.
    prepare: a function called with every scene loaded (in each worker too: picklable).
    quiet: no progress bar; stream: where bar and notes go (stderr); on_progress: called
    with (frames done, workers busy, {worker pid: frame index in flight}) after each pass.
    retries: restarts of a dead worker and re-runs of its pass. connect_timeout: seconds to
    wait for a ``cluster`` address to answer. loader: ``(path, defines) -> scene`` in this
    process and in each worker (picklable; default :func:`mitsdf.frames.scene_file.load_scene`;
    ``mitsdf render --bake`` passes one that bakes, so each worker bakes its frames).
    """
    from mitsdf.frames.cluster import DEFAULT_CONNECT_TIMEOUT, ClusterError, ClusterLost, connect
    from mitsdf.frames.frame_scene import define_uses, integer_names
    from mitsdf.frames.scene_file import SceneFileError

    start = clock.time()
    stream = stream or sys.stderr
    # ---- every refusal first, cheapest first
    if workers is not None and workers < 1:
        raise ClusterError(f"--workers must be >= 1 (got {workers})")
    if workers is not None and cluster is not None:
        raise ClusterError("give --workers or --cluster, not both")
    if not fps > 0:
        raise fr.FramesError(f"--fps must be > 0 (got {fps})")
    if spp is not None and spp < 1:
        raise fr.FramesError(f"--spp must be >= 1 (got {spp})")
    if batch_spp is not None and batch_spp < 1:
        raise fr.FramesError(f"--batch-spp must be >= 1 (got {batch_spp})")
    times = [None] if times is None else list(times)
    if not times:
        raise fr.FramesError("the frames give no frame")
    kind = fr.check_pattern(output, len(times))
    parsed = parse_defines(defines)
    if not os.path.isfile(scene):
        raise SceneFileError(f"{scene}: no such file")
    uses = define_uses(scene, [d.name for d in parsed])
    plan = fr.plan_frames(times, parsed, integer_names(uses))
    varying = {d.name for d in parsed if len({f.defines[d.name] for f in plan}) > 1}

    ray = started = None
    if workers is not None or cluster is not None:
        ray, started = connect(workers, cluster, connect_timeout or DEFAULT_CONNECT_TIMEOUT)
    try:
        return _render(scene, output, kind, plan, varying, uses, spp, variant, ray, workers,
                       resume, fps, pass_samples, batch_spp, prepare, quiet, stream,
                       on_progress, retries, start, loader)
    except ClusterLost as e:                # what is on disk: whole files only
        written = {f.index for f in fr.complete_frames(output, plan)}
        e.written = sorted(written)
        e.missing = [f.index for f in plan if f.index not in written]
        e.outputs = _outputs(output, kind, plan)
        raise
    finally:
        if ray is not None:
            from mitsdf.frames.cluster import disconnect
            disconnect(ray, started)


def _render(scene, output, kind, plan, varying, uses, spp, variant, ray, workers, resume, fps,
            pass_samples, batch_spp, prepare, quiet, stream, on_progress, retries, start,
            loader=None):
    import mitsuba as mi
    from mitsdf.frames.cluster import RayFarm
    from mitsdf.frames.frame_scene import FrameScene
    from mitsdf.platform import registry
    if mi.variant() != variant:
        registry.register(variant)
    from mitsdf.frames.render import channel_names, render_batch

    result = Result()
    todo = plan
    if resume:
        done = {f.index for f in fr.complete_frames(output, plan)}
        todo = [f for f in plan if f.index not in done]
        result.skipped = sorted(done)
        stream.write(f"mitsdf: resume: {len(done)} of {len(plan)} frames complete on disk, "
                     f"rendering {len(todo)}\n")
    if not todo:
        result.outputs = _outputs(output, kind, plan)
        return result

    # The driver loads the scene once: its errors are one line before any frame, and its
    # film and sampler size the passes. Serially, it renders too.
    local = FrameScene(scene, varying, uses, prepare, loader)
    first = local.show(todo[0])
    sensor = first.sensors()[0]
    samples = spp or sensor.sampler().sample_count()
    size = sensor.film().crop_size()
    count = None
    if ray is not None:
        count = _worker_count(ray, workers, stream)
        if batch_spp is None and len(todo) < count:
            # Fewer frames than workers: each frame in as many passes as keep all busy.
            batch_spp = math.ceil(samples / math.ceil(count / len(todo)))
    passes = batch_plan(int(size[0]) * int(size[1]), samples, pass_samples, batch_spp)
    channels = channel_names(first)
    result.edited = local.edited
    # Hold no reference to the scene: a reload must free it first (its instance ids are in
    # the kernels; with it alive, the next scene's ids and kernel would be new).
    del first, sensor

    progress = Progress(len(todo), count, quiet, stream)
    sink = _Frames(output, kind, todo, passes, channels, fps, result, progress, on_progress)
    tasks = [(f, b, s, b) for f in todo for b, s in enumerate(passes)]   # pass b: seed b
    try:
        if ray is None:
            for frame, batch, s, seed in tasks:
                if not sink.wanted(frame):
                    continue                    # an earlier pass of it failed
                began = clock.perf_counter()
                try:
                    image, error = render_batch(local.show(frame), s, seed), None
                except Exception as e:
                    image, error = None, f"{type(e).__name__}: {_first_line(e)}"
                sink.done((frame, batch, s, seed), image, error, 1, {os.getpid(): frame.index},
                          clock.perf_counter() - began)
        else:
            local = None                        # the workers hold their own
            farm = RayFarm(ray, count, variant, scene, varying, uses, prepare, retries=retries,
                           loader=loader)
            try:
                farm.run(tasks, sink.done)
                result.workers = list(farm.pids)
            finally:
                farm.close()
    finally:
        sink.close()
    result.rendered.sort()
    result.outputs = _outputs(output, kind, plan)
    result.seconds = clock.time() - start
    return result


def _worker_count(ray, workers, stream):
    """The actors to start: ``workers``, or one per CPU of the cluster, and never more than
    its CPUs (one-CPU actors beyond them would wait forever)."""
    cpus = max(1, int(ray.cluster_resources().get("CPU", 1)))
    count = workers or cpus
    if count > cpus:
        stream.write(f"mitsdf: the Ray cluster has {cpus} CPUs: {cpus} workers, not "
                     f"{count}\n")
        count = cpus
    return count


class _Frames:
    """Where the passes go as they end, in any order: a frame whose passes are all in is
    averaged (in pass order) and written, or added to the video; a pass that raised fails its
    frame (reported at once, the others go on). Keeps the progress bar and ``result``."""

    def __init__(self, output, kind, todo, passes, channels, fps, result, progress,
                 on_progress):
        self.output, self.passes, self.channels = output, passes, channels
        self.result, self.progress, self.on_progress = result, progress, on_progress
        self.pending = {f.index: [None] * len(passes) for f in todo}
        self.video = fr.VideoWriter(output, [f.index for f in todo], fps) \
            if kind == "video" else None
        self.work_done, self.work_total = 0, len(todo) * len(passes)
        progress.update(0, 0, self.work_total, 0)

    def wanted(self, frame):
        return frame.index in self.pending

    def done(self, task, image, error, busy, in_flight, seconds=0.0):
        """A pass ended: ``task`` (frame, pass, spp, seed), its image or its ``error``,
        the workers still ``busy``, ``in_flight`` (pid -> frame index) and the ``seconds``
        its worker spent on it."""
        frame, batch, _, _ = task
        self.work_done += 1
        self.result.busy_seconds += seconds
        if error is not None:
            self._fail(frame, error)
        elif frame.index in self.pending:
            self.pending[frame.index][batch] = image
            if all(i is not None for i in self.pending[frame.index]):
                try:
                    self._finish(frame, self.pending.pop(frame.index))
                except Exception as e:      # a write that failed (disk full) fails the frame
                    self._fail(frame, f"{type(e).__name__}: {e}")
        frames_done = len(self.result.rendered) + len(self.result.failed)
        self.progress.update(frames_done, self.work_done, self.work_total, busy)
        if self.on_progress is not None:
            self.on_progress(frames_done, busy, in_flight)

    def _finish(self, frame, images):
        from mitsdf.frames.render import combine_batches, srgb8, write_channels
        image = combine_batches(images, self.passes)
        if self.video is not None:
            self.video.add(frame.index, np.asarray(srgb8(image, self.channels)))
        else:
            fr.write_atomically(fr.frame_path(self.output, frame.index),
                                lambda tmp: write_channels(image, self.channels, tmp))
        self.result.rendered.append(frame.index)

    def _fail(self, frame, error):
        if frame.index not in self.result.failed:
            self.result.failed[frame.index] = error
            self.pending.pop(frame.index, None)
            self.progress.say(f"mitsdf: frame {frame.index} failed: {error}")

    def close(self):
        self.progress.finish()
        if self.video is not None:
            self.video.close()              # renamed into place only when complete


def _outputs(output, kind, plan):
    if kind == "video" or len(plan) == 1 and "%" not in os.path.basename(output):
        return [output] if os.path.isfile(output) else []
    return [p for p in (fr.frame_path(output, f.index) for f in plan) if os.path.isfile(p)]


def _first_line(error):
    from mitsdf.frames.scene_file import summarise_error
    return summarise_error(error)
