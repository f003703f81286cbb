"""Frames on a local 2-worker Ray cluster (this machine only, started once for the module):
bit for bit the serial frames, one frame's passes spread over the workers, a worker killed
mid-run losing nothing, a failing frame reported while the others go on, the CLI's --workers."""

import os
import signal

import numpy as np
import pytest


import mitsdf
from mitsdf.app import cli

ray = pytest.importorskip("ray")
# One pytest-xdist worker runs them all: two local Ray clusters at once compete for ports and
# the module's cluster is shared.
pytestmark = pytest.mark.xdist_group("ray")

from test_animation import exr, scene  # noqa: E402,F401  (the 16x16 distorted ball; a fixture)

TIMES = [0.0, 0.2, 0.4, 0.6, 0.8, 1.0]
DEFINES = {"beta": "0.05 + 0.3*t", "x": "0.25*frame - 0.6"}   # an edit and a reload


@pytest.fixture(scope="module")
def cluster():
    if ray.is_initialized():
        ray.shutdown()
    ray.init(num_cpus=2, include_dashboard=False, log_to_driver=False,
             _node_ip_address="127.0.0.1")
    yield ray
    ray.shutdown()


def frames_equal(a, b, count):
    for i in range(count):
        x, y = exr(a % i), exr(b % i)
        assert np.array_equal(x, y), (i, np.abs(x - y).max())


def test01_two_workers_give_the_serial_frames_bit_for_bit(cluster, scene, tmp_path):
    serial = str(tmp_path / "s_%02d.exr")
    dist = str(tmp_path / "d_%02d.exr")
    r = mitsdf.render_frames(scene, serial, TIMES, DEFINES, spp=4, quiet=True)
    assert r.ok and r.workers == []
    r = mitsdf.render_frames(scene, dist, TIMES, DEFINES, spp=4, workers=2, quiet=True)
    assert r.ok and r.rendered == list(range(len(TIMES))), r.failed
    assert len(set(r.workers)) == 2 and os.getpid() not in r.workers
    frames_equal(dist, serial, len(TIMES))
    assert np.abs(exr(dist % 0) - exr(dist % 5)).mean() > 1e-3         # it does animate


def test02_one_frame_of_many_samples_is_spread_over_the_workers(cluster, scene, tmp_path):
    seen = []
    r = mitsdf.render_frames(scene, str(tmp_path / "one.exr"), None, {}, spp=16, workers=2,
                             quiet=True, on_progress=lambda d, busy, fl: seen.append(busy))
    assert r.ok, r.failed
    # One frame, two workers: two passes of 8 (seeds 0 and 1), both workers busy at once.
    assert len(seen) == 2 and seen[0] == 1
    serial = mitsdf.render_frames(scene, str(tmp_path / "ser.exr"), None, {}, spp=16,
                                  batch_spp=8, quiet=True)
    assert serial.ok
    assert np.array_equal(exr(tmp_path / "one.exr"), exr(tmp_path / "ser.exr"))
    whole = mitsdf.render_frames(scene, str(tmp_path / "whole.exr"), None, {}, spp=16,
                                 quiet=True)
    assert whole.ok    # one pass of 16 (seed 0): another estimate, not the same bits
    assert not np.array_equal(exr(tmp_path / "one.exr"), exr(tmp_path / "whole.exr"))


def test03_a_worker_killed_mid_run_loses_nothing(cluster, scene, tmp_path):
    out = str(tmp_path / "k_%02d.exr")
    killed = []

    def slow_load(scene):
        # Every frame reloads (x changes): a worker is 0.3 s inside each frame, so the kill
        # below lands mid-frame. (Defined here: Ray ships a local function by value.)
        import time
        time.sleep(0.3)

    def kill_one(done, busy, in_flight):
        # Right after the first frame returns, the other worker is in the middle of its own.
        if not killed and in_flight:
            pid, frame = next(iter(in_flight.items()))
            os.kill(pid, signal.SIGKILL)
            killed.append((pid, frame))
    r = mitsdf.render_frames(scene, out, TIMES, DEFINES, spp=32, workers=2, quiet=True,
                             on_progress=kill_one, prepare=slow_load)
    assert killed, "no worker was busy to kill"
    assert killed[0][1] in (0, 1)                          # the first two run together
    killed = [pid for pid, _ in killed]
    assert r.ok and r.rendered == list(range(len(TIMES))), r.failed
    assert killed[0] not in r.workers                     # Ray restarted it: a new process
    serial = str(tmp_path / "s_%02d.exr")
    mitsdf.render_frames(scene, serial, TIMES, DEFINES, spp=32, quiet=True)
    frames_equal(out, serial, len(TIMES))


def test04_a_failing_frame_is_reported_and_the_others_are_written(cluster, scene, tmp_path,
                                                                  capsys):
    code = cli.main(["render", scene, "-o", str(tmp_path / "f_%d.png"), "--frames", "0:1:0.25",
                     "-D", "radius=-1 if frame == 2 else 0.8", "--workers", "2", "--spp", "2"])
    out, err = capsys.readouterr()
    assert code == 1
    assert "frame 2 failed" in err and "radius" in err
    assert err.strip().splitlines()[-1] == "mitsdf: error: 1 of 4 frames failed: 2"
    assert sorted(os.listdir(tmp_path)) == ["ball.xml", "f_0.png", "f_1.png", "f_3.png"]
    assert out.split() == [str(tmp_path / f"f_{i}.png") for i in (0, 1, 3)]
    assert "workers busy" in err                          # the one progress bar


def test05_cluster_address_joins_a_running_cluster(cluster, scene, tmp_path):
    # Another process (the CLI) joins this module's cluster at its address, as a user's
    # command would join a cluster of machines.
    import subprocess
    import sys
    address = cluster.get_runtime_context().gcs_address
    r = subprocess.run([sys.executable, "-m", "mitsdf.app.cli", "render", scene, "-o",
                        str(tmp_path / "c_%02d.exr"), "--frames", "0:0.4:0.2", "--spp", "4",
                        "--quiet", "--cluster", address, "-D", "beta=0.05 + 0.3*t",
                        "-D", "x=0.25*frame - 0.6"],
                       capture_output=True, text=True, timeout=300)
    assert r.returncode == 0, r.stderr
    assert r.stdout.split() == [str(tmp_path / f"c_{i:02d}.exr") for i in range(2)]
    mitsdf.render_frames(scene, str(tmp_path / "s_%02d.exr"), TIMES[:2], DEFINES, spp=4,
                         quiet=True)
    frames_equal(str(tmp_path / "c_%02d.exr"), str(tmp_path / "s_%02d.exr"), 2)


def test06_workers_start_and_stop_their_own_local_cluster(scene, tmp_path):
    # Last in the module: without a running session, --workers 2 starts a local cluster of
    # two CPUs and ends it (the module's fixture only shuts down what is left).
    if ray.is_initialized():
        ray.shutdown()
    r = mitsdf.render_frames(scene, str(tmp_path / "o_%02d.exr"), TIMES[:3], DEFINES, spp=4,
                             workers=2, quiet=True)
    assert r.ok and len(set(r.workers)) == 2, r.failed
    assert not ray.is_initialized()
    mitsdf.render_frames(scene, str(tmp_path / "s_%02d.exr"), TIMES[:3], DEFINES, spp=4,
                         quiet=True)
    frames_equal(str(tmp_path / "o_%02d.exr"), str(tmp_path / "s_%02d.exr"), 3)


def test07_a_lost_node_is_reported_with_what_is_on_disk_and_the_resume_command(scene,
                                                                               tmp_path):
    # The CLI's own local cluster: its node's agents killed with SIGKILL once the first frame
    # is on disk, and the raylet ends with them (killed itself, the raylet leaves its workers
    # rendering for many seconds more). The run says what was lost, what is on disk and what
    # finishes it, in one line; the files there are whole; that command finishes the run.
    import re
    import shlex
    import subprocess
    import sys
    import time

    import psutil
    from PIL import Image
    if ray.is_initialized():
        ray.shutdown()                   # the run's cluster alone on this machine's ports
    argv = ["render", scene, "-o", str(tmp_path / "l_%02d.png"), "--frames", "0:1.6:0.2",
            "--workers", "2", "--spp", "32768", "-D", "x=0.25*frame - 0.6"]
    start = time.monotonic()
    run = subprocess.Popen([sys.executable, "-m", "mitsdf.app.cli"] + argv, text=True,
                           stdout=subprocess.PIPE, stderr=subprocess.PIPE, cwd=tmp_path)
    try:
        frames = lambda: sorted(f for f in os.listdir(tmp_path) if f.startswith("l_"))  # noqa
        while not frames() and run.poll() is None and time.monotonic() - start < 60:
            time.sleep(0.05)
        ray_procs = psutil.Process(run.pid).children(recursive=True)
        raylet = [p for p in ray_procs if p.name() == "raylet"]
        agents = [p for p in ray_procs if p.name() in ("ray::DashboardAgent",
                                                         "ray::RuntimeEnvAgent")]
        assert len(raylet) == 1 and len(agents) == 2, ray_procs
        for p in agents:
            p.send_signal(signal.SIGKILL)
        out, err = run.communicate(timeout=120)
    finally:
        if run.poll() is None:
            run.kill()
    assert run.returncode == 1, err
    line = err.strip().splitlines()[-1]
    m = re.fullmatch(r"mitsdf: error: the Ray cluster was lost \((.+)\): (\d) of 8 frames "
                     r"written \((.*)\), (\d) missing \((.*)\); to finish: (.+)", line)
    assert m, err
    written, missing = int(m[2]), int(m[4])
    assert written >= 1 and missing >= 1 and written + missing == 8
    on_disk = sorted(f for f in os.listdir(tmp_path) if f != "ball.xml")
    assert len(on_disk) == written and all(re.fullmatch(r"l_\d\d\.png", f) for f in on_disk)
    assert out.split() == [str(tmp_path / f) for f in on_disk]
    for f in on_disk:                     # whole images (a PNG is decoded to its end)
        with Image.open(tmp_path / f) as im:
            im.load()
            assert im.size == (16, 16)
    command = shlex.split(m[6])
    assert command[:3] == [sys.executable, "-m", "mitsdf.app.cli"]
    assert command[3:] == argv + ["--resume"]
    done = subprocess.run(command, capture_output=True, text=True, cwd=tmp_path, timeout=120)
    assert done.returncode == 0, done.stderr
    assert f"resume: {written} of 8 frames complete on disk, rendering {missing}" in done.stderr
    assert sorted(os.listdir(tmp_path)) == ["ball.xml"] + [f"l_{i:02d}.png" for i in range(8)]
    assert not raylet[0].is_running()     # the node went with its agents


def test08_bake_on_the_workers(cluster, scene, tmp_path):
    """``--bake`` with workers: each worker bakes its frames (the loader travels with the
    task), bit for bit the serial baked frames; a frame whose radius changes is baked again
    (the mesh has no radius to edit), and the baked frames are not the SDF ones."""
    import functools
    from mitsdf.frames.scene_file import load_scene
    bake = functools.partial(load_scene, bake=0.1)
    times, defines = [0.0, 1.0], {"radius": "0.6 + 0.2*t"}
    serial, dist = str(tmp_path / "s_%02d.exr"), str(tmp_path / "d_%02d.exr")
    r = mitsdf.render_frames(scene, serial, times, defines, spp=4, quiet=True, loader=bake)
    assert r.ok, r.failed
    r = mitsdf.render_frames(scene, dist, times, defines, spp=4, workers=2, quiet=True,
                             loader=bake)
    assert r.ok and len(set(r.workers)) == 2, r.failed
    frames_equal(dist, serial, 2)
    assert np.abs(exr(dist % 0) - exr(dist % 1)).mean() > 1e-3        # radius 0.6 vs 0.8
    sdf = str(tmp_path / "sdf_%02d.exr")
    assert mitsdf.render_frames(scene, sdf, times, defines, spp=4, quiet=True).ok
    assert not np.array_equal(exr(sdf % 0), exr(serial % 0))
