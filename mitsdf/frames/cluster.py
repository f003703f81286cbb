"""Frames rendered on a Ray cluster: a local one of ``--workers N`` processes (the embedded
default) or an existing one joined at ``--cluster ADDRESS``. Ray's driver runs in a child
process (:class:`Driver`): Ray ends a driver's process when its node goes, so the process
that writes the frames stays to say so (:class:`ClusterLost`: what was lost, and
:func:`mitsdf.render_frames` adds the frames on disk and those missing).

Each worker is a Ray actor that loads the scene once and renders many tasks; a task is one
pass of one frame (``spp`` samples with a seed), so one frame of many samples is spread
over the workers too, and this process averages the passes in their order (bits equal to a
serial render). A worker that dies mid-task is restarted by Ray (``max_restarts``) and its
task re-run (``max_task_retries``): nothing is lost; an actor Ray cannot restart leaves the
pool, its task going to another, and with none left the cluster is lost. A task that raises
fails its frame only.
Ray is imported here only, when a cluster is asked for (the ``cluster`` extra).
"""

import importlib.util
import logging
import os
import socket
import subprocess
import sys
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
    """A :class:`Driver` of Ray in a child process: on the running session's cluster if this
    process has one, else on a local cluster of ``workers`` CPUs or the cluster at
    ``address``. Returns (driver, started), ``started`` telling whether the child started
    the cluster. A refusal (no Ray, no cluster there) is a :class:`ClusterError`."""
    ray = sys.modules.get("ray")
    if ray is None and importlib.util.find_spec("ray") is None:
        raise ClusterError(f"--workers and --cluster need Ray (the cluster extra): "
                           f"{INSTALL}")
    if workers is not None and workers < 1:
        raise ClusterError(f"--workers must be >= 1 (got {workers})")
    if ray is not None and ray.is_initialized():
        # This process's own session: the child joins its cluster as another driver.
        address, workers = ray.get_runtime_context().gcs_address, None
    elif address is not None:
        check_reachable(address, timeout)
    driver = Driver(workers, address)
    return driver, driver.started


def disconnect(driver, started=None):
    driver.close()


class Driver:
    """Ray's driver, in a child process: Ray ends the process of a driver whose node goes
    away (its object store, a plasma socket, broken: "Terminate the process"), which Python
    cannot catch; this process then sees the child gone and raises :class:`ClusterLost`,
    with the frames on disk still its own to report. The child's messages: see
    :func:`_child`. workers, address: as :func:`connect`'s."""

    def __init__(self, workers, address):
        from multiprocessing.connection import Connection
        mine, theirs = socket.socketpair()
        self.proc = subprocess.Popen(
            [sys.executable, "-c", "import sys; from mitsdf.frames.cluster import _child; "
             "_child(int(sys.argv[1]))", str(theirs.fileno())],
            pass_fds=(theirs.fileno(),), stdin=subprocess.DEVNULL,
            stdout=2)                       # Ray's notes (a node marked dead) to stderr
        theirs.close()
        self.conn = Connection(mine.detach())
        self.pids, self.node, self.closed, self.running = [], [], False, False
        kind, *rest = self._recv(("connect", workers, address))
        if kind == "refused":
            self.close()
            raise ClusterError(rest[0])
        self.resources, self.started, self.node = rest

    def _wait_node(self, timeout=5.0):
        """Let the local cluster's processes end (a few seconds at most) before the line
        that reports the loss: their last words on stderr come before it, not after."""
        try:
            import psutil
            procs = [psutil.Process(pid) for pid in self.node if psutil.pid_exists(pid)]
            psutil.wait_procs(procs, timeout=timeout)
        except Exception:                   # noqa: BLE001  (gone already, or no psutil)
            pass

    def cluster_resources(self):
        return dict(self.resources)

    def _recv(self, message=None):
        """Send ``message`` (if any), then the child's next message; its end (Ray ended it,
        or anything else did) is :class:`ClusterLost`."""
        try:
            if message is not None:
                self.conn.send(message)
            reply = self.conn.recv()
        except (EOFError, OSError):
            code = self.proc.wait()
            self.closed = True
            self._wait_node()
            how = f"signal {-code}" if code < 0 else f"exit status {code}"
            raise ClusterLost(f"Ray ended its driver process: {how}") from None
        if reply[0] == "lost":
            self.running = False
            self.close()                    # Ray's last words on stderr before the report
            raise ClusterLost(reply[1])
        if reply[0] == "crashed":
            raise RuntimeError(reply[1])
        return reply

    def start(self, count, variant, path, varying, uses, prepare, cpus, retries, loader=None):
        from ray import cloudpickle     # a local function (a test's prepare) by value
        spec = cloudpickle.dumps((count, variant, path, sorted(varying), uses, prepare, cpus,
                                  retries, loader))
        self.pids = list(self._recv(("start", spec))[1])

    def run(self, tasks, on_done):
        self.running = True
        self.conn.send(("run", [(frame, spp, seed) for frame, _, spp, seed in tasks]))
        for _ in tasks:
            _, i, pids, image, error, busy, in_flight, seconds = self._recv()
            self.pids = pids
            on_done(tasks[i], image, error, busy, in_flight, seconds)
        self.running = False

    def close(self):
        if not self.closed:
            self.closed = True
            try:
                if self.running:            # left mid-run (an exception here): it reads nothing
                    self.proc.terminate()
                else:
                    self.conn.send(("close",))
                self.proc.wait(timeout=20)
            except (OSError, subprocess.TimeoutExpired):
                pass
            if self.proc.poll() is None:
                self.proc.kill()
                self.proc.wait()
            self._wait_node()
        self.conn.close()


class ClusterLost(RuntimeError):
    """The cluster (or its only node, or every worker) was lost mid-run. ``reason``: what
    was lost; :func:`mitsdf.render_frames` adds ``written`` and ``missing`` (frame
    indices: whole files on disk, and the others) before it raises this."""

    def __init__(self, reason):
        super().__init__(reason)
        self.reason, self.written, self.missing, self.outputs = reason, [], [], []

    def __str__(self):
        text = f"the Ray cluster was lost ({self.reason})"
        if self.written or self.missing:
            total = len(self.written) + len(self.missing)
            text += (f": {len(self.written)} of {total} frames written "
                     f"({spans(self.written) or 'none'}), {len(self.missing)} missing "
                     f"({spans(self.missing)})")
        return text


def spans(indices):
    """``[0, 1, 2, 5, 7, 8]`` as ``"0-2, 5, 7-8"``."""
    out, run = [], []
    for i in sorted(indices):
        if run and i != run[-1] + 1:
            out.append(run)
            run = []
        run.append(i)
    if run:
        out.append(run)
    return ", ".join(str(r[0]) if len(r) == 1 else f"{r[0]}-{r[-1]}" for r in out)


def _child(fd):
    """The driver process: ``connect`` -> ("ready", resources, started) or ("refused",
    line); ``start`` -> ("pids", [...]); ``run`` -> ("done", task index, pids, image, error,
    busy, {pid: frame index}, seconds) per task, or ("lost", reason); ``close`` (or the
    parent gone) ends it. An unforeseen exception is ("crashed", its line)."""
    from multiprocessing.connection import Connection
    os.set_inheritable(fd, False)       # not into Ray's processes: EOF means we are gone
    conn = Connection(fd)
    ray, started, farm = None, False, None
    try:
        while True:
            try:
                message = conn.recv()
            except EOFError:
                break
            kind = message[0]
            if kind == "connect":
                try:
                    ray, started = _init(*message[1:])
                except ClusterError as e:
                    conn.send(("refused", str(e)))
                    continue
                conn.send(("ready", ray.cluster_resources(), started, _node_pids(started)))
            elif kind == "start":
                import pickle
                farm = _Actors(ray, *pickle.loads(message[1]))
                conn.send(("pids", farm.pids))
            elif kind == "run":
                lost = farm.run([(f, None, spp, seed) for f, spp, seed in message[1]],
                                lambda i, *done: conn.send(("done", i, farm.pids) + done))
                if lost is not None:
                    conn.send(("lost", lost))
            elif kind == "close":
                break
    except BaseException as e:          # noqa: BLE001  (the parent says it)
        try:
            conn.send(("crashed", f"{type(e).__name__}: {str(e).strip()[:500]}"))
        except OSError:
            pass
    finally:
        if farm is not None:
            farm.close()
        if ray is not None and ray.is_initialized():
            ray.shutdown()


def _node_pids(started):
    """The processes of the local cluster this driver started (none when it joined one)."""
    try:
        import psutil
        return [p.pid for p in psutil.Process().children(recursive=True)] if started else []
    except Exception:                       # noqa: BLE001  (psutil comes with Ray)
        return []


def _init(workers, address):
    """Ray, initialised in the driver process (:func:`_child`): (ray, started)."""
    ray = import_ray()
    if address is not None:
        try:
            ray.init(address=address, include_dashboard=False, log_to_driver=False,
                     logging_level=logging.ERROR)
        except Exception as e:
            raise ClusterError(f"cannot join the Ray cluster at {address}: "
                               f"{str(e).splitlines()[0]}") from None
        return ray, False
    # The embedded cluster is this machine's alone: on loopback, where nothing else joins.
    ray.init(num_cpus=workers, include_dashboard=False, log_to_driver=False,
             logging_level=logging.ERROR, _node_ip_address="127.0.0.1")
    return ray, True


class FrameWorker:
    """The actor: a :class:`mitsdf.frames.frame_scene.FrameScene` in a worker process.

    variant: the Mitsuba variant; path, varying, uses, prepare, loader: as FrameScene's (a
    loader that bakes, ``--bake``, bakes in each worker); threads: the
    Dr.Jit threads of a render (the actor's CPUs, so that N workers on N cores do not fight
    over them; loading keeps Dr.Jit's pool, where mitsdf's nested shape constructors wait).
    """

    def __init__(self, variant, path, varying, uses, prepare, threads, loader=None):
        import drjit as dr
        import mitsuba as mi
        mi.set_variant(variant)
        from mitsdf.platform import registry
        registry.register(variant)
        from mitsdf.frames.frame_scene import FrameScene
        self.dr, self.threads, self.pool = dr, threads, dr.thread_count()
        self.scene = FrameScene(path, varying, uses, prepare, loader)

    def pid(self):
        return os.getpid()

    def render(self, frame, spp, seed):
        """Pass ``seed`` (``spp`` samples per pixel) of ``frame``: (pid, float32 image,
        seconds spent here: the frame's edit or load and the render)."""
        from mitsdf.frames.render import render_batch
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
    """Frames over Ray actors, from this process through its :class:`Driver`.

    driver: from :func:`connect`; count: how many actors; cpus: CPUs of each (Ray's
    resource, and the Dr.Jit threads of its renders); retries: restarts of a dead actor and
    re-runs of its task; the others: :class:`FrameWorker`'s.
    """

    def __init__(self, driver, count, variant, path, varying, uses, prepare, cpus=1,
                 retries=3, loader=None):
        self.driver = driver
        driver.start(count, variant, path, varying, uses, prepare, cpus, retries, loader)

    @property
    def pids(self):
        return self.driver.pids

    def run(self, tasks, on_done):
        """Render ``tasks`` ((frame, batch, spp, seed) ...), each actor one at a time, and
        call ``on_done(task, image, error, busy, in_flight, seconds)`` as each ends (image
        None where it raised; ``in_flight`` maps a busy worker's pid to its frame's index;
        ``seconds`` the worker's time on the task). Raises :class:`ClusterLost` when the
        cluster, its node or every worker is lost."""
        self.driver.run(tasks, on_done)

    def close(self):
        pass                                # the driver's close ends the actors


class _Actors:
    """The actors, in the driver process (:func:`_child`). ray: the initialised module; the
    others: :class:`RayFarm`'s."""

    def __init__(self, ray, count, variant, path, varying, uses, prepare, cpus=1, retries=3,
                 loader=None):
        self.ray = ray
        remote = ray.remote(num_cpus=cpus, max_restarts=retries,
                            max_task_retries=retries)(FrameWorker)
        self.actors = [remote.remote(variant, path, sorted(varying), uses, prepare, cpus,
                                     loader)
                       for _ in range(count)]
        self.pids = ray.get([a.pid.remote() for a in self.actors])

    def run(self, tasks, on_done):
        """As :meth:`RayFarm.run`, ``on_done`` given the task's index. An actor that Ray
        cannot restart (its restarts spent, or its node gone) leaves the pool and its task
        goes to another; a result lost is rendered once more. Returns None, or the reason
        the run cannot go on: no worker left."""
        from ray.exceptions import ObjectLostError, RayActorError
        ray, pending, running = self.ray, list(reversed(range(len(tasks)))), {}
        idle, again, last = list(range(len(self.actors))), {}, None
        while pending or running:
            while pending and idle:
                w, i = idle.pop(0), pending.pop()
                frame, _, spp, seed = tasks[i]
                running[self.actors[w].render.remote(frame, spp, seed)] = (w, i)
            if not running:
                return f"no worker left: {last}"
            ready, _ = ray.wait(list(running), num_returns=1)
            w, i = running.pop(ready[0])
            image, error, seconds = None, None, 0.0
            try:
                pid, image, seconds = ray.get(ready[0])
                self.pids[w] = pid
                idle.append(w)
            except RayActorError as e:      # the worker is gone: its task to another
                last = _cause(e).split("exit detail: ")[-1]   # "Owner's node has crashed."
                pending.append(i)
                continue
            except ObjectLostError as e:    # its result is: once more, then the frame fails
                idle.append(w)
                again[i] = again.get(i, 0) + 1
                if again[i] == 1:
                    pending.append(i)
                    continue
                error = _cause(e)
            except Exception as e:          # the task raised (Ray wraps it): this frame fails
                idle.append(w)
                error = _cause(e)
            in_flight = {self.pids[v]: tasks[t][0].index for v, t in running.values()}
            on_done(i, image, error, len(running), in_flight, seconds)
        return None

    def close(self):
        for a in self.actors:
            try:
                self.ray.kill(a)
            except Exception:               # noqa: BLE001  (its cluster gone)
                pass


def _cause(error):
    """The user's exception inside Ray's wrapper: its type and first line."""
    cause = getattr(error, "cause", None) or error
    text = str(cause).strip().splitlines()
    return f"{type(cause).__name__}: {text[-1] if text else ''}"
