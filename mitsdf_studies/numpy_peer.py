"""A straightforward NumPy float32 sphere tracer: the benchmark's CPU-array peer.

It renders the benchmark's one-sphere workload the way a first implementation would: every
ray steps every iteration (masked, no compaction), the normal by central differences, Lambert
shading from one directional light plus ambient, no shadows.
"""

import numpy as np


def camera_rays(width, height, origin, target, fov_x_deg):
    """Pinhole rays through pixel centres, as Mitsuba's perspective sensor lays them out."""
    origin = np.asarray(origin, np.float32)
    fwd = np.asarray(target, np.float32) - origin
    fwd /= np.linalg.norm(fwd)
    left = np.cross(np.array([0, 1, 0], np.float32), fwd)
    left /= np.linalg.norm(left)
    up = np.cross(fwd, left)
    tan_x = np.tan(np.radians(fov_x_deg) / 2)
    tan_y = tan_x * height / width
    xs = (1 - 2 * (np.arange(width, dtype=np.float32) + 0.5) / width) * tan_x
    ys = (1 - 2 * (np.arange(height, dtype=np.float32) + 0.5) / height) * tan_y
    X, Y = np.meshgrid(xs, ys)
    d = fwd + X[..., None] * left + Y[..., None] * up
    d /= np.linalg.norm(d, axis=-1, keepdims=True)
    return np.broadcast_to(origin, d.shape).reshape(-1, 3), d.reshape(-1, 3).astype(np.float32)


def render_sphere(width, height, origin, target, fov, radius, albedo, ambient, light_dir,
                  irradiance, max_steps=128, epsilon=1e-4, t_max=100.0):
    o, d = camera_rays(width, height, origin, target, fov)
    sdf = lambda p: np.linalg.norm(p, axis=1) - np.float32(radius)  # noqa: E731
    t = np.zeros(len(o), np.float32)
    hit = np.zeros(len(o), bool)
    alive = np.ones(len(o), bool)
    for _ in range(max_steps):
        h = sdf(o + t[:, None] * d)
        done = alive & (h < epsilon * t)
        hit |= done
        alive &= ~done
        t = np.where(alive, t + h, t)
        alive &= t < t_max
    p = o + t[:, None] * d
    e = np.float32(1e-4)
    n = np.stack([sdf(p + e * a) - sdf(p - e * a) for a in np.eye(3, dtype=np.float32)], 1)
    n /= np.maximum(np.linalg.norm(n, axis=1, keepdims=True), 1e-30)
    to_light = -np.asarray(light_dir, np.float32) / np.linalg.norm(light_dir)
    cos = np.maximum(n @ to_light, 0)[:, None]
    rgb = np.asarray(albedo, np.float32) * (np.float32(ambient) + cos * np.float32(irradiance) / np.pi)
    img = np.where(hit[:, None], rgb, 0).astype(np.float32)
    return img.reshape(height, width, 3)
