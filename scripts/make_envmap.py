"""Write scenes/textures/sky.exr, the small HDR environment map of the path-traced showcase:
a blue sky fading to a warm horizon, a dim ground, and a sun (lat-long, as Mitsuba's envmap
reads it: +y up). Run: .venv/bin/python scripts/make_envmap.py"""

import os

import mitsuba as mi
import numpy as np

mi.set_variant("scalar_rgb")

W, H = 256, 128
SUN = np.array([-0.45, 0.6, 0.65])          # direction towards the sun
OUT = os.path.join(os.path.dirname(__file__), "..", "scenes", "textures", "sky.exr")

v, u = np.meshgrid((np.arange(H) + 0.5) / H, (np.arange(W) + 0.5) / W, indexing="ij")
theta, phi = v * np.pi, u * 2 * np.pi
# Mitsuba's envmap: d = (sin theta sin phi, cos theta, -sin theta cos phi)
d = np.stack([np.sin(theta) * np.sin(phi), np.cos(theta), -np.sin(theta) * np.cos(phi)], -1)
up = np.clip(d[..., 1], -1, 1)
sky = np.array([0.25, 0.45, 0.9]) * (0.35 + 0.65 * np.clip(up, 0, 1) ** 0.5)[..., None]
horizon = np.array([1.0, 0.75, 0.5]) * np.exp(-np.abs(up) * 8)[..., None]
ground = np.array([0.12, 0.1, 0.08]) * np.ones_like(sky)
img = np.where((up >= 0)[..., None], sky + horizon, ground + 0.3 * horizon)
sun = d @ (SUN / np.linalg.norm(SUN))
img += np.array([60.0, 55.0, 45.0]) * (sun > np.cos(np.radians(2.5)))[..., None]
mi.Bitmap(img.astype(np.float32), mi.Bitmap.PixelFormat.RGB).write(OUT)
print(OUT)
