"""Rendering in passes (bounded memory) and writing images through mi.Bitmap."""

import mitsuba as mi
import numpy as np


def split_passes(pixels, spp, pass_samples):
    """Samples per pixel of each pass: at most ``pass_samples`` samples per pass."""
    per = max(1, min(spp, pass_samples // max(pixels, 1)))
    passes = [per] * (spp // per)
    if spp % per:
        passes.append(spp % per)
    return passes


def set_time(sensor, time):
    """Make the sensor's shutter the instant ``time`` (ray.time = time)."""
    params = mi.traverse(sensor)
    params["shutter_open"] = float(time)
    params["shutter_open_time"] = 0.0
    # Marked changed even when it is not (mi.traverse skips an equal value): the sensor then
    # always recomputes its state here, not inside the render, so that a frame at the
    # scene's own time renders the kernel of the others.
    params.set_dirty("shutter_open")
    params.update()


def render_passes(scene, passes, time=None, on_pass=None):
    """The spp-weighted mean of one render per pass, each with its own seed (the pass's
    index: pass i of any frame, serial or on a cluster, is seed i)."""
    sensor = scene.sensors()[0]
    if time is not None:
        set_time(sensor, time)
    images = []
    for i, spp in enumerate(passes):
        images.append(render_batch(scene, spp, seed=i))
        if on_pass is not None:
            on_pass()
    return combine_batches(images, passes)


def render_batch(scene, spp, seed):
    """One pass: ``spp`` samples per pixel with ``seed``, as float32 (H x W x channels)."""
    return np.array(mi.render(scene, spp=spp, seed=seed), dtype=np.float32)


def combine_batches(images, spps):
    """The spp-weighted mean of passes, summed in float64 in the order given: the one
    combination used serially and on a cluster, so that both give the same bits."""
    acc = None
    for img, spp in zip(images, spps):
        term = np.asarray(img, dtype=np.float64) * spp
        acc = term if acc is None else acc + term
    return (acc / sum(spps)).astype(np.float32)


def write_image(image, sensor, path):
    """PNG: sRGB 8-bit colour (luminance on mono variants); EXR: float, every channel (alpha
    and AOVs included)."""
    write_channels(image, film_channels(sensor, image.shape[2]), path)


def srgb8(image, names):
    """The 8-bit sRGB bitmap of a PNG or a video frame: colour only (or luminance on mono).

    image: H x W x channels float; names: the film's channel names (:func:`film_channels`).
    """
    mono = names[0] == "Y"
    fmt, colour = (mi.Bitmap.PixelFormat.Y, 1) if mono else (mi.Bitmap.PixelFormat.RGB, 3)
    bmp = mi.Bitmap(np.ascontiguousarray(image[:, :, :colour]), fmt)
    return bmp.convert(fmt, mi.Struct.Type.UInt8, srgb_gamma=True)


def write_channels(image, names, path):
    """``image`` (H x W x channels float) to a PNG or EXR at ``path`` (its extension decides,
    whatever the file's name), with the film's channel ``names``."""
    channels = image.shape[2]
    mono = names[0] == "Y"
    fmt = {".png": mi.Bitmap.FileFormat.PNG, ".exr": mi.Bitmap.FileFormat.OpenEXR}[
        path[path.rfind("."):].lower()]
    if fmt == mi.Bitmap.FileFormat.PNG:
        bmp = srgb8(image, names)
    elif channels == 3 and not mono:
        bmp = mi.Bitmap(np.ascontiguousarray(image), mi.Bitmap.PixelFormat.RGB)
    elif channels == 1:
        bmp = mi.Bitmap(np.ascontiguousarray(image), mi.Bitmap.PixelFormat.Y)
    else:
        bmp = mi.Bitmap(np.ascontiguousarray(image), mi.Bitmap.PixelFormat.MultiChannel,
                        channel_names=names)
    bmp.write(path, fmt)


def film_channels(sensor, channels):
    """The film's channel names: colour, alpha, then the integrator's AOVs."""
    # Mitsuba 3.9's Struct is a sequence of fields (no field_count()).
    names = [field.name for field in sensor.film().bitmap().struct_()]
    return names if len(names) == channels else [f"C{i}" for i in range(channels)]


def channel_names(scene):
    """The channel names of the scene's renders, before any render (the film prepared for
    the integrator's AOVs, as mi.render does)."""
    film = scene.sensors()[0].film()
    film.prepare(scene.integrator().aov_names())
    return [field.name for field in film.bitmap().struct_()]
