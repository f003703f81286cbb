"""Frames rendered on a Ray cluster: a local one of ``--workers N`` processes (the embedded
default) or an existing one joined at ``--cluster ADDRESS``.

Each worker is a Ray actor that loads the scene once and renders many tasks; a task is one
pass of one frame (``spp`` samples with a seed), so one frame of many samples is spread
over the workers too, and the driver averages the passes in their order (bits equal to a
serial render). A worker that dies mid-task is restarted by Ray (``max_restarts``) and its
task re-run (``max_task_retries``): nothing is lost. A task that raises fails its frame only.
Ray is imported here only, when a cluster is asked for (the ``cluster`` extra).
"""

import logging
import os
import socket
import time

INSTALL = "pip install 'mitsdf[cluster]'"
DEFAULT_CONNECT_TIMEOUT = 30.0


class ClusterError(ValueError):
    """No Ray, no workers, or no cluster at the address: one line, before any frame."""


def import_ray():
    try:
        import ray
    except ImportError:
        raise ClusterError(f"--workers and --cluster need Ray (the cluster extra): "
                           f"{INSTALL}") from None
    return ray


def check_reachable(address, timeout):
    """Refuse an address where nothing answers within ``timeout`` seconds. Ray itself would
    retry its connection for minutes: the refusal should come before any frame, not then."""
    if address == "auto":
        return                              # Ray finds the local cluster, or says there is none
    hostport = address.split("://", 1)[-1]
    host, _, port = hostport.rpartition(":")
    if not host or not port.isdigit():
        raise ClusterError(f"--cluster must be HOST:PORT (got {address!r})")
    deadline = time.monotonic() + timeout
    error = None
    while True:
        left = deadline - time.monotonic()
        try:
            socket.create_connection((host, int(port)), timeout=max(left, 0.1)).close()
            return
        except OSError as e:
            error = e
        if time.monotonic() + 0.5 > deadline:
            break
        time.sleep(0.5)
    raise ClusterError(f"no Ray cluster at {address} (nothing answered within {timeout:g} s: "
                       f"{error.strerror or error})")


def connect(workers=None, address=None, timeout=DEFAULT_CONNECT_TIMEOUT):
    """Ray, initialised: the running session if there is one, else a local cluster of
    ``workers`` CPUs or the cluster at ``address``. Returns (ray, started), ``started``
    telling whether this call started it (and :func:`disconnect` should end it)."""
    ray = import_ray()
    if workers is not None and workers < 1:
        raise ClusterError(f"--workers must be >= 1 (got {workers})")
    if ray.is_initialized():
        return ray, False
    if address is not None:
        check_reachable(address, timeout)
        try:
            ray.init(address=address, include_dashboard=False, log_to_driver=False,
                     logging_level=logging.ERROR)
        except Exception as e:
            raise ClusterError(f"cannot join the Ray cluster at {address}: "
                               f"{str(e).splitlines()[0]}") from None
    else:
        # The embedded cluster is this machine's alone: on loopback, where nothing else joins.
        ray.init(num_cpus=workers, include_dashboard=False, log_to_driver=False,
                 logging_level=logging.ERROR, _node_ip_address="127.0.0.1")
    return ray, True


def disconnect(ray, started):
    if started:
        ray.shutdown()


class FrameWorker:
    """The actor: a :class:`mitsdf.frame_scene.FrameScene` in a worker process.

    variant: the Mitsuba variant; path, varying, uses, prepare: as FrameScene's; threads: the
    Dr.Jit threads of a render (the actor's CPUs, so that N workers on N cores do not fight
    over them; loading keeps Dr.Jit's pool, where mitsdf's nested shape constructors wait).
    """

    def __init__(self, variant, path, varying, uses, prepare, threads):
        import drjit as dr
        import mitsuba as mi
        mi.set_variant(variant)
        import mitsdf
        mitsdf.register(variant)
        from mitsdf.frame_scene import FrameScene
        self.dr, self.threads, self.pool = dr, threads, dr.thread_count()
        self.scene = FrameScene(path, varying, uses, prepare)

    def pid(self):
        return os.getpid()

    def render(self, frame, spp, seed):
        """Pass ``seed`` (``spp`` samples per pixel) of ``frame``: (pid, float32 image,
        seconds spent here: the frame's edit or load and the render)."""
        from mitsdf.render import render_batch
        start = time.perf_counter()
        self.dr.set_thread_count(self.pool)
        scene = self.scene.show(frame)
        if self.threads:
            self.dr.set_thread_count(self.threads)
        try:
            image = render_batch(scene, spp, seed)
        finally:
            self.dr.set_thread_count(self.pool)
        return os.getpid(), image, time.perf_counter() - start


class RayFarm:
    """Frames over Ray actors.

    ray: the initialised module; count: how many actors; cpus: CPUs of each (Ray's resource,
    and the Dr.Jit threads of its renders); retries: restarts of a dead actor and re-runs of
    its task; the others: :class:`FrameWorker`'s.
    """

    def __init__(self, ray, count, variant, path, varying, uses, prepare, cpus=1, retries=3):
        self.ray = ray
        remote = ray.remote(num_cpus=cpus, max_restarts=retries,
                            max_task_retries=retries)(FrameWorker)
        self.actors = [remote.remote(variant, path, sorted(varying), uses, prepare, cpus)
                       for _ in range(count)]
        self.pids = ray.get([a.pid.remote() for a in self.actors])

    def run(self, tasks, on_done):
        """Render ``tasks`` ((frame, batch, spp, seed) ...), each actor one at a time, and
        call ``on_done(task, image, error, busy, in_flight, seconds)`` as each ends (image
        None where it raised; ``in_flight`` maps a busy worker's pid to its frame's index;
        ``seconds`` the worker's time on the task)."""
        ray, pending, running = self.ray, list(reversed(tasks)), {}
        idle = list(range(len(self.actors)))
        while pending or running:
            while pending and idle:
                w = idle.pop(0)
                task = pending.pop()
                frame, _, spp, seed = task
                running[self.actors[w].render.remote(frame, spp, seed)] = (w, task)
            ready, _ = ray.wait(list(running), num_returns=1)
            w, task = running.pop(ready[0])
            idle.append(w)
            try:
                pid, image, seconds = ray.get(ready[0])
                self.pids[w], error = pid, None
            except Exception as e:          # the task raised (Ray wraps it): this frame fails
                image, error, seconds = None, _cause(e), 0.0
            in_flight = {self.pids[v]: t[0].index for v, t in running.values()}
            on_done(task, image, error, len(running), in_flight, seconds)

    def close(self):
        for a in self.actors:
            self.ray.kill(a)


def _cause(error):
    """The user's exception inside Ray's wrapper: its type and first line."""
    cause = getattr(error, "cause", None) or error
    text = str(cause).strip().splitlines()
    return f"{type(cause).__name__}: {text[-1] if text else ''}"
