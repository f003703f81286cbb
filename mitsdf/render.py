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
    params.update()


def render_passes(scene, passes, time=None, on_pass=None):
    """The spp-weighted mean of one render per pass, each with its own seed."""
    sensor = scene.sensors()[0]
    if time is not None:
        set_time(sensor, time)
    total, acc = 0, None
    for i, spp in enumerate(passes):
        img = mi.render(scene, spp=spp, seed=i)
        img = np.array(img, dtype=np.float64) * spp
        acc = img if acc is None else acc + img
        total += spp
        if on_pass is not None:
            on_pass()
    return (acc / total).astype(np.float32)


def write_image(image, sensor, path):
    """PNG: sRGB 8-bit colour (luminance on mono variants); EXR: float, every channel (alpha
    and AOVs included)."""
    channels = image.shape[2]
    names = film_channels(sensor, channels)
    mono = names[0] == "Y"
    if path.lower().endswith(".png"):
        fmt, colour = (mi.Bitmap.PixelFormat.Y, 1) if mono else (mi.Bitmap.PixelFormat.RGB, 3)
        bmp = mi.Bitmap(np.ascontiguousarray(image[:, :, :colour]), fmt)
        bmp = bmp.convert(fmt, mi.Struct.Type.UInt8, srgb_gamma=True)
    elif channels == 3 and not mono:
        bmp = mi.Bitmap(np.ascontiguousarray(image), mi.Bitmap.PixelFormat.RGB)
    elif channels == 1:
        bmp = mi.Bitmap(np.ascontiguousarray(image), mi.Bitmap.PixelFormat.Y)
    else:
        bmp = mi.Bitmap(np.ascontiguousarray(image), mi.Bitmap.PixelFormat.MultiChannel,
                        channel_names=names)
    bmp.write(path)


def film_channels(sensor, channels):
    """The film's channel names: colour, alpha, then the integrator's AOVs."""
    # Mitsuba 3.9's Struct is a sequence of fields (no field_count()).
    names = [field.name for field in sensor.film().bitmap().struct_()]
    return names if len(names) == channels else [f"C{i}" for i in range(channels)]
